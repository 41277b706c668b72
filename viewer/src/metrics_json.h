#pragma once
// JSON of comparison figures, shared by `compare --json` and the QA report
// (schemas/compare.schema.json and schemas/qa-report.schema.json use the
// same per-layer object). Internal to the viewer: nlohmann types stay out of
// the public headers.

#include <cmath>

#include <nlohmann/json.hpp>

#include "haze/view/compare.h"

namespace haze::view {

/// A finite double, or null (JSON has no inf/NaN).
inline nlohmann::ordered_json jsonFigure(double value) {
    if (std::isfinite(value)) return value;
    return nullptr;
}

inline nlohmann::ordered_json layerMetricsJson(const LayerMetrics& m) {
    nlohmann::ordered_json layer;
    layer["name"] = m.name;
    layer["channels"] = m.channels;
    layer["pixels"] = m.pixels;
    layer["samples"] = m.samples;
    layer["non_finite"] = m.nonFinite;
    layer["rmse"] = jsonFigure(m.rmse);
    layer["reference_rms"] = jsonFigure(m.referenceRms);
    layer["relative_rmse"] = jsonFigure(m.relativeRmse);
    layer["mean_relative_error"] = jsonFigure(m.meanRelativeError);
    layer["reference_peak"] = jsonFigure(m.referencePeak);
    layer["psnr_db"] = jsonFigure(m.psnrDb);
    layer["max_abs_error"] = jsonFigure(m.maxAbsError);
    return layer;
}

} // namespace haze::view
