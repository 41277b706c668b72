#pragma once
/// \file field_io.h
/// Reading and writing field assets as OpenVDB files (`.srf.vdb`, `.oof.vdb`;
/// format/SPEC.md). The only haze module that includes OpenVDB.

#include <cstdint>
#include <string>
#include <vector>

#include "haze/format/field.h"

namespace haze {

enum class StoragePrecision { Float32, Float16 };
enum class Compression { Blosc, Zip, None };

struct FieldWriteOptions {
    StoragePrecision precision = StoragePrecision::Float32;
    Compression compression = Compression::Blosc;
};

/// Writes `field` to `path` atomically: a unique temporary file in the same
/// folder, then rename(); on any failure the temporary is removed and an
/// existing file at `path` is untouched. Throws haze::Error naming the path.
/// Refuses a field that fails validate().
void writeField(const Field& field, const std::string& path, const FieldWriteOptions& options = {});

/// Reads a whole field. Throws haze::Error naming the path for a missing,
/// truncated or corrupted file, a file that is not a haze field, an unknown
/// major version (naming both versions), wrong grid names, types or shapes,
/// or non-finite coefficients.
Field readField(const std::string& path);

/// What `haze-view info` shows, read without loading any coefficient.
struct GridInfo {
    std::string name;       ///< "sh_00" ...
    std::string valueType;  ///< OpenVDB type name, "float" or "vec3s"
    std::int64_t activeVoxels = 0;
    std::int32_t bboxMin[3] = {0, 0, 0}, bboxMax[3] = {0, 0, 0};
    bool savedAsHalf = false;
};
struct FieldFileInfo {
    std::string path;
    std::int64_t fileSizeBytes = 0;
    int versionMajor = 0, versionMinor = 0;
    std::string compression;  ///< "blosc", "zip" or "none"
    Field header;             ///< kind, order, layout, metadata; no coefficients
    std::vector<GridInfo> grids;
};
/// Reads the metadata and grid descriptors only (fast). Throws like readField().
FieldFileInfo readFieldInfo(const std::string& path);

} // namespace haze
