#include "haze/view/compare.h"

#include "metrics_json.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <set>

#include <nlohmann/json.hpp>

#include "haze/format/error.h"
#include "haze/format/text.h"
#include "haze/format/version.h"

namespace haze::view {

const LayerMetrics* CompareResult::find(const std::string& name) const {
    for (const LayerMetrics& layer : layers)
        if (layer.name == name) return &layer;
    return nullptr;
}

namespace {

std::string quoted(const std::string& layer) { return "\"" + layer + "\""; }

std::string sizeText(const Image& image) {
    return std::to_string(image.width) + "x" + std::to_string(image.height);
}

std::string layerList(const Image& image) {
    std::string text;
    for (const Layer& layer : image.layers) text += (text.empty() ? "" : ", ") + quoted(layer.name);
    return text.empty() ? "none" : text;
}

void checkLayerShape(const Image& image, const Layer& layer, const std::string& name) {
    const std::size_t expected = std::size_t(image.width) * std::size_t(image.height) * std::size_t(std::max(layer.channels, 0));
    if (layer.channels <= 0 || layer.pixels.size() != expected)
        throw Error(name + ": layer " + quoted(layer.name) + " holds " + std::to_string(layer.pixels.size()) +
                    " floats, expected " + std::to_string(expected));
}

LayerMetrics compareLayer(const Layer& a, const Layer& b, const std::vector<unsigned char>& selected, double epsilon,
                          Layer* diff) {
    LayerMetrics m;
    m.name = b.name;
    m.channels = b.channels;
    double sumSquaredError = 0, sumSquaredReference = 0, sumRelative = 0;
    const std::size_t pixelCount = selected.size();
    const auto channels = std::size_t(b.channels);
    for (std::size_t p = 0; p < pixelCount; ++p) {
        if (!selected[p]) continue;
        ++m.pixels;
        for (std::size_t c = 0; c < channels; ++c) {
            const double va = a.pixels[p * channels + c], vb = b.pixels[p * channels + c];
            if (!std::isfinite(va) || !std::isfinite(vb)) {
                ++m.nonFinite;
                continue;
            }
            const double error = std::abs(va - vb);
            ++m.samples;
            sumSquaredError += error * error;
            sumSquaredReference += vb * vb;
            sumRelative += error / std::max(std::abs(vb), epsilon);
            m.referencePeak = std::max(m.referencePeak, std::abs(vb));
            m.maxAbsError = std::max(m.maxAbsError, error);
            if (diff) diff->pixels[p * channels + c] = float(error);
        }
    }
    const double inf = std::numeric_limits<double>::infinity();
    if (m.samples > 0) {
        const double n = double(m.samples);
        m.rmse = std::sqrt(sumSquaredError / n);
        m.referenceRms = std::sqrt(sumSquaredReference / n);
        m.meanRelativeError = sumRelative / n;
    }
    m.relativeRmse = m.referenceRms > 0 ? m.rmse / m.referenceRms : (m.rmse > 0 ? inf : 0.0);
    if (m.rmse == 0)
        m.psnrDb = inf;
    else
        m.psnrDb = m.referencePeak > 0 ? 20.0 * std::log10(m.referencePeak / m.rmse) : -inf;
    return m;
}

} // namespace

CompareResult compareImages(const Image& a, const Image& b, const CompareOptions& options, const std::string& nameA,
                            const std::string& nameB, const std::string& nameMask) {
    const std::string both = nameA + " vs " + nameB;
    if (!(options.epsilon > 0) || !std::isfinite(options.epsilon))
        throw Error(both + ": epsilon must be a positive number, got " + formatFigure(options.epsilon));
    if (a.width != b.width || a.height != b.height)
        throw Error(both + ": image sizes differ (" + nameA + " is " + sizeText(a) + ", " + nameB + " is " +
                    sizeText(b) + ")");
    if (a.width <= 0 || a.height <= 0) throw Error(both + ": images are empty (" + sizeText(a) + ")");

    // Which layers, in which order.
    std::vector<std::string> names = options.layers;
    if (names.empty()) {
        std::set<std::string> inA, inB;
        for (const Layer& layer : a.layers) inA.insert(layer.name);
        for (const Layer& layer : b.layers) inB.insert(layer.name);
        if (inA != inB)
            throw Error(both + ": layers differ (" + nameA + ": " + layerList(a) + "; " + nameB + ": " + layerList(b) +
                        "); pass --layer to compare one");
        for (const Layer& layer : b.layers) names.push_back(layer.name);
    }
    if (names.empty()) throw Error(both + ": the images have no layers");

    const std::size_t pixelCount = std::size_t(a.width) * std::size_t(a.height);
    std::vector<unsigned char> selected(pixelCount, 1);
    if (options.mask) {
        const Image& mask = *options.mask;
        if (mask.width != a.width || mask.height != a.height)
            throw Error(nameMask + ": mask is " + sizeText(mask) + ", but " + both + " are " + sizeText(a));
        if (mask.layers.empty()) throw Error(nameMask + ": mask has no layers");
        const Layer& first = mask.layers.front();
        checkLayerShape(mask, first, nameMask);
        std::size_t count = 0;
        for (std::size_t p = 0; p < pixelCount; ++p) {
            // `> threshold` is false for NaN, so NaN mask pixels are not selected.
            selected[p] = first.pixels[p * std::size_t(first.channels)] > kMaskThreshold;
            count += selected[p];
        }
        if (count == 0)
            throw Error(nameMask + ": mask selects no pixel (first channel of layer " + quoted(first.name) + " > " +
                        formatFigure(kMaskThreshold) + ")");
    }

    CompareResult result;
    result.width = a.width;
    result.height = a.height;
    if (options.computeDiff) {
        result.diff.width = a.width;
        result.diff.height = a.height;
    }
    for (const std::string& name : names) {
        const Layer* la = a.find(name);
        const Layer* lb = b.find(name);
        if (!la || !lb)
            throw Error(both + ": layer " + quoted(name) + " is missing from " + (!la ? nameA : nameB) + " (" +
                        nameA + ": " + layerList(a) + "; " + nameB + ": " + layerList(b) + ")");
        checkLayerShape(a, *la, nameA);
        checkLayerShape(b, *lb, nameB);
        if (la->channels != lb->channels)
            throw Error(both + ": layer " + quoted(name) + " has " + std::to_string(la->channels) + " channels in " +
                        nameA + " but " + std::to_string(lb->channels) + " in " + nameB);
        if (result.find(name)) throw Error(both + ": layer " + quoted(name) + " requested twice");
        Layer* diff = options.computeDiff ? &result.diff.addLayer(name, lb->channels) : nullptr;
        result.layers.push_back(compareLayer(*la, *lb, selected, options.epsilon, diff));
    }
    return result;
}

std::string compareReportJson(const CompareResult& result, const CompareSources& sources, double epsilon) {
    nlohmann::ordered_json doc;
    doc["generator"] = std::string("haze-view ") + kHazeVersion;
    doc["schema_version"] = kJsonSchemaVersion;
    doc["test"] = sources.test;
    doc["reference"] = sources.reference;
    doc["mask"] = sources.mask.empty() ? nlohmann::ordered_json(nullptr) : nlohmann::ordered_json(sources.mask);
    doc["width"] = result.width;
    doc["height"] = result.height;
    doc["epsilon"] = epsilon;
    nlohmann::ordered_json layers = nlohmann::ordered_json::array();
    for (const LayerMetrics& m : result.layers) layers.push_back(layerMetricsJson(m));
    doc["layers"] = std::move(layers);
    return doc.dump(2) + "\n";
}

std::string formatFigure(double value) {
    if (std::isnan(value)) return "nan";
    return formatNumber(value); // "inf" / "-inf" as printf prints them
}

} // namespace haze::view
