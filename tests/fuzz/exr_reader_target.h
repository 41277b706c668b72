#pragma once
/// \file exr_reader_target.h
/// One fuzz input for the EXR reader that `haze-view compare` uses: the bytes
/// as a `.exr` file, read with haze::view::readExr().

#include "fuzz/fuzz_support.h"
#include "haze/view/image.h"

namespace haze::fuzz {

/// Throws ContractViolation when readExr() breaks its contract (see
/// fuzz_support.h) or returns an image whose layers do not hold
/// width × height × channels floats.
inline void checkExrFile(const std::string& path) {
    try {
        const view::Image image = view::readExr(path);
        require(image.width > 0 && image.height > 0, path + ": readExr returned an empty image");
        require(!image.layers.empty(), path + ": readExr returned an image without layers");
        for (const view::Layer& layer : image.layers)
            require(layer.channels > 0 && layer.pixels.size() == std::size_t(image.width) * std::size_t(image.height) *
                                                                     std::size_t(layer.channels),
                    path + ": layer \"" + layer.name + "\" does not hold width × height × channels floats");
    } catch (const Error& e) {
        requireNamesFile(e, path);
    }
}

inline int fuzzExrReader(const std::uint8_t* data, std::size_t size) {
    static const std::string path = scratchPath("image", ".exr");
    return runOrAbort([&] {
        writeBytes(path, data, size);
        checkExrFile(path);
    });
}

} // namespace haze::fuzz
