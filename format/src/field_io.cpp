// Field assets as OpenVDB files (format/SPEC.md). The only translation unit
// that includes OpenVDB: it is slow to compile, so everything VDB lives here.
#include "haze/format/field_io.h"

#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <map>
#include <sstream>

#include "haze/format/atomic_file.h"
#include "haze/format/error.h"
#include "haze/format/hash.h"
#include "haze/format/quantize.h"
#include "haze/format/sh.h"
#include "haze/format/version.h"

namespace haze {
namespace {

// ---- Metadata keys and fixed values (SPEC §6) ------------------------------

constexpr const char* kKeyFormat = "haze:format";
constexpr const char* kKeyVersionMajor = "haze:format_version_major";
constexpr const char* kKeyVersionMinor = "haze:format_version_minor";
constexpr const char* kKeyKind = "haze:kind";
constexpr const char* kKeyShOrder = "haze:sh_order";
constexpr const char* kKeyShBasis = "haze:sh_basis";
constexpr const char* kKeyCentre = "haze:centre";
constexpr const char* kKeyBoundingRadius = "haze:bounding_radius";
constexpr const char* kKeyNShells = "haze:n_shells";
constexpr const char* kKeyRMin = "haze:r_min";
constexpr const char* kKeyRMax = "haze:r_max";
constexpr const char* kKeyRadialSpacing = "haze:radial_spacing";
constexpr const char* kKeyNTheta = "haze:n_theta";
constexpr const char* kKeyNPhi = "haze:n_phi";
constexpr const char* kKeyPolarAxis = "haze:polar_axis";
constexpr const char* kKeyAzimuthZero = "haze:azimuth_zero";
constexpr const char* kKeySigmaT = "haze:sigma_t";
constexpr const char* kKeyWorldFromObject = "haze:world_from_object";
constexpr const char* kKeySourceFile = "haze:source_file";
constexpr const char* kKeyNodeName = "haze:node_name";
constexpr const char* kKeySourceMeshHash = "haze:source_mesh_hash";
constexpr const char* kKeyBakeParametersHash = "haze:bake_parameters_hash";
constexpr const char* kKeyBakeParameters = "haze:bake_parameters";
constexpr const char* kKeyGenerator = "haze:generator";
constexpr const char* kKeyRaysPerSample = "haze:rays_per_sample";
constexpr const char* kKeyProjectionNoise = "haze:projection_noise";
constexpr const char* kKeyFarField = "haze:far_field";
constexpr const char* kKeyFarFieldRadius = "haze:far_field_radius";
constexpr const char* kKeyStorage = "haze:storage";
constexpr const char* kKeyCompression = "haze:compression";
constexpr const char* kKeyCoefficientSha256 = "haze:coefficient_sha256";
constexpr const char* kKeyGridSha256 = "haze:grid_sha256";
constexpr const char* kKeyQuantizationTolerance = "haze:quantization_tolerance";
constexpr const char* kKeySrfColour = "haze:srf_colour";

constexpr const char* kShBasisName = "real-orthonormal-condon-shortley-zpolar";
constexpr const char* kRadialSpacingGeometric = "geometric";
constexpr const char* kPolarAxis = "+Y";
constexpr const char* kAzimuthZero = "+Z";

/// Every key this build interprets; all others go to FieldMetadata::extra.
const std::set<std::string>& reservedKeys() {
    static const std::set<std::string> keys = {
        kKeyFormat, kKeyVersionMajor, kKeyVersionMinor, kKeyKind, kKeyShOrder, kKeyShBasis, kKeyCentre,
        kKeyBoundingRadius, kKeyNShells, kKeyRMin, kKeyRMax, kKeyRadialSpacing, kKeyNTheta, kKeyNPhi,
        kKeyPolarAxis, kKeyAzimuthZero, kKeySigmaT, kKeyWorldFromObject, kKeySourceFile, kKeyNodeName,
        kKeySourceMeshHash, kKeyBakeParametersHash, kKeyBakeParameters, kKeyGenerator, kKeyRaysPerSample,
        kKeyProjectionNoise, kKeyFarField, kKeyFarFieldRadius, kKeyStorage, kKeyCompression,
        kKeyCoefficientSha256, kKeyGridSha256, kKeyQuantizationTolerance, kKeySrfColour};
    return keys;
}

void initializeOpenVdb() {
    static std::once_flag once;
    std::call_once(once, [] { openvdb::initialize(); });
}

std::string gridName(int n) {
    char name[16];
    std::snprintf(name, sizeof name, "sh_%02d", n);
    return name;
}

// ---- Typed metadata access -------------------------------------------------

template <class T> struct MetaTypeName;
template <> struct MetaTypeName<bool> { static constexpr const char* value = "bool"; };
template <> struct MetaTypeName<std::int32_t> { static constexpr const char* value = "int32"; };
template <> struct MetaTypeName<std::int64_t> { static constexpr const char* value = "int64"; };
template <> struct MetaTypeName<float> { static constexpr const char* value = "float"; };
template <> struct MetaTypeName<double> { static constexpr const char* value = "double"; };
template <> struct MetaTypeName<std::string> { static constexpr const char* value = "string"; };
template <> struct MetaTypeName<openvdb::Vec3d> { static constexpr const char* value = "vec3d"; };

/// The value of `key` if present; throws when present with another type.
template <class T>
const T* findMeta(const openvdb::MetaMap& meta, const std::string& key, const std::string& path) {
    const openvdb::Metadata::ConstPtr base = meta[key];
    if (!base) return nullptr;
    const auto* typed = dynamic_cast<const openvdb::TypedMetadata<T>*>(base.get());
    if (!typed)
        throw Error(path + ": metadata " + key + " has type " + base->typeName() + ", expected " +
                    MetaTypeName<T>::value);
    return &typed->value();
}

template <class T> T requiredMeta(const openvdb::MetaMap& meta, const std::string& key, const std::string& path) {
    const T* value = findMeta<T>(meta, key, path);
    if (!value) throw Error(path + ": required metadata " + key + " is missing");
    return *value;
}

template <class T>
T optionalMeta(const openvdb::MetaMap& meta, const std::string& key, const std::string& path, T fallback) {
    const T* value = findMeta<T>(meta, key, path);
    return value ? *value : fallback;
}

std::string requireValue(const openvdb::MetaMap& meta, const std::string& key, const std::string& path,
                         const char* expected) {
    const std::string value = requiredMeta<std::string>(meta, key, path);
    if (value != expected)
        throw Error(path + ": metadata " + key + " = \"" + value + "\" is not supported (this reader knows \"" +
                    expected + "\")");
    return value;
}

/// SPEC §6.2: 16 numbers, row-major, separated by single spaces, printed in the
/// shortest form that reads back to the same double (std::to_chars) so the
/// transform round-trips exactly and independently of the C locale.
std::string formatMatrix(const Affine& transform) {
    std::string text;
    const auto values = transform.toMatrix4();
    for (std::size_t i = 0; i < values.size(); ++i) {
        char buffer[64];
        const auto result = std::to_chars(buffer, buffer + sizeof buffer, values[i]);
        if (i) text += ' ';
        text.append(buffer, result.ptr);
    }
    return text;
}

Affine parseMatrix(const std::string& text, const std::string& path) {
    std::array<double, 16> values{};
    const char* p = text.data();
    const char* end = text.data() + text.size();
    for (std::size_t i = 0; i < values.size(); ++i) {
        while (p < end && *p == ' ') ++p;
        const auto result = std::from_chars(p, end, values[i]);
        if (result.ec != std::errc())
            throw Error(path + ": metadata " + kKeyWorldFromObject + ": number " + std::to_string(i + 1) +
                        " of 16 is missing or malformed in \"" + text + "\"");
        p = result.ptr;
    }
    while (p < end && *p == ' ') ++p;
    if (p != end)
        throw Error(path + ": metadata " + kKeyWorldFromObject + ": trailing text after 16 numbers in \"" + text +
                    "\"");
    if (values[12] != 0 || values[13] != 0 || values[14] != 0 || values[15] != 1)
        throw Error(path + ": metadata " + kKeyWorldFromObject + ": last row must be 0 0 0 1 (an affine transform)");
    return Affine::fromMatrix4(values);
}

const char* compressionName(Compression c) {
    switch (c) {
    case Compression::Blosc: return "blosc";
    case Compression::Zip: return "zip";
    case Compression::None: return "none";
    }
    return "none";
}

/// Hash of the coefficients as a reader will see them (SPEC §6.3): SHA-256 of
/// Field::coefficients as little-endian IEEE float32 in its sample-major order.
/// The writer hashes the values of grids saved as half after half rounding
/// (`roundToHalf[n]` for coefficient n; Field's order puts it at index mod N).
std::string coefficientHash(const std::vector<float>& values, const std::vector<bool>& roundToHalf) {
    const std::size_t nCoeff = roundToHalf.size();
    Sha256 hash;
    constexpr std::size_t kChunk = 4096;
    std::uint32_t words[kChunk];
    std::uint8_t bytes[kChunk * 4];
    for (std::size_t start = 0; start < values.size(); start += kChunk) {
        const std::size_t count = std::min(kChunk, values.size() - start);
        for (std::size_t n = 0; n < count; ++n) {
            float v = values[start + n];
            if (roundToHalf[(start + n) % nCoeff]) v = float(openvdb::math::half(v)); // the conversion OpenVDB's writer applies
            std::memcpy(&words[n], &v, 4);
            for (int b = 0; b < 4; ++b) bytes[4 * n + b] = std::uint8_t(words[n] >> (8 * b));
        }
        hash.update(bytes, count * 4);
    }
    return hash.hexDigest();
}

// ---- Extra (unknown) metadata ----------------------------------------------

openvdb::Metadata::Ptr toOpenVdb(const MetadataValue& value) {
    return std::visit(
        [](const auto& v) -> openvdb::Metadata::Ptr {
            using T = std::decay_t<decltype(v)>;
            if constexpr (std::is_same_v<T, Vec3>)
                return openvdb::Metadata::Ptr(new openvdb::Vec3DMetadata(openvdb::Vec3d(v.x, v.y, v.z)));
            else
                return openvdb::Metadata::Ptr(new openvdb::TypedMetadata<T>(v));
        },
        value);
}

/// Converts a metadata value of a type MetadataValue can hold; false otherwise.
bool fromOpenVdb(const openvdb::Metadata& meta, MetadataValue& out) {
    if (auto* b = dynamic_cast<const openvdb::BoolMetadata*>(&meta)) out = b->value();
    else if (auto* i = dynamic_cast<const openvdb::Int32Metadata*>(&meta)) out = i->value();
    else if (auto* l = dynamic_cast<const openvdb::Int64Metadata*>(&meta)) out = l->value();
    else if (auto* f = dynamic_cast<const openvdb::FloatMetadata*>(&meta)) out = f->value();
    else if (auto* d = dynamic_cast<const openvdb::DoubleMetadata*>(&meta)) out = d->value();
    else if (auto* s = dynamic_cast<const openvdb::StringMetadata*>(&meta)) out = s->value();
    else if (auto* v = dynamic_cast<const openvdb::Vec3DMetadata*>(&meta))
        out = Vec3(v->value().x(), v->value().y(), v->value().z());
    else return false;
    return true;
}

// ---- Versioning ------------------------------------------------------------

/// The one place where files of older versions are brought up to the
/// current in-memory model (SPEC §8). 1.0 needs nothing: 2.0 only adds a
/// way to store an SRF (no haze:srf_colour: RGB grids, as in 1.0); a later
/// minor adds a `minor < …` branch here that fills in its keys. Libraries do
/// not log: callers that care see the version in FieldFileInfo.
void upgradeMetadata(openvdb::MetaMap& /*meta*/, int major, int minor, const std::string& path) {
    if (major < kFieldFormatMajorInitial || major > kFieldFormatMajor || minor < kFieldFormatMinorInitial)
        throw Error(path + ": cannot upgrade format version " + std::to_string(major) + "." + std::to_string(minor));
}

struct VersionedHeader {
    int major = 0, minor = 0;
    Field header;
    bool savedAsHalf = false;
    std::string compression;
    std::string coefficientSha256;
};

VersionedHeader parseHeader(openvdb::MetaMap meta, const std::string& path) {
    VersionedHeader out;
    const std::string* format = findMeta<std::string>(meta, kKeyFormat, path);
    if (!format)
        throw Error(path + ": not a haze field asset (OpenVDB file without " + std::string(kKeyFormat) +
                    " metadata)");
    if (*format != kFieldFormatName)
        throw Error(path + ": not a haze field asset (" + kKeyFormat + " = \"" + *format + "\", expected \"" +
                    kFieldFormatName + "\")");
    out.major = requiredMeta<std::int32_t>(meta, kKeyVersionMajor, path);
    out.minor = requiredMeta<std::int32_t>(meta, kKeyVersionMinor, path);
    const std::string supported = std::to_string(kFieldFormatMajor) + "." + std::to_string(kFieldFormatMinor);
    const std::string found = std::to_string(out.major) + "." + std::to_string(out.minor);
    if (out.major > kFieldFormatMajor)
        throw Error(path + ": format version " + found + " is newer than this reader supports (" + supported + ")");
    if (out.major < kFieldFormatMajorInitial || out.minor < 0)
        throw Error(path + ": format version " + found + " is not supported by this reader (" + supported + ")");
    upgradeMetadata(meta, out.major, out.minor, path);

    Field& f = out.header;
    f.kind = parseFieldKind(requiredMeta<std::string>(meta, kKeyKind, path), path + ": metadata " + kKeyKind);
    f.shOrder = requiredMeta<std::int32_t>(meta, kKeyShOrder, path);
    if (f.shOrder < 1 || f.shOrder > sh::kMaxOrder)
        throw Error(path + ": metadata " + kKeyShOrder + " = " + std::to_string(f.shOrder) + " outside [1, " +
                    std::to_string(sh::kMaxOrder) + "]");
    requireValue(meta, kKeyShBasis, path, kShBasisName);
    requireValue(meta, kKeyRadialSpacing, path, kRadialSpacingGeometric);
    requireValue(meta, kKeyPolarAxis, path, kPolarAxis);
    requireValue(meta, kKeyAzimuthZero, path, kAzimuthZero);

    ShellLayout& g = f.layout;
    const openvdb::Vec3d c = requiredMeta<openvdb::Vec3d>(meta, kKeyCentre, path);
    g.centre = Vec3(c.x(), c.y(), c.z());
    g.boundingRadius = requiredMeta<double>(meta, kKeyBoundingRadius, path);
    g.nShells = requiredMeta<std::int32_t>(meta, kKeyNShells, path);
    g.nTheta = requiredMeta<std::int32_t>(meta, kKeyNTheta, path);
    g.nPhi = requiredMeta<std::int32_t>(meta, kKeyNPhi, path);
    g.rMin = requiredMeta<double>(meta, kKeyRMin, path);
    g.rMax = requiredMeta<double>(meta, kKeyRMax, path);
    g.check(path);

    FieldMetadata& m = f.metadata;
    m.generator = requiredMeta<std::string>(meta, kKeyGenerator, path);
    m.nodeName = requiredMeta<std::string>(meta, kKeyNodeName, path);
    m.sourceMeshHash = requiredMeta<std::string>(meta, kKeySourceMeshHash, path);
    m.worldFromObject = parseMatrix(requiredMeta<std::string>(meta, kKeyWorldFromObject, path), path);
    m.sigmaT = f.kind == FieldKind::SourceRadiance ? requiredMeta<double>(meta, kKeySigmaT, path)
                                                    : optionalMeta<double>(meta, kKeySigmaT, path, 0.0);
    m.sourceFile = optionalMeta<std::string>(meta, kKeySourceFile, path, "");
    m.bakeParametersHash = optionalMeta<std::string>(meta, kKeyBakeParametersHash, path, "");
    m.bakeParametersJson = optionalMeta<std::string>(meta, kKeyBakeParameters, path, "");
    m.raysPerSample = optionalMeta<std::int64_t>(meta, kKeyRaysPerSample, path, 0);
    m.projectionNoise = optionalMeta<double>(meta, kKeyProjectionNoise, path, 0.0);
    const std::string farField = optionalMeta<std::string>(meta, kKeyFarField, path, "none");
    if (farField == "none") m.farField = FarField::None;
    else if (farField == "cap") m.farField = FarField::Cap;
    else
        throw Error(path + ": metadata " + kKeyFarField + " = \"" + farField +
                    "\" is not supported (expected \"none\" or \"cap\")");
    m.farFieldRadius = optionalMeta<double>(meta, kKeyFarFieldRadius, path, 0.0);
    m.quantizationTolerance = optionalMeta<double>(meta, kKeyQuantizationTolerance, path, 0.0);
    if (meta[kKeySrfColour]) {
        if (out.major < kFieldFormatMajorScalarSrf)
            throw Error(path + ": metadata " + kKeySrfColour + " needs format version 2.0 or later (the file says " +
                        found + ")");
        const openvdb::Vec3d c = requiredMeta<openvdb::Vec3d>(meta, kKeySrfColour, path);
        std::array<float, 3> colour{};
        for (int a = 0; a < 3; ++a) {
            colour[std::size_t(a)] = float(c[a]);
            // float32 values exactly, so the channels are one float multiply (SPEC §6.8)
            if (!(double(colour[std::size_t(a)]) == c[a]))
                throw Error(path + ": metadata " + kKeySrfColour + " component " + std::to_string(a) + " = " +
                            std::to_string(c[a]) + " is not a float32 value");
        }
        m.srfColour = colour; // the rest is checked by validate()
    }

    const std::string storage = requiredMeta<std::string>(meta, kKeyStorage, path);
    if (storage != "float32" && storage != "float16")
        throw Error(path + ": metadata " + kKeyStorage + " = \"" + storage +
                    "\" is not supported (expected \"float32\" or \"float16\")");
    out.savedAsHalf = storage == "float16";
    out.compression = optionalMeta<std::string>(meta, kKeyCompression, path, "");
    out.coefficientSha256 = optionalMeta<std::string>(meta, kKeyCoefficientSha256, path, "");

    for (auto it = meta.beginMeta(); it != meta.endMeta(); ++it) {
        if (reservedKeys().count(it->first) || !it->second) continue;
        MetadataValue value;
        // Types outside MetadataValue (SPEC §6.4) cannot be carried; they are dropped.
        if (fromOpenVdb(*it->second, value)) m.extra.emplace(it->first, std::move(value));
    }
    return out;
}

// ---- File access -------------------------------------------------------------

/// Cheap checks before OpenVDB sees the file, so the common mistakes get a
/// plain message (OpenVDB's are about streams, not files).
std::int64_t checkFile(const std::string& path) {
    std::error_code ec;
    const auto status = std::filesystem::status(path, ec);
    if (ec || !std::filesystem::exists(status)) throw Error(path + ": cannot open: no such file");
    if (!std::filesystem::is_regular_file(status)) throw Error(path + ": cannot open: not a regular file");
    const auto size = std::filesystem::file_size(path, ec);
    if (ec) throw Error(path + ": cannot read its size: " + ec.message());
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error(path + ": cannot open: " + std::strerror(errno));
    if (size == 0) throw Error(path + ": empty file (not an OpenVDB file)");
    unsigned char magic[8] = {};
    in.read(reinterpret_cast<char*>(magic), 8);
    std::int64_t value = 0;
    for (int b = 7; b >= 0; --b) value = (value << 8) | magic[b];
    if (in.gcount() != 8 || value != std::int64_t(openvdb::OPENVDB_MAGIC))
        throw Error(path + ": not an OpenVDB file (bad magic)");
    return std::int64_t(size);
}

/// Bounds-checked walk over the OpenVDB container before OpenVDB parses it.
/// OpenVDB trusts the counts and lengths it reads (a truncated file makes
/// MetaMap::readMeta loop over billions of entries from a failed stream), so
/// every count, string length, metadata size and grid offset is checked here
/// against the file size first. Layout (OpenVDB file format 222–224): magic,
/// file version, library version, has-offsets flag, 36-byte UUID, file
/// MetaMap, grid count, then per grid a descriptor (name, type, instance
/// parent, grid/block/end offsets) followed by the grid at its offset, which
/// starts with its compression flags and its own MetaMap.
class ContainerScan {
public:
    ContainerScan(const std::string& path, std::uint64_t size) : mPath(path), mSize(size), mIn(path, std::ios::binary) {
        if (!mIn) throw Error(path + ": cannot open: " + std::strerror(errno));
    }

