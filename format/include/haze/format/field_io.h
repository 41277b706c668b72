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
    /// ε ≥ 0 of error-bounded quantisation (format/SPEC.md §6.7). 0: lossless
    /// (float32) or plain half rounding (float16). > 0: before storing, every
    /// shell's coefficients are rounded to a power-of-two step so that each
    /// stored value (after float16 rounding, for a half grid) is within ε·D of
    /// the input, D = mean |DC| of that shell and channel (quantizeCoefficients
    /// in quantize.h); the low bits become zero and the file compresses better.
    /// With Float16, precision is chosen per grid: a coefficient grid where
    /// half rounding alone breaks the bound in some shell is written as float32
    /// (the bound wins), the others as half (halfMeetsBound in quantize.h; the
    /// result says which). 1e-3 is what haze-bake uses.
    double relativeTolerance = 0;
    /// An SRF with FieldMetadata::srfColour is stored as its scalar field,
    /// one float grid per coefficient, and the colour (format 2.0, SPEC
    /// §6.8): a third of the values. false: RGB grids, format 1.0, for
    /// readers of 1.x.
    bool scalarSrf = true;
};

/// What writeField() did.
struct FieldWriteResult {
    /// The SRF was stored as colour × scalar field (format 2.0).
    bool scalarSrf = false;
    /// `haze:storage` as written: Float16 when at least one grid is saved as half.
    StoragePrecision precision = StoragePrecision::Float32;
    /// Per coefficient grid sh_NN: saved as half (OpenVDB's is_saved_as_half_float).
    std::vector<bool> gridSavedAsHalf;
    /// `haze:quantization_tolerance` as written: the bound relative to the
    /// unquantised bake, including any quantisation the input already carried
    /// (FieldMetadata::quantizationTolerance); 0 when the key is absent.
    double quantizationTolerance = 0;
    bool quantizationChangedValues = false; ///< some coefficient was rounded
};

/// Writes `field` to `path` atomically: a unique temporary file in the same
/// folder, then rename(); on any failure the temporary is removed and an
/// existing file at `path` is untouched. Throws haze::Error naming the path.
/// Refuses a field that fails validate(), a negative or non-finite
/// relativeTolerance, and (without a tolerance) float16 values beyond the
/// half range. The same field and options always give the same bytes.
FieldWriteResult writeField(const Field& field, const std::string& path, const FieldWriteOptions& options = {});

/// Reads a whole field. Throws haze::Error naming the path for a missing,
/// truncated or corrupted file, a file that is not a haze field, an unknown
/// major version (naming both versions), wrong grid names, types or shapes,
/// or non-finite coefficients.
Field readField(const std::string& path);

/// The RGB SRF a reader rebuilds from a scalar SRF (SPEC §6.8): layout,
/// order and metadata of `srf` (which has srfColour), coefficient k of
/// channel c = colour[c] · s_k in float32, s_k from the one-channel `scalar`
/// (rounded to float16 first where roundToHalf[k], as stored).
Field expandScalarSrf(const Field& srf, const Field& scalar, const std::vector<bool>& roundToHalf);

/// For writers that build a haze asset with OpenVDB directly (format/SPEC.md
/// §6.3): the `haze:grid_sha256` placeholder for grids sh_00 … sh_{count−1}
/// (store it in the file metadata before writing), and the in-place patch
/// of the real digests once the file is written. readField() refuses to
/// parse the grids of a file without the key. Throws haze::Error naming the
/// file when a grid is missing or the placeholder is not found.
std::string gridHashPlaceholder(int gridCount);
void sealGridHashes(const std::string& path, int gridCount);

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
    /// Non-empty when `grids` was not read: the grid names, count or
    /// `haze:grid_sha256` failed the checks made before OpenVDB may parse a
    /// grid (readField() throws this message).
    std::string gridsUnread;
};
/// Reads the file metadata and, when the grids pass the checks made before
/// parsing (names, count, haze:grid_sha256), their metadata; no coefficient
/// is read. Throws like readField() for a file that is not a readable haze
/// asset at all (truncated container, foreign file, unknown major, bad layout).
FieldFileInfo readFieldInfo(const std::string& path);

} // namespace haze
