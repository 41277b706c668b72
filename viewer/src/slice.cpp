#include "haze/view/slice.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/sh.h"

namespace haze::view {

namespace {

std::string lowerExtension(const std::string& path) {
    const std::size_t dot = path.rfind('.');
    const std::size_t slash = path.find_last_of('/');
    if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return {};
    std::string ext = path.substr(dot);
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    return ext;
}

} // namespace

Image sliceShell(const Field& field, const SliceOptions& options, const std::string& context) {
    const ShellLayout& layout = field.layout;
    layout.check(context);
    sh::checkOrder(field.shOrder, context.c_str());
    if (options.shell < 0 || options.shell >= layout.nShells)
        throw Error(context + ": shell " + std::to_string(options.shell) + " out of range (the field has " +
                    std::to_string(layout.nShells) + " shells: 0 to " + std::to_string(layout.nShells - 1) + ")");
    if (field.coefficients.size() != layout.sampleCount() * std::size_t(field.sampleStride()))
        throw Error(context + ": " + std::to_string(field.coefficients.size()) + " coefficients, the layout needs " +
                    std::to_string(layout.sampleCount() * std::size_t(field.sampleStride())));

    const int n = field.coefficientCount();
    const int channels = field.channelCount();
    // Weights applied to each sample's coefficients: y0 alone for the DC
    // term, the whole basis toward the direction for a reconstruction.
    std::vector<double> weights(std::size_t(n), 0.0);
    if (options.direction) {
        const Vec3 d = *options.direction;
        const double length = std::sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
        if (!std::isfinite(length) || length == 0)
            throw Error(context + ": --dir must be a non-zero finite vector");
        sh::evaluateBasis(field.shOrder, d.x / length, d.y / length, d.z / length, weights.data());
    } else {
        weights[0] = 0.5 / std::sqrt(std::acos(-1.0)); // y0 = 1/(2√π)
    }

    Image image;
    image.width = layout.nPhi;
    image.height = layout.nTheta;
    Layer& layer = image.addLayer(options.direction ? "reconstruction" : "dc", channels);
    for (int j = 0; j < layout.nTheta; ++j)
        for (int k = 0; k < layout.nPhi; ++k) {
            const float* sample = field.sample(options.shell, j, k);
            float* out = layer.pixels.data() + (std::size_t(j) * std::size_t(layout.nPhi) + std::size_t(k)) * std::size_t(channels);
            for (int c = 0; c < channels; ++c) {
                const float* coefficients = sample + c * n;
                double sum = 0;
                for (int i = 0; i < n; ++i) sum += weights[std::size_t(i)] * double(coefficients[i]);
                out[c] = float(sum);
            }
        }
    return image;
}

void writeSliceImage(const Image& slice, const std::string& path, double exposureEv) {
    if (slice.layers.size() != 1) throw Error(path + ": a slice image has exactly one layer");
    const std::string ext = lowerExtension(path);
    if (ext == ".exr")
        writeExr(slice, path, false);
    else if (ext == ".png")
        writePng(slice.layers.front(), slice.width, slice.height, exposureEv, path);
    else
        throw Error(path + ": unknown output extension \"" + ext + "\" (use .exr or .png)");
}

} // namespace haze::view
