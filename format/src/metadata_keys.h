#pragma once
// The file-level metadata keys of a field asset (format/SPEC.md §6.2), in
// one table that drives reading, writing, the reserved keys and validation.
// Internal to format/ (no OpenVDB here: values are haze::MetadataValue; the
// OpenVDB side converts them in field_metadata.cpp).

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "haze/format/field.h"
#include "haze/format/field_io.h"

namespace haze::detail {

constexpr const char* kKeyFormat = "haze:format";
constexpr const char* kKeyGridSha256 = "haze:grid_sha256";
constexpr const char* kKeyCoefficientSha256 = "haze:coefficient_sha256";

/// The MetadataValue alternative a key holds, named as OpenVDB names it.
enum class MetaType { Int32, Int64, Double, String, Vec3d };
const char* metaTypeName(MetaType type);
/// Whether `value` holds the alternative of `type`.
bool holds(const MetadataValue& value, MetaType type);

/// What the file says beyond the Field: versions and storage facts.
struct FileHeader {
    int major = 0, minor = 0;
    bool savedAsHalf = false;
    std::string compression;
    std::string coefficientSha256;
};

/// What the writer knows beyond the Field.
struct WriteFacts {
    bool scalarSrf = false;     ///< stored as colour × scalar (format 2.0)
    bool half = false;          ///< some grid saved as half
    Compression compression = Compression::Blosc;
    double quantizationTolerance = 0;
    std::string coefficientSha256;
    int gridCount = 0;
};

struct ReadContext {
    Field& field;
    FileHeader& header;
    const std::string& path;
};

enum class Presence {
    Required,
    RequiredForSrf, ///< required for an SRF, optional (fallback) for an OOF
    Optional,       ///< fallback when absent
};

struct MetadataKey {
    const char* name;
    MetaType type;
    Presence presence;
    /// The value of an absent optional key; empty: an absent key is not read.
    std::optional<MetadataValue> fallback;
    const char* fixed = nullptr;   ///< the only value a reader accepts, if any
    int sinceMajor = 1;            ///< the format version that introduced the key
    /// Stores the (present or fallback) value into the field; throws haze::Error naming the path.
    void (*read)(const MetadataValue& value, ReadContext& context) = nullptr;
    /// The value to write; empty: the key is not written for this field.
    std::optional<MetadataValue> (*write)(const Field& field, const WriteFacts& facts) = nullptr;
    /// The validation rule of the member it fills (validate()), if any.
    void (*check)(const Field& field, std::vector<ValidationIssue>& issues) = nullptr;
};

/// Every key this build interprets, in reading order (the format key first,
/// then the versions, the layout, the provenance, the storage).
const std::vector<MetadataKey>& metadataKeys();
/// Whether `name` is one of metadataKeys() (all other keys are extras).
bool isReservedKey(const std::string& name);

/// SPEC §6.2.1: 16 numbers, shortest round-trip form, single spaces.
std::string formatMatrix(const Affine& transform);
Affine parseMatrix(const std::string& text, const std::string& path);

} // namespace haze::detail
