// The container pre-scan and section hashes of field assets
// (vdb_container.h). Reads the bytes itself: no OpenVDB parsing here.
#include "vdb_container.h"

#include <openvdb/version.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/hash.h"
#include "metadata_keys.h"

namespace haze::detail {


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

ContainerCheck::ContainerCheck(const std::string& path) : mSize(checkFile(path)) {
    mScan = std::make_unique<ContainerScan>(path, std::uint64_t(mSize));
    mScan->run();
}

ContainerCheck::~ContainerCheck() = default;

std::vector<std::string> ContainerCheck::gridNames() const {
    std::vector<std::string> names;
    for (const ContainerScan::Section& section : mScan->sections()) names.push_back(section.name);
    return names;
}

void ContainerCheck::verifyGridHashes() { mScan->verifyGridHashes(); }

/// OpenVDB stamps every file with a random UUID (io::Archive::writeHeader),
/// which would make two bakes of the same inputs differ. The UUID sits at a
/// fixed place in the header (after the 8-byte magic, the file version, the
/// library major/minor and the grid-offsets flag); it is replaced by a
/// name-based UUID derived from the SHA-256 of everything after it, so the
/// same content always gets the same bytes (format/SPEC.md §"Determinism").
void makeFileUuidDeterministic(const std::string& temporary, const std::string& path) {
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


} // namespace haze::detail

namespace haze {

std::string gridHashPlaceholder(int gridCount) {
    std::string value;
    for (int n = 0; n < gridCount; ++n) {
        if (n) value += ' ';
        value += detail::gridName(n); // appended piece by piece: GCC 12's -Wrestrict misreads the concatenation here
        value += ':';
        value.append(64, '0');
    }
    return value;
}

void sealGridHashes(const std::string& path, int gridCount) { detail::patchGridHashes(path, path, gridCount); }

} // namespace haze
