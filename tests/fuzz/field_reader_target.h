#pragma once
/// \file field_reader_target.h
/// One fuzz input for the asset reader: the bytes as a `.srf.vdb` file, read
/// with readFieldInfo() (metadata only) and readField() (everything).

#include <cmath>

#include "fuzz/fuzz_support.h"
#include "haze/format/field_io.h"

namespace haze::fuzz {

/// Reads `path` both ways. Throws ContractViolation when a reader breaks its
/// contract: an exception other than haze::Error, a message without the path,
/// or a field it returns that is not valid (wrong coefficient count,
/// non-finite values, failing validate()).
inline void checkFieldFile(const std::string& path) {
    try {
        const FieldFileInfo info = readFieldInfo(path);
        // Grids are listed unless they failed the checks made before parsing.
        require(info.gridsUnread.empty() ? int(info.grids.size()) == info.header.coefficientCount()
                                         : info.grids.empty() && info.gridsUnread.find(path) != std::string::npos,
                path + ": readFieldInfo returned " + std::to_string(info.grids.size()) + " grids for SH order " +
                    std::to_string(info.header.shOrder) + (info.gridsUnread.empty() ? "" : " (" + info.gridsUnread + ")"));
    } catch (const Error& e) {
        requireNamesFile(e, path);
    }
    try {
        const Field field = readField(path);
        require(field.coefficients.size() == field.layout.sampleCount() * std::size_t(field.sampleStride()),
                path + ": readField returned " + std::to_string(field.coefficients.size()) +
                    " coefficients, the layout needs " +
                    std::to_string(field.layout.sampleCount() * std::size_t(field.sampleStride())));
        for (float c : field.coefficients) require(std::isfinite(c), path + ": readField returned a non-finite coefficient");
        const auto issues = validate(field);
        require(issues.empty(), path + ": readField returned a field that fails validate(): " +
                                    (issues.empty() ? std::string() : issues.front().where + ": " + issues.front().message));
        // A field that loads must also evaluate without touching memory outside it.
        std::vector<float> out(std::size_t(field.sampleStride()));
        const ShellLayout& g = field.layout;
        for (double t : {0.0, 0.5, 1.0, 2.0})
            field.evaluate(g.centre + Vec3(0.3, 0.8, -0.5) * (g.rMin + t * (g.rMax - g.rMin)), out.data());
    } catch (const Error& e) {
        requireNamesFile(e, path);
    }
}

inline int fuzzFieldReader(const std::uint8_t* data, std::size_t size) {
    static const std::string path = scratchPath("field", ".srf.vdb");
    return runOrAbort([&] {
        writeBytes(path, data, size);
        checkFieldFile(path);
    });
}

} // namespace haze::fuzz
