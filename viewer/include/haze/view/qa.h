#pragma once
/// \file qa.h
/// `haze-view qa`: the end-to-end check of a scene's assets. Renders the scene
/// with the fields method and with the reference method using the same
/// settings (same camera, size, medium), compares them per layer (compare.h)
/// and writes a report a pipeline can gate on.
///
/// The gate: the relative RMSE (RMSE / RMS of the reference, compare.h) of
/// one layer, `airlight` by default, must not exceed the threshold
/// (kDefaultMaxRelativeError = 0.15). Airlight rather than `combined`
/// because airlight is what the fields deliver, and in `combined` the
/// visible emitters and directly lit surfaces dominate the reference RMS and
/// hide airlight errors: on examples/table a 29% airlight error showed as 4.8%
/// in `combined`. 0.15 leaves room above the method's own floor (1.6% at
/// L = 4, g = 0.3, docs/method.md §6) for the reference's Monte Carlo noise and
/// the bake's projection noise (the default bake of examples/table measured
/// 9% at 256 spp); strongly forward-scattering media (g ≥ 0.6, where the
/// floor itself is tens of percent) need an explicit, higher threshold.
/// Non-finite pixels in the gate layer of either image also fail it.
///
/// Split in two so that the report can be built without rendering (tests,
/// or images rendered elsewhere): evaluateQa() + writeQaReport() work on given
/// images; renderAndEvaluateQa() renders them first.

#include <optional>
#include <string>
#include <vector>

#include "haze/scene/scene.h"
#include "haze/view/compare.h"
#include "haze/view/image.h"
#include "haze/view/render.h"

namespace haze::view {

/// Default gate threshold on the relative RMSE of the gate layer.
constexpr double kDefaultMaxRelativeError = 0.15;
/// Default gate layer.
constexpr const char* kDefaultGateLayer = "airlight";

struct QaSettings {
    double maxRelativeError = kDefaultMaxRelativeError; ///< > 0
    std::string gateLayer = kDefaultGateLayer;
    double epsilon = kDefaultRelativeEpsilon; ///< of the mean relative error
    /// Exposure of the PNG previews (stops); unset: automatic, so that the
    /// 99th percentile of the reference preview layer maps to 0.8.
    std::optional<double> exposureEv;
    bool halfExr = false; ///< write fields.exr / reference.exr as half floats
};

/// The outcome of one QA comparison.
struct QaResult {
    CompareResult comparison;  ///< every layer common to both images, with diff
    std::string gateLayer;
    double gateValue = 0;      ///< relative RMSE of the gate layer
    double threshold = 0;
    bool passed = false;
    std::vector<std::string> failures; ///< why it failed (empty when passed)
};

/// Where the images came from, recorded in the report. Everything optional.
struct QaProvenance {
    std::string scenePath;
    std::string fieldsDir;
    std::optional<RenderSettings> render; ///< the settings both renders used
    std::optional<Medium> medium;         ///< the resolved medium
    double fieldsSeconds = -1, referenceSeconds = -1; ///< < 0: unknown
    /// The fields render's in-scatter method and the lights it could not
    /// evaluate that way (inScatterNotes); unset: unknown.
    std::optional<InScatterMethod> inScatter;
    std::vector<std::string> inScatterNotes;
};

/// Compares `fields` against `reference` (every layer present in both; the
/// gate layer must be among them) and applies the gate. Throws haze::Error
/// for mismatched sizes, a missing gate layer or a non-positive threshold.
QaResult evaluateQa(const Image& fields, const Image& reference, const QaSettings& settings);

/// Writes the report into `dir` (created if missing): fields.exr,
/// reference.exr, fields.png, reference.png (the `combined` layer, else the
/// gate layer, tone-mapped with one exposure for both), diff.png (false
/// colour of the gate layer's |a−b| averaged over channels, divided by its
/// maximum, on a viridis ramp; the maximum is printed in the legend),
/// report.json (schemas/qa-report.schema.json) and report.html (one
/// self-contained page: images embedded as base64 data URIs, no external
/// resource; verdict, threshold and a table of figures per layer). Every file
/// is written atomically. Throws haze::Error naming the file that failed.
void writeQaReport(const std::string& dir, const Image& fields, const Image& reference, const QaResult& result,
                   const QaSettings& settings, const QaProvenance& provenance = {});

/// The report.json document (what writeQaReport writes), for callers that
/// print it. Starts with "generator" and "schema_version".
std::string qaReportJson(const QaResult& result, const QaSettings& settings, const QaProvenance& provenance,
                         double exposureEv);

/// Everything renderAndEvaluateQa() produced.
struct QaRun {
    Image fields, reference;
    QaResult result;
    QaProvenance provenance;
};

/// Renders `scene` with both methods and the same `render` settings (its
/// `method` is ignored), fields first so that bad assets fail before the slow
/// reference, then evaluates. Throws haze::Error from the renderers.
QaRun renderAndEvaluateQa(const scene::Scene& scene, const std::string& fieldsDir, const RenderSettings& render,
                          const QaSettings& settings, const RenderCallbacks& callbacks = {});

/// The `haze-view qa` subcommand: argv[0] is the subcommand name. Returns 0
/// when the gate passes, 1 when it fails or on bad input, 2 on a usage error.
int runQa(int argc, char** argv);

} // namespace haze::view
