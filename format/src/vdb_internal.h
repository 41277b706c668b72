#pragma once
// What the OpenVDB translation units of format/ share (field_io.cpp,
// field_write.cpp, field_metadata.cpp). Internal: OpenVDB stays in format/src.

#include <openvdb/openvdb.h>

#include <new>
#include <string>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/field.h"
#include "metadata_keys.h"

namespace haze::detail {

void initializeOpenVdb();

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

/// Fills the kind, order, layout and metadata of `field` from the file
/// metadata, key by key from metadataKeys() (unknown keys go to
/// metadata.extra); returns the version and storage facts. Throws haze::Error
/// naming the path for a missing, mistyped or unsupported key.
FileHeader readFileMetadata(const openvdb::MetaMap& meta, Field& field, const std::string& path);

/// The file metadata of `field` as written: every key of metadataKeys()
/// that applies, then the extras.
openvdb::MetaMap fileMetadata(const Field& field, const WriteFacts& facts);

/// SHA-256 of the coefficients as a reader will see them (SPEC §6.3):
/// little-endian float32 in Field's sample-major order, where coefficient n
/// of a grid saved as half (`roundToHalf[n]`) is half-rounded first.
std::string coefficientHash(const std::vector<float>& values, const std::vector<bool>& roundToHalf);

} // namespace haze::detail