    void run() {
        skip(8); // magic, checked by checkFile
        const std::uint32_t version = u32("file version");
        if (version < kMinFileVersion || version > openvdb::OPENVDB_FILE_VERSION)
            throw Error(mPath + ": OpenVDB file version " + std::to_string(version) + " is not supported (" +
                        std::to_string(kMinFileVersion) + "–" + std::to_string(openvdb::OPENVDB_FILE_VERSION) + ")");
        skip(8); // library major, minor
        char hasOffsets = 0;
        read(&hasOffsets, 1, "header");
        if (hasOffsets != 1) throw Error(mPath + ": OpenVDB file without grid offsets (not written by haze)");
        skip(36); // UUID
        metaMap("file metadata", true);
        const std::int32_t grids = i32("grid count");
        if (grids < 0 || grids > kMaxGrids)
            throw Error(mPath + ": corrupted: grid count " + std::to_string(grids));
        for (std::int32_t g = 0; g < grids; ++g) {
            const std::string where = "grid descriptor " + std::to_string(g);
            const std::string descriptorName = text(where);
            string(where); // grid type
            const std::string instanceParent = text(where);
            const std::int64_t gridPos = i64(where), blockPos = i64(where), endPos = i64(where);
            if (!(std::int64_t(mPos) <= gridPos && gridPos <= blockPos && blockPos <= endPos))
                throw Error(mPath + ": corrupted: " + where + " has inconsistent offsets");
            if (std::uint64_t(endPos) > mSize)
                throw Error(mPath + ": truncated: grid " + std::to_string(g) + " ends at byte " +
                            std::to_string(endPos) + " of a " + std::to_string(mSize) + "-byte file");
            mSections.push_back({descriptorName, std::uint64_t(gridPos), std::uint64_t(endPos)});
            seek(std::uint64_t(gridPos));
            skip(4); // compression flags
            metaMap("grid " + std::to_string(g) + " metadata", false);
            // Then its transform (unless it is an instance): a map type name
            // whose length OpenVDB allocates unchecked (the field_reader
            // fuzzer made it ask for 2 GB), then fixed-size map data.
            if (instanceParent.empty()) {
                const std::string transformWhere = "grid " + std::to_string(g) + " transform";
                const std::string mapType = text(transformWhere);
                if (mapType.empty() || mapType.size() > 64)
                    throw Error(mPath + ": corrupted: " + transformWhere + " has a map type name of " +
                                std::to_string(mapType.size()) + " bytes");
            }
            if (mPos > std::uint64_t(blockPos))
                throw Error(mPath + ": corrupted: grid " + std::to_string(g) + " metadata overruns its data");
            seek(std::uint64_t(endPos));
        }
        if (mPos != mSize)
            throw Error(mPath + ": corrupted: " + std::to_string(mSize - mPos) + " unexpected bytes after the last grid");
    }

private:
    static constexpr std::uint32_t kMinFileVersion = 222; // per-grid compression flags
    static constexpr std::int32_t kMaxGrids = 4096;

