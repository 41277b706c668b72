#pragma once
/// \file image.h
/// Float images with named layers, and their EXR / PNG files. Only
/// viewer/src/image_io.cpp includes OpenEXR.

#include <string>
#include <vector>

namespace haze::view {

/// One named layer: `channels` floats per pixel (3 = RGB, 1 = Z), row-major,
/// top row first.
struct Layer {
    std::string name;      ///< "airlight", "surface", "combined", "depth", ...
    int channels = 3;
    std::vector<float> pixels;
};

struct Image {
    int width = 0, height = 0;
    std::vector<Layer> layers;
    /// The layer called `name`, or nullptr.
    const Layer* find(const std::string& name) const;
    Layer* find(const std::string& name);
    /// Adds a zeroed layer and returns it.
    Layer& addLayer(const std::string& name, int channels);
};

/// Multi-layer OpenEXR: channels "<layer>.R/.G/.B" for RGB layers and
/// "<layer>.Z" for one-channel layers; half or float; written atomically.
/// Throws haze::Error naming the path.
void writeExr(const Image& image, const std::string& path, bool half = false);
/// Reads an EXR written by writeExr or by another tool: channels grouped into
/// layers by the prefix before the last '.'; a bare "R,G,B" (or "Y") image
/// becomes one layer named "" (empty). Throws haze::Error naming the path for
/// an unreadable, truncated or non-EXR file.
Image readExr(const std::string& path);

/// Tone-mapped 8-bit sRGB preview of an RGB layer: value · 2^exposure,
/// clamped, sRGB-encoded. Written atomically; throws haze::Error.
void writePng(const Layer& rgb, int width, int height, double exposureEv, const std::string& path);

} // namespace haze::view
