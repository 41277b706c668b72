#pragma once
/// \file compare.h
/// Error figures between a test image A and a reference image B, per layer
/// (`haze-view compare`, and the figures of `haze-view qa`).
///
/// For one layer, let S be the set of samples (pixel, channel) of the pixels
/// selected by the mask (all pixels without a mask), M = |S|, and a_s, b_s the
/// values of A and B. Samples where a or b is not finite are counted in
/// `nonFinite` and left out of every figure below (M counts finite samples).
///
///  - RMSE                = sqrt( Σ_S (a−b)² / M )
///  - reference RMS       = sqrt( Σ_S b² / M )
///  - relative RMSE       = RMSE / reference RMS   (0 when both are 0;
///                          +∞ when only the reference RMS is 0)
///  - mean relative error = Σ_S |a−b| / max(|b|, ε) / M, with ε =
///                          CompareOptions::epsilon (default
///                          kDefaultRelativeEpsilon = 1e-3, absolute, in the
///                          images' units) so that black reference pixels do
///                          not divide by zero
///  - reference peak      = max_S |b|
///  - PSNR (dB)           = 20·log10(reference peak / RMSE)   (+∞ when RMSE
///                          is 0; −∞ when the peak is 0 and RMSE is not)
///  - max abs error       = max_S |a−b|
///
/// All pure computation: no I/O, thread-safe, throws haze::Error for bad input.

#include <cstdint>
#include <string>
#include <vector>

#include "haze/view/image.h"

namespace haze::view {

/// ε of the mean relative error (absolute, image units).
constexpr double kDefaultRelativeEpsilon = 1e-3;
/// Mask threshold: a pixel is selected when the mask's first channel > this.
constexpr double kMaskThreshold = 0.5;

/// Figures of one layer (definitions in the file comment).
struct LayerMetrics {
    std::string name;
    int channels = 0;
    std::int64_t pixels = 0;    ///< pixels selected by the mask
    std::int64_t samples = 0;   ///< finite samples M used for the figures
    std::int64_t nonFinite = 0; ///< samples left out because a or b is NaN/∞
    double rmse = 0;
    double referenceRms = 0;
    double relativeRmse = 0;
    double meanRelativeError = 0;
    double referencePeak = 0;
    double psnrDb = 0;
    double maxAbsError = 0;
};

struct CompareOptions {
    /// Layers to compare; empty: every layer (then A and B must have the same
    /// layer names and channel counts).
    std::vector<std::string> layers;
    /// Optional mask (not owned), same size as the images: pixels where the
    /// first channel of its first layer > kMaskThreshold are compared.
    const Image* mask = nullptr;
    double epsilon = kDefaultRelativeEpsilon;
    /// Also fill CompareResult::diff.
    bool computeDiff = false;
};

struct CompareResult {
    int width = 0, height = 0;
    std::vector<LayerMetrics> layers; ///< in B's layer order (or the requested order)
    /// |a−b| per layer and channel (0 outside the mask and at non-finite
    /// samples), when CompareOptions::computeDiff.
    Image diff;
    /// The figures of `name`, or nullptr.
    const LayerMetrics* find(const std::string& name) const;
};

/// Compares test image `a` against reference `b`. `nameA`, `nameB` (and
/// `nameMask`) name the images in error messages (normally their paths).
/// Throws haze::Error naming both images for a size mismatch, a layer missing
/// from either, a channel-count mismatch, a mask of the wrong size, a mask
/// that selects no pixel, or ε ≤ 0.
CompareResult compareImages(const Image& a, const Image& b, const CompareOptions& options,
                            const std::string& nameA = "A", const std::string& nameB = "B",
                            const std::string& nameMask = "mask");

/// Where the compared images came from, for the JSON report.
struct CompareSources {
    std::string test;      ///< A
    std::string reference; ///< B
    std::string mask;      ///< empty: none
};

/// The JSON document of `haze-view compare --json` (schemas/compare.schema.json):
/// starts with "generator" and "schema_version"; non-finite figures
/// (relative RMSE, PSNR) are written as null. Pretty-printed, ends with '\n'.
std::string compareReportJson(const CompareResult& result, const CompareSources& sources, double epsilon);

/// A figure as text for tables: "%.6g", "inf", "-inf" or "nan".
std::string formatFigure(double value);

/// The `haze-view compare` subcommand: argv[0] is the subcommand name, the
/// options follow. Prints to stdout/stderr; returns 0 when compared, 1 for
/// unreadable or mismatched images, 2 for a usage error.
int runCompare(int argc, char** argv);

} // namespace haze::view