    [[noreturn]] void truncated(const std::string& where) {
        throw Error(mPath + ": truncated: " + where + " runs past the end of the file (" + std::to_string(mSize) +
                    " bytes)");
    }
    void read(void* out, std::uint64_t n, const std::string& where) {
        if (n > mSize - mPos) truncated(where);
        mIn.read(static_cast<char*>(out), std::streamsize(n));
        if (!mIn) throw Error(mPath + ": read error in " + where);
        mPos += n;
    }
    void seek(std::uint64_t at) {
        if (at > mSize) truncated("an offset");
        mIn.seekg(std::streamoff(at));
        mPos = at;
    }
    void skip(std::uint64_t n) {
        if (n > mSize - mPos) truncated("the header");
        seek(mPos + n);
    }
    std::uint32_t u32(const std::string& where) {
        unsigned char b[4];
        read(b, 4, where);
        return std::uint32_t(b[0]) | std::uint32_t(b[1]) << 8 | std::uint32_t(b[2]) << 16 | std::uint32_t(b[3]) << 24;
    }
    std::int32_t i32(const std::string& where) { return std::int32_t(u32(where)); }
    std::int64_t i64(const std::string& where) {
        const std::uint64_t lo = u32(where), hi = u32(where);
        return std::int64_t(lo | hi << 32);
    }
    void string(const std::string& where) {
        const std::uint32_t length = u32(where);
        if (length > mSize - mPos) truncated(where);
        skip(length);
    }
    /// Byte size of OpenVDB's fixed-size metadata types; −1 for variable or unknown.
    static int fixedMetadataSize(const std::string& type) {
        static const std::pair<const char*, int> kSizes[] = {
            {"bool", 1},   {"int32", 4},  {"int64", 8},  {"float", 4},  {"double", 8}, {"vec2i", 8},
            {"vec2s", 8},  {"vec2d", 16}, {"vec3i", 12}, {"vec3s", 12}, {"vec3d", 24}, {"vec4i", 16},
            {"vec4s", 16}, {"vec4d", 32}, {"mat4s", 64}, {"mat4d", 128}};
        for (const auto& [name, size] : kSizes)
            if (type == name) return size;
        return -1;
    }
    std::string text(const std::string& where) {
        const std::uint32_t length = u32(where);
        if (length > mSize - mPos) truncated(where);
        std::string out(length, '\0');
        read(out.data(), length, where);
        return out;
    }
    void metaMap(const std::string& where, bool fileLevel) {
        const std::int32_t count = i32(where);
        // Each entry takes at least 12 bytes (three length fields).
        if (count < 0 || std::uint64_t(count) > (mSize - mPos) / 12)
            throw Error(mPath + ": corrupted: " + where + " claims " + std::to_string(count) + " entries");
        for (std::int32_t n = 0; n < count; ++n) {
            const std::string key = text(where);
            const std::string type = text(where);
            const std::uint64_t valueAt = mPos;
            const std::uint32_t valueSize = u32(where);
            seek(valueAt);
            // OpenVDB reads a value of a known type by its type, not by the
            // recorded size: a mismatch would misalign every later read.
            const int fixed = fixedMetadataSize(type);
            if (fixed >= 0 && std::uint32_t(fixed) != valueSize)
                throw Error(mPath + ": corrupted: " + where + " entry \"" + key + "\" of type " + type + " has " +
                            std::to_string(valueSize) + " bytes, expected " + std::to_string(fixed));
            if (fileLevel && key == kKeyGridSha256) {
                // A string value is stored as its byte count and its bytes.
                mGridHashOffset = mPos + 4;
                mGridHash = text(where);
            } else if (type == "__delayedload") {
                delayedLoad(where + " entry \"" + key + "\"");
            } else if (type == "bool") {
                // OpenVDB loads the byte as a C++ bool: anything but 0 or 1 is
                // undefined behaviour (found by the field_reader fuzzer).
                skip(4);
                unsigned char value = 0;
                read(&value, 1, where);
                if (value > 1)
                    throw Error(mPath + ": corrupted: " + where + " entry \"" + key + "\" of type bool holds " +
                                std::to_string(value));
            } else {
                string(where); // the value: a byte count and the bytes
            }
        }
    }

