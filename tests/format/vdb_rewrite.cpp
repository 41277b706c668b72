#include "format/vdb_rewrite.h"

#include <cstdio>

#include <openvdb/io/File.h>

#include "haze/format/field_io.h"

namespace haze::testing {
namespace {

/// Number of grids named sh_00, sh_01, … present from the first one on (what
/// haze::sealGridHashes() can hash in a file written with OpenVDB directly).
int leadingCoefficientGrids(const openvdb::GridPtrVec& grids) {
    int n = 0;
    for (; n < int(grids.size()); ++n) {
        char name[16];
        std::snprintf(name, sizeof name, "sh_%02d", n);
        bool found = false;
        for (const auto& g : grids) found |= g->getName() == name;
        if (!found) break;
    }
    return n;
}

} // namespace

void rewriteAsset(const std::filesystem::path& in, const std::filesystem::path& out,
                  const std::function<void(openvdb::MetaMap&, openvdb::GridPtrVec&)>& edit, const AssetRewrite& how) {
    openvdb::initialize();
    openvdb::io::File file(in.string());
    file.open(false);
    openvdb::MetaMap::Ptr meta = file.getMetadata();
    openvdb::GridPtrVecPtr grids = file.getGrids();
    file.close();
    edit(*meta, *grids);
    const int sealed = how.resealGridHashes ? leadingCoefficientGrids(*grids) : 0;
    if (how.resealGridHashes) {
        if (how.dropCoefficientHash) meta->removeMeta("haze:coefficient_sha256");
        meta->removeMeta("haze:grid_sha256");
        meta->insertMeta("haze:grid_sha256", openvdb::StringMetadata(gridHashPlaceholder(sealed)));
    }
    openvdb::io::File target(out.string());
    if (how.zip) target.setCompression(openvdb::io::COMPRESS_ACTIVE_MASK | openvdb::io::COMPRESS_ZIP);
    target.write(*grids, *meta);
    target.close();
    if (sealed > 0) sealGridHashes(out.string(), sealed);
}

} // namespace haze::testing
