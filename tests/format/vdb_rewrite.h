#pragma once
/// \file vdb_rewrite.h
/// Test-only rewrite of an asset through OpenVDB directly, the way another
/// tool would write one: for "future" and damaged assets that haze's writer
/// refuses to make. One translation unit holds the OpenVDB file reading and
/// writing (it is among the slowest code in the suite to compile).

#include <filesystem>
#include <functional>

#include <openvdb/openvdb.h>

namespace haze::testing {

struct AssetRewrite {
    /// Zip (and active-mask) compression, to keep a checked-in file small;
    /// otherwise OpenVDB's default compression.
    bool zip = false;
    /// Replace haze:grid_sha256 by the hashes of the grids written, as a
    /// third-party writer must (format/SPEC.md §6.3), so that the defect a
    /// file is about is what a reader finds; false keeps the stale entry.
    bool resealGridHashes = true;
    /// Also remove haze:coefficient_sha256 (with resealing), so that a
    /// damaged coefficient reaches validation instead of the hash check.
    bool dropCoefficientHash = false;
};

/// Reads `in` with OpenVDB, lets `edit` change the file metadata and grids,
/// writes `out`.
void rewriteAsset(const std::filesystem::path& in, const std::filesystem::path& out,
                  const std::function<void(openvdb::MetaMap&, openvdb::GridPtrVec&)>& edit,
                  const AssetRewrite& how = {});

} // namespace haze::testing