    /// OpenVDB's per-grid delayed-load metadata (io::DelayedLoadMetadata):
    /// a leaf count, then a leaf mask and optionally per-leaf compressed
    /// sizes, each raw or as a Blosc buffer with its byte count. OpenVDB
    /// allocates the count and the buffer sizes it reads without checking
    /// them against the entry (the field_reader fuzzer's input asked for
    /// 4 GB), so both are checked here: every buffer inside the entry, and a
    /// Blosc buffer's uncompressed size equal to what the count needs.
    void delayedLoad(const std::string& where) {
        const std::uint32_t size = u32(where);
        if (size > mSize - mPos) truncated(where);
        const std::uint64_t end = mPos + size;
        if (size == 0) return;
        auto bad = [&](const std::string& what) {
            throw Error(mPath + ": corrupted: " + where + " (delayed-load metadata): " + what);
        };
        if (size < 12) bad(std::to_string(size) + " bytes is too short");
        const std::uint32_t count = u32(where);
        if (count > mSize) bad("leaf count " + std::to_string(count) + " exceeds the file size");
        auto buffer = [&](const char* what, std::uint64_t elementSize) {
            if (end - mPos < 4) bad(std::string(what) + " size runs past the entry");
            const std::uint32_t bytes = u32(where);
            if (bytes == 0xffffffffu && elementSize == 8) return; // no compressed sizes stored
            const std::uint64_t need = std::uint64_t(count) * elementSize;
            if (bytes == 0) {
                if (need > end - mPos) bad(std::string(what) + " of " + std::to_string(count) + " entries runs past the entry");
                skip(need);
                return;
            }
            if (bytes > end - mPos || bytes < 16) bad(std::string(what) + " buffer of " + std::to_string(bytes) + " bytes does not fit the entry");
            unsigned char header[16];
            read(header, 16, where);
            const std::uint32_t nbytes = std::uint32_t(header[4]) | std::uint32_t(header[5]) << 8 |
                                         std::uint32_t(header[6]) << 16 | std::uint32_t(header[7]) << 24;
            // OpenVDB pads buffers under 128 bytes to 128 before compressing
            // them (compression::BLOSC_PAD_BYTES).
            const std::uint64_t padded = std::max<std::uint64_t>(need, 128);
            if (nbytes != padded)
                bad(std::string(what) + " decompresses to " + std::to_string(nbytes) + " bytes, " +
                    std::to_string(count) + " entries need " + std::to_string(padded));
            skip(bytes - 16);
        };
        buffer("leaf mask", 1);
        buffer("compressed sizes", 8);
        seek(end);
    }

    std::string mPath;
    std::uint64_t mSize;
    std::ifstream mIn;
    std::uint64_t mPos = 0;

public:
    struct Section {
        std::string name;
        std::uint64_t begin = 0, end = 0;
    };
    const std::vector<Section>& sections() const { return mSections; }
    /// File offset of the `haze:grid_sha256` text, 0 when absent.
    std::uint64_t gridHashOffset() const { return mGridHashOffset; }
    const std::string& gridHash() const { return mGridHash; }

