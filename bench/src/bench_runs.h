#pragma once
// The measurements of haze-bench (bench/README.md). Each returns its tables,
// plots and a JSON object; timings are wall-clock seconds on `threads` threads.

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench_report.h"
#include "haze/view/render.h"

namespace haze::bench {

struct Section {
    std::vector<Table> tables;
    std::vector<std::pair<std::string, Plot>> plots; ///< file name, plot
    nlohmann::json json;
};

struct RunConfig {
    std::string scenePath;  ///< examples/table/scene.gltf
    std::string outputDir;  ///< fields, plots, table.md, results.json
    int threads = 2;
    bool quick = false;     ///< smaller sweeps (a smoke test, not the table)
};

/// The fields method's frame time (median over `frames` frames of one
/// FieldsRenderer, after a warm-up frame) and its stages in render order.
struct FrameTiming {
    double seconds = 0;  ///< median frame
    double fastest = 0;  ///< fastest frame
    std::vector<std::pair<std::string, double>> stages;
    view::FieldsRenderer::FrameStatistics statistics; ///< of the last frame
    std::string describe() const;
    nlohmann::json stagesJson() const;
};
FrameTiming fieldsFrameTiming(const scene::Scene& scene, const view::FieldSet& fields,
                              const view::RenderSettings& settings, int frames);

/// The paper's configuration on the example scene: bake (with the bare
/// Embree ceiling), file sizes float/half, the half-storage error per shell.
Section paperBake(const RunConfig& config);
/// Render: fields at 512², 32 planes, 128² lattice against the reference at
/// the spp of equal error; lattice points per second per core.
Section paperRender(const RunConfig& config);
/// Only the fields frame time of paperRender(), with the assets of
/// `fieldsDir` (a quick check while working on the renderer).
Section frameOnly(const RunConfig& config, const std::string& fieldsDir);
/// Scaling sweeps: bake cost and triangle count; render against lights,
/// occluders, planes and lattice size.
Section scaling(const RunConfig& config);

} // namespace haze::bench