    /// SHA-256 of the bytes [begin, end) of one grid section.
    std::string hashSection(const Section& section) {
        seek(section.begin);
        Sha256 hash;
        char buffer[1 << 16];
        for (std::uint64_t left = section.end - section.begin; left > 0;) {
            const std::uint64_t n = std::min<std::uint64_t>(left, sizeof buffer);
            read(buffer, n, "grid " + section.name);
            hash.update(buffer, std::size_t(n));
            left -= n;
        }
        return hash.hexDigest();
    }

    /// The `haze:grid_sha256` value for these sections, in coefficient order.
    std::string gridHashes(int nCoeff, bool placeholder) {
        std::string value;
        for (int n = 0; n < nCoeff; ++n) {
            const std::string name = gridName(n);
            const auto it = std::find_if(mSections.begin(), mSections.end(),
                                         [&](const Section& sec) { return sec.name == name; });
            if (it == mSections.end()) throw Error(mPath + ": grid " + name + " is missing");
            if (n) value += ' ';
            value += name + ":" + (placeholder ? std::string(64, '0') : hashSection(*it));
        }
        return value;
    }

    /// Checks every grid section against `haze:grid_sha256` before OpenVDB
    /// parses any of it (grid metadata, transform or tree): OpenVDB does not
    /// survive arbitrary damage there (heap corruption for single flipped
    /// bits in Blosc streams; 2 GB allocations from damaged roots, delayed-
    /// load metadata and transform names, all found by the field_reader
    /// fuzzer). Every section must be listed and match; listed grids that
    /// are missing are left to the grid-count check, which names them.
    void verifyGridHashes() {
        if (mGridHashOffset == 0)
            throw Error(mPath + ": no " + std::string(kKeyGridSha256) +
                        ": its grids cannot be verified before they are parsed (format/SPEC.md §6.3); "
                        "rewrite the asset with haze-bake");
        std::map<std::string, std::string> listed;
        std::istringstream entries(mGridHash);
        for (std::string entry; entries >> entry;) {
            const std::size_t colon = entry.find(':');
            if (colon == std::string::npos)
                throw Error(mPath + ": corrupted: " + kKeyGridSha256 + " entry \"" + entry + "\" has no ':'");
            listed[entry.substr(0, colon)] = entry.substr(colon + 1);
        }
        for (const Section& section : mSections) {
            const auto it = listed.find(section.name);
            if (it == listed.end())
                throw Error(mPath + ": corrupted: grid " + section.name + " is not covered by " + kKeyGridSha256);
            if (hashSection(section) != it->second)
                throw Error(mPath + ": corrupted: grid data do not match " + kKeyGridSha256);
        }
    }

private:
    std::vector<Section> mSections;
    std::uint64_t mGridHashOffset = 0;
    std::string mGridHash;
};

/// Runs `body`, turning every OpenVDB and standard exception into haze::Error
/// naming the file: a corrupted file can make OpenVDB throw from deep inside.
template <class Body> auto guarded(const std::string& path, const char* what, Body&& body) {
    try {
        return body();
    } catch (const Error&) {
        throw;
    } catch (const openvdb::Exception& e) {
        throw Error(path + ": " + what + ": " + e.what());
    } catch (const std::bad_alloc&) {
        throw Error(path + ": " + what + ": out of memory (corrupted size field?)");
    } catch (const std::exception& e) {
        throw Error(path + ": " + what + ": " + e.what());
    }
}

template <class GridT> void checkGridShape(const openvdb::GridBase& grid, const ShellLayout& g, const std::string& path) {
    const openvdb::CoordBBox bbox = grid.evalActiveVoxelBoundingBox();
    const openvdb::CoordBBox expected(openvdb::Coord(0, 0, 0),
                                      openvdb::Coord(g.nShells - 1, g.nTheta - 1, g.nPhi - 1));
    const auto active = grid.activeVoxelCount();
    if (active != openvdb::Index64(g.sampleCount()) || bbox != expected) {
        std::ostringstream s;
        s << path << ": grid " << grid.getName() << ": " << active << " active voxels in " << bbox.min() << "–"
          << bbox.max() << ", expected " << g.sampleCount() << " in " << expected.min() << "–" << expected.max();
        throw Error(s.str());
    }
    if (!grid.transform().isIdentity())
        throw Error(path + ": grid " + grid.getName() + ": transform is not the identity (SPEC §4)");
}

/// The grids in coefficient order sh_00 … sh_{N−1}. OpenVDB hands grids back
/// sorted by name, not in file order, so they are matched by name.
/// Coefficient index of each grid name, in the given order; throws for a
/// wrong count, an unexpected or a repeated name. Works on the descriptors'
/// names alone, so it runs before any grid is parsed.
std::vector<int> coefficientIndices(const std::vector<std::string>& names, const Field& f, const std::string& path) {
    const int nCoeff = f.coefficientCount();
    if (int(names.size()) != nCoeff)
        throw Error(path + ": holds " + std::to_string(names.size()) + " grids, SH order " +
                    std::to_string(f.shOrder) + " needs " + std::to_string(nCoeff));
    std::vector<int> indices;
    std::vector<bool> seen(static_cast<std::size_t>(nCoeff), false);
    for (const std::string& name : names) {
        int n = -1;
        for (int m = 0; m < nCoeff; ++m)
            if (name == gridName(m)) n = m;
        if (n < 0)
            throw Error(path + ": unexpected grid \"" + name + "\" (an order-" + std::to_string(f.shOrder) +
                        " field has grids sh_00 … " + gridName(nCoeff - 1) + ")");
        if (seen[std::size_t(n)]) throw Error(path + ": grid " + name + " appears twice");
        seen[std::size_t(n)] = true;
        indices.push_back(n);
    }
    return indices;
}

std::vector<openvdb::GridBase::Ptr> gridsInOrder(const openvdb::GridPtrVecPtr& grids, const Field& f,
                                                 const std::string& path) {
    std::vector<std::string> names;
    if (grids)
        for (const auto& grid : *grids) names.push_back(grid->getName());
    const std::vector<int> indices = coefficientIndices(names, f, path);
    std::vector<openvdb::GridBase::Ptr> ordered(static_cast<std::size_t>(f.coefficientCount()));
    for (std::size_t g = 0; g < indices.size(); ++g) ordered[std::size_t(indices[g])] = (*grids)[g];
    return ordered;
}

/// The grid names and count from the container's descriptors, then the
/// grids' hashes: both before OpenVDB parses any grid.
void checkGridsBeforeParsing(ContainerScan& scan, const Field& f, const std::string& path) {
    std::vector<std::string> names;
    for (const ContainerScan::Section& section : scan.sections()) names.push_back(section.name);
    coefficientIndices(names, f, path);
    scan.verifyGridHashes();
}

} // namespace

/// OpenVDB stamps every file with a random UUID (io::Archive::writeHeader),
/// which would make two bakes of the same inputs differ. The UUID sits at a
/// fixed place in the header (after the 8-byte magic, the file version, the
/// library major/minor and the grid-offsets flag); it is replaced by a
/// name-based UUID derived from the SHA-256 of everything after it, so the
/// same content always gets the same bytes (format/SPEC.md §"Determinism").
static void makeFileUuidDeterministic(const std::string& temporary, const std::string& path) {
    constexpr std::size_t kUuidOffset = 8 + 4 + 4 + 4 + 1, kUuidLength = 36;
    std::FILE* f = std::fopen(temporary.c_str(), "r+b");
    if (!f) throw Error(path + ": cannot reopen temporary file " + temporary);
    std::vector<unsigned char> bytes;
    unsigned char buffer[1 << 16];
    for (std::size_t n; (n = std::fread(buffer, 1, sizeof buffer, f)) > 0;) bytes.insert(bytes.end(), buffer, buffer + n);
    auto isUuid = [&] {
        if (bytes.size() < kUuidOffset + kUuidLength) return false;
        for (std::size_t i = 0; i < kUuidLength; ++i) {
            const char c = char(bytes[kUuidOffset + i]);
            const bool dash = i == 8 || i == 13 || i == 18 || i == 23;
            if (dash ? c != '-' : !std::isxdigit(static_cast<unsigned char>(c))) return false;
        }
        return true;
    };
    if (!isUuid()) {
        std::fclose(f);
        throw Error(path + ": write failed: unexpected OpenVDB header layout (no file UUID at byte 21)");
    }
    Sha256 hash;
    hash.update(bytes.data() + kUuidOffset + kUuidLength, bytes.size() - kUuidOffset - kUuidLength);
    const std::string hex = hash.hexDigest();
    // RFC 4122 layout, version 5 (name-based, SHA) and variant bits set.
    std::string uuid = hex.substr(0, 8) + "-" + hex.substr(8, 4) + "-5" + hex.substr(13, 3) + "-" +
                       "89ab"[std::stoi(hex.substr(16, 1), nullptr, 16) & 3] + hex.substr(17, 3) + "-" +
                       hex.substr(20, 12);
    const bool ok = std::fseek(f, long(kUuidOffset), SEEK_SET) == 0 &&
                    std::fwrite(uuid.data(), 1, kUuidLength, f) == kUuidLength;
    if (std::fclose(f) != 0 || !ok) throw Error(path + ": write failed while finalising " + temporary);
}

namespace {

// Patches the digests of the grid sections of `file` into its placeholder
// (same length, so no offset moves); `label` names the asset in messages.
void patchGridHashes(const std::string& file, const std::string& label, int gridCount) {
    std::error_code ec;
    const auto size = std::filesystem::file_size(file, ec);
    if (ec) throw Error(label + ": cannot read " + file + ": " + ec.message());
    std::string hashes;
    std::uint64_t offset = 0;
    {
        ContainerScan scan(file, size);
        scan.run();
        hashes = scan.gridHashes(gridCount, false);
        offset = scan.gridHashOffset();
        if (offset == 0 || hashes.size() != scan.gridHash().size())
            throw Error(label + ": write failed: cannot locate the " + kKeyGridSha256 + " placeholder in " + file);
    }
    std::fstream patch(file, std::ios::in | std::ios::out | std::ios::binary);
    patch.seekp(std::streamoff(offset));
    patch.write(hashes.data(), std::streamsize(hashes.size()));
    patch.close();
    if (!patch) throw Error(label + ": write failed: cannot update " + file);
}

} // namespace

std::string gridHashPlaceholder(int gridCount) {
    std::string value;
    for (int n = 0; n < gridCount; ++n) value += (n ? " " : "") + gridName(n) + ":" + std::string(64, '0');
    return value;
}

void sealGridHashes(const std::string& path, int gridCount) { patchGridHashes(path, path, gridCount); }

namespace {

/// The scalar field s of an SRF with srfColour: its channel whose colour is
/// 1, as a one-channel field (kind OOF only so that Field's channel count is
/// 1; it is never written as an OOF).
/// A zeroed field of `kind` with the order, layout and metadata of `like`.
Field allocatedLike(const Field& like, FieldKind kind) {
    Field f;
    f.kind = kind;
    f.shOrder = like.shOrder;
    f.layout = like.layout;
    f.metadata = like.metadata;
    f.allocate();
    return f;
}

Field scalarOfSrf(const Field& srf) {
    const std::size_t reference = std::size_t(srfColourReference(*srf.metadata.srfColour));
    Field scalar = allocatedLike(srf, FieldKind::ObjectOcclusion);
    const std::size_t n = std::size_t(srf.coefficientCount()), samples = srf.layout.sampleCount();
    for (std::size_t s = 0; s < samples; ++s)
        std::copy_n(srf.coefficients.data() + (s * 3 + reference) * n, n, scalar.coefficients.data() + s * n);
    return scalar;
}

} // namespace

Field expandScalarSrf(const Field& srf, const Field& scalar, const std::vector<bool>& roundToHalf) {
    Field out = allocatedLike(srf, FieldKind::SourceRadiance);
    const std::array<float, 3>& colour = *srf.metadata.srfColour;
    const std::size_t n = std::size_t(srf.coefficientCount()), samples = srf.layout.sampleCount();
    for (std::size_t s = 0; s < samples; ++s)
        for (std::size_t k = 0; k < n; ++k) {
            float v = scalar.coefficients[s * n + k];
            if (!roundToHalf.empty() && roundToHalf[k]) v = float(openvdb::math::half(v));
            for (std::size_t c = 0; c < 3; ++c) out.coefficients[(s * 3 + c) * n + k] = colour[c] * v;
        }
    return out;
}

FieldWriteResult writeField(const Field& input, const std::string& path, const FieldWriteOptions& options) {
    const auto issues = validate(input);
    if (!issues.empty()) {
        std::string message = path + ": refusing to write an invalid field: " + issues.front().where + ": " +
                              issues.front().message;
        if (issues.size() > 1) message += " (and " + std::to_string(issues.size() - 1) + " more)";
        throw Error(message);
    }
    for (const auto& [key, value] : input.metadata.extra)
        if (reservedKeys().count(key))
            throw Error(path + ": metadata extra key " + key + " collides with a key the format defines");
    const double epsilon = options.relativeTolerance;
    if (!std::isfinite(epsilon) || epsilon < 0)
        throw Error(path + ": relative tolerance " + std::to_string(epsilon) + " must be finite and ≥ 0");
    initializeOpenVdb();
    const bool wantHalf = options.precision == StoragePrecision::Float16;
    FieldWriteResult result;
    result.quantizationTolerance = input.metadata.quantizationTolerance;
    // An SRF of one colour is stored as its scalar field (format 2.0, SPEC
    // §6.8): quantisation and the grids below see it as a one-channel field.
    const bool scalarSrf = input.kind == FieldKind::SourceRadiance && input.metadata.srfColour && options.scalarSrf;
    result.scalarSrf = scalarSrf;
    Field scalar;
    if (scalarSrf) scalar = scalarOfSrf(input);
    const Field& source = scalarSrf ? scalar : input;
    // Precision per grid (SPEC §6.5): OpenVDB records half storage per grid.
    std::vector<bool> halfGrids(std::size_t(input.coefficientCount()), wantHalf);

    // Error-bounded quantisation (SPEC §6.7) works on a copy; the caller's
    // field stays as baked.
    Field quantized;
    const Field* toWrite = &source;
    if (epsilon > 0) {
        // A scalar SRF's bound must hold for the channels a reader rebuilds
        // (colour · s, rounded once): checked, and the scalar quantised again
        // with a slightly smaller ε where that rounding tips a value over it.
        double epsilonUsed = epsilon;
        for (int attempt = 0;; ++attempt) {
            quantized = source;
            // A grid where half rounding alone breaks the bound in some shell is
            // stored as float32 (the bound wins); the others as half.
            if (wantHalf) halfGrids = halfMeetsBound(source, epsilonUsed);
            const QuantizationResult q = quantizeCoefficients(quantized, epsilonUsed, halfGrids);
            if (!q.fits) throw Error(path + ": internal error: quantisation missed the bound of a float16 grid");
            result.quantizationChangedValues = q.changed;
            if (!scalarSrf || measureShellError(input, expandScalarSrf(input, quantized, halfGrids)).maxOverDc <= epsilon)
                break;
            if (attempt == 8) throw Error(path + ": internal error: quantisation of the scalar SRF missed the bound");
            epsilonUsed *= 1 - 1.0 / 256;
        }
        // Second rounding of an already quantised field: the errors add, and
        // its D moved by at most ε₀·D, hence ε₀ + ε + ε₀·ε.
        const double before = input.metadata.quantizationTolerance;
        if (result.quantizationChangedValues) result.quantizationTolerance = before + epsilon + before * epsilon;
        toWrite = &quantized;
    } else if (wantHalf && result.quantizationTolerance > 0) {
        // Plain half rounding on top of a quantised field voids its bound,
        // unless every value is already a half.
        for (const float v : source.coefficients)
            if (float(openvdb::math::half(v)) != v) {
                result.quantizationTolerance = 0;
                break;
            }
    }
    const bool half = std::find(halfGrids.begin(), halfGrids.end(), true) != halfGrids.end();
    result.precision = half ? StoragePrecision::Float16 : StoragePrecision::Float32;
    result.gridSavedAsHalf = halfGrids;
    const Field& field = *toWrite;
    {
        // Beyond ±65504 a half is infinite and the file would fail validation on read.
        const std::size_t nCoeff = std::size_t(field.coefficientCount());
        for (std::size_t n = 0; n < field.coefficients.size(); ++n)
            if (halfGrids[n % nCoeff] && !std::isfinite(float(openvdb::math::half(field.coefficients[n]))))
                throw Error(path + ": coefficient " + std::to_string(field.coefficients[n]) +
                            " is outside the float16 range (|x| < 65520); write float32 storage");
    }

    guarded(path, "write failed", [&] {
        const ShellLayout& g = field.layout;
        const int nCoeff = field.coefficientCount();
        const bool rgb = field.kind == FieldKind::SourceRadiance;
        const int stride = field.sampleStride();
        openvdb::GridPtrVec grids;
        for (int n = 0; n < nCoeff; ++n) {
            openvdb::GridBase::Ptr base;
            auto fill = [&](auto grid, auto valueAt) {
                auto accessor = grid->getAccessor();
                for (int i = 0; i < g.nShells; ++i)
                    for (int j = 0; j < g.nTheta; ++j)
                        for (int k = 0; k < g.nPhi; ++k)
                            accessor.setValue(openvdb::Coord(i, j, k), valueAt(field.sample(i, j, k)));
                // Exact-equality pruning folds constant leaves into active tiles:
                // smaller files, identical values.
                grid->pruneGrid(0.0f);
                base = grid;
            };
            if (rgb)
                fill(openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f)), [&](const float* s) {
                    return openvdb::Vec3s(s[0 * nCoeff + n], s[1 * nCoeff + n], s[2 * nCoeff + n]);
                });
            else
                fill(openvdb::FloatGrid::create(0.0f), [&](const float* s) { return s[n]; });
            (void)stride;
            base->setName(gridName(n));
            base->setSaveFloatAsHalf(halfGrids[std::size_t(n)]);
            grids.push_back(base);
        }

        const FieldMetadata& m = field.metadata;
        openvdb::MetaMap meta;
        meta.insertMeta(kKeyFormat, openvdb::StringMetadata(kFieldFormatName));
        // The oldest version that holds the field (SPEC §8), so 1.x readers
        // keep reading every OOF and every SRF of several colours.
        meta.insertMeta(kKeyVersionMajor,
                        openvdb::Int32Metadata(scalarSrf ? kFieldFormatMajorScalarSrf : kFieldFormatMajorInitial));
        meta.insertMeta(kKeyVersionMinor,
                        openvdb::Int32Metadata(scalarSrf ? kFieldFormatMinor : kFieldFormatMinorInitial));
        meta.insertMeta(kKeyKind, openvdb::StringMetadata(std::string(toString(input.kind))));
        meta.insertMeta(kKeyShOrder, openvdb::Int32Metadata(field.shOrder));
        meta.insertMeta(kKeyShBasis, openvdb::StringMetadata(kShBasisName));
        meta.insertMeta(kKeyCentre, openvdb::Vec3DMetadata(openvdb::Vec3d(g.centre.x, g.centre.y, g.centre.z)));
        meta.insertMeta(kKeyBoundingRadius, openvdb::DoubleMetadata(g.boundingRadius));
        meta.insertMeta(kKeyNShells, openvdb::Int32Metadata(g.nShells));
        meta.insertMeta(kKeyRMin, openvdb::DoubleMetadata(g.rMin));
        meta.insertMeta(kKeyRMax, openvdb::DoubleMetadata(g.rMax));
        meta.insertMeta(kKeyRadialSpacing, openvdb::StringMetadata(kRadialSpacingGeometric));
        meta.insertMeta(kKeyNTheta, openvdb::Int32Metadata(g.nTheta));
        meta.insertMeta(kKeyNPhi, openvdb::Int32Metadata(g.nPhi));
        meta.insertMeta(kKeyPolarAxis, openvdb::StringMetadata(kPolarAxis));
        meta.insertMeta(kKeyAzimuthZero, openvdb::StringMetadata(kAzimuthZero));
        meta.insertMeta(kKeySigmaT, openvdb::DoubleMetadata(m.sigmaT));
        meta.insertMeta(kKeyWorldFromObject, openvdb::StringMetadata(formatMatrix(m.worldFromObject)));
        meta.insertMeta(kKeySourceFile, openvdb::StringMetadata(m.sourceFile));
        meta.insertMeta(kKeyNodeName, openvdb::StringMetadata(m.nodeName));
        meta.insertMeta(kKeySourceMeshHash, openvdb::StringMetadata(m.sourceMeshHash));
        meta.insertMeta(kKeyBakeParametersHash, openvdb::StringMetadata(m.bakeParametersHash));
        meta.insertMeta(kKeyBakeParameters, openvdb::StringMetadata(m.bakeParametersJson));
        meta.insertMeta(kKeyGenerator, openvdb::StringMetadata(m.generator));
        meta.insertMeta(kKeyRaysPerSample, openvdb::Int64Metadata(m.raysPerSample));
        meta.insertMeta(kKeyProjectionNoise, openvdb::DoubleMetadata(m.projectionNoise));
        meta.insertMeta(kKeyFarField, openvdb::StringMetadata(m.farField == FarField::Cap ? "cap" : "none"));
        meta.insertMeta(kKeyFarFieldRadius, openvdb::DoubleMetadata(m.farFieldRadius));
        meta.insertMeta(kKeyStorage, openvdb::StringMetadata(half ? "float16" : "float32"));
        meta.insertMeta(kKeyCompression, openvdb::StringMetadata(compressionName(options.compression)));
        meta.insertMeta(kKeyCoefficientSha256,
                        openvdb::StringMetadata(
                            scalarSrf ? coefficientHash(expandScalarSrf(input, field, halfGrids).coefficients,
                                                        std::vector<bool>(halfGrids.size(), false))
                                      : coefficientHash(field.coefficients, halfGrids)));
        if (scalarSrf) {
            const std::array<float, 3>& c = *input.metadata.srfColour;
            meta.insertMeta(kKeySrfColour, openvdb::Vec3DMetadata(openvdb::Vec3d(c[0], c[1], c[2])));
        }
        // Only when quantised, so lossless files keep the bytes of earlier builds.
        if (result.quantizationTolerance > 0)
            meta.insertMeta(kKeyQuantizationTolerance, openvdb::DoubleMetadata(result.quantizationTolerance));
        // Patched after writing, once the grid sections' bytes exist (SPEC §6.3);
        // the placeholder has the final length so no offset moves.
        meta.insertMeta(kKeyGridSha256, openvdb::StringMetadata(gridHashPlaceholder(nCoeff)));
        for (const auto& [key, value] : m.extra) meta.insertMeta(key, *toOpenVdb(value));

        std::uint32_t flags = openvdb::io::COMPRESS_ACTIVE_MASK;
        if (options.compression == Compression::Blosc) flags |= openvdb::io::COMPRESS_BLOSC;
        if (options.compression == Compression::Zip) flags |= openvdb::io::COMPRESS_ZIP;

        writeFileAtomically(path, [&](const std::string& temporary) {
            guarded(path, "write failed", [&] {
                openvdb::io::File file(temporary);
                file.setCompression(flags);
                file.write(grids, meta);
                file.close();
                std::error_code ec;
                const auto size = std::filesystem::file_size(temporary, ec);
                if (size == 0 || ec) throw Error(path + ": write failed: temporary file " + temporary + " is empty");
                patchGridHashes(temporary, path, nCoeff);
                makeFileUuidDeterministic(temporary, path);
            });
        });
    });
    return result;
}

FieldFileInfo readFieldInfo(const std::string& path) {
    FieldFileInfo info;
    info.path = path;
    info.fileSizeBytes = checkFile(path);
    ContainerScan scan(path, std::uint64_t(info.fileSizeBytes));
    scan.run();
    initializeOpenVdb();
    guarded(path, "cannot read", [&] {
        openvdb::io::File file(path);
        file.open(false);
        VersionedHeader header = parseHeader(*file.getMetadata(), path);
        info.versionMajor = header.major;
        info.versionMinor = header.minor;
        info.compression = header.compression;
        info.header = std::move(header.header);
        const Field& f = info.header;
        const ShellLayout& g = f.layout;
        // Grid metadata and transforms are parsed below: checked first. A
        // damaged or unverifiable file still shows its file metadata; what
        // is wrong is reported by readField() (haze-view info's validation).
        try {
            checkGridsBeforeParsing(scan, f, path);
        } catch (const Error& e) {
            info.gridsUnread = e.what();
            file.close();
            return;
        }
        openvdb::GridPtrVecPtr grids = file.readAllGridMetadata();
        file.close();
        const int nCoeff = f.coefficientCount();
        const auto ordered = gridsInOrder(grids, f, path);
        const char* expectedType = f.kind == FieldKind::SourceRadiance && !f.metadata.srfColour ? "vec3s" : "float";
        for (int n = 0; n < nCoeff; ++n) {
            const auto& grid = ordered[std::size_t(n)];
            GridInfo gi;
            gi.name = grid->getName();
            gi.valueType = grid->valueType();
            if (gi.valueType != expectedType)
                throw Error(path + ": grid " + gi.name + " has value type " + gi.valueType + ", an " +
                            std::string(toString(f.kind)) + " needs " + expectedType);
            gi.savedAsHalf = grid->saveFloatAsHalf();
            const auto count = grid->getMetadata<openvdb::Int64Metadata>(openvdb::GridBase::META_FILE_VOXEL_COUNT);
            const auto bmin = grid->getMetadata<openvdb::Vec3IMetadata>(openvdb::GridBase::META_FILE_BBOX_MIN);
            const auto bmax = grid->getMetadata<openvdb::Vec3IMetadata>(openvdb::GridBase::META_FILE_BBOX_MAX);
            if (count) gi.activeVoxels = count->value();
            for (int a = 0; a < 3; ++a) {
                if (bmin) gi.bboxMin[a] = bmin->value()[a];
                if (bmax) gi.bboxMax[a] = bmax->value()[a];
            }
            const bool shapeOk = count && bmin && bmax && gi.activeVoxels == std::int64_t(g.sampleCount()) &&
                                 gi.bboxMin[0] == 0 && gi.bboxMin[1] == 0 && gi.bboxMin[2] == 0 &&
                                 gi.bboxMax[0] == g.nShells - 1 && gi.bboxMax[1] == g.nTheta - 1 &&
                                 gi.bboxMax[2] == g.nPhi - 1;
            if (!shapeOk)
                throw Error(path + ": grid " + gi.name + ": recorded shape (" + std::to_string(gi.activeVoxels) +
                            " voxels) does not match the layout " + std::to_string(g.nShells) + "×" +
                            std::to_string(g.nTheta) + "×" + std::to_string(g.nPhi));
            info.grids.push_back(std::move(gi));
        }
    });
    return info;
}

Field readField(const std::string& path) {
    ContainerScan scan(path, std::uint64_t(checkFile(path)));
    scan.run();
    initializeOpenVdb();
    Field field;
    guarded(path, "cannot read", [&] {
        openvdb::io::File file(path);
        file.open(false);
        VersionedHeader header = parseHeader(*file.getMetadata(), path);
        field = std::move(header.header);
        checkGridsBeforeParsing(scan, field, path);
        const ShellLayout& g = field.layout;
        const int nCoeff = field.coefficientCount();
        const bool rgb = field.kind == FieldKind::SourceRadiance && !field.metadata.srfColour;
        const bool scalarSrf = field.kind == FieldKind::SourceRadiance && field.metadata.srfColour;
        const std::array<float, 3> colour = scalarSrf ? *field.metadata.srfColour : std::array<float, 3>{1, 1, 1};
        const std::uint64_t floats = std::uint64_t(g.sampleCount()) * field.sampleStride();
        if (floats > kMaxFieldFloats)
            throw Error(path + ": " + std::to_string(floats) + " coefficients exceed the limit of " +
                        std::to_string(kMaxFieldFloats));
        openvdb::GridPtrVecPtr grids = file.getGrids();
        file.close();
        const auto ordered = gridsInOrder(grids, field, path);
        field.allocate();
        for (int n = 0; n < nCoeff; ++n) {
            const auto& grid = ordered[std::size_t(n)];
            if (rgb) {
                const auto typed = openvdb::GridBase::grid<openvdb::Vec3SGrid>(grid);
                if (!typed)
                    throw Error(path + ": grid " + grid->getName() + " has value type " + grid->valueType() +
                                ", an srf needs vec3s");
                checkGridShape<openvdb::Vec3SGrid>(*typed, g, path);
                auto accessor = typed->getConstAccessor();
                for (int i = 0; i < g.nShells; ++i)
                    for (int j = 0; j < g.nTheta; ++j)
                        for (int k = 0; k < g.nPhi; ++k) {
                            const openvdb::Vec3s v = accessor.getValue(openvdb::Coord(i, j, k));
                            float* s = field.sample(i, j, k);
                            for (int c = 0; c < 3; ++c) s[c * nCoeff + n] = v[c];
                        }
            } else {
                const auto typed = openvdb::GridBase::grid<openvdb::FloatGrid>(grid);
                if (!typed)
                    throw Error(path + ": grid " + grid->getName() + " has value type " + grid->valueType() +
                                (scalarSrf ? ", a scalar srf needs float" : ", an oof needs float"));
                checkGridShape<openvdb::FloatGrid>(*typed, g, path);
                auto accessor = typed->getConstAccessor();
                for (int i = 0; i < g.nShells; ++i)
                    for (int j = 0; j < g.nTheta; ++j)
                        for (int k = 0; k < g.nPhi; ++k) {
                            const float v = accessor.getValue(openvdb::Coord(i, j, k));
                            float* s = field.sample(i, j, k);
                            if (!scalarSrf) s[n] = v;
                            else // SPEC §6.8: channel c is colour[c] · s, one float32 rounding
                                for (int c = 0; c < 3; ++c) s[c * nCoeff + n] = colour[std::size_t(c)] * v;
                        }
            }
        }
        if (!header.coefficientSha256.empty() &&
            coefficientHash(field.coefficients, std::vector<bool>(std::size_t(field.coefficientCount()), false)) != header.coefficientSha256)
            throw Error(path + ": coefficients do not match " + kKeyCoefficientSha256 +
                        " (the file is corrupted)");
    });
    const auto issues = validate(field);
    if (!issues.empty()) {
        std::string message = path + ": " + issues.front().where + ": " + issues.front().message;
        for (std::size_t n = 1; n < std::min<std::size_t>(issues.size(), 3); ++n)
            message += "; " + issues[n].where + ": " + issues[n].message;
        if (issues.size() > 3) message += " (and " + std::to_string(issues.size() - 3) + " more)";
        throw Error(message);
    }
    return field;
}

} // namespace haze
