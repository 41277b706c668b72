// Reading field assets (format/SPEC.md §6, §7): the container is checked
// first (vdb_container.h), then the metadata (field_metadata.cpp), then the
// grids. Writing is field_write.cpp.
#include "haze/format/field_io.h"

#include <openvdb/io/File.h>

#include <algorithm>
#include <sstream>

#include "haze/format/scalar_srf.h"
#include "vdb_container.h"
#include "vdb_internal.h"

namespace haze {
namespace {

using detail::gridName;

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

/// The grids in coefficient order sh_00 … sh_{N−1}. OpenVDB hands grids back
/// sorted by name, not in file order, so they are matched by name.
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
void checkGridsBeforeParsing(detail::ContainerCheck& container, const Field& f, const std::string& path) {
    coefficientIndices(container.gridNames(), f, path);
    container.verifyGridHashes();
}

/// What `haze-view info` shows of one grid, from its metadata alone.
GridInfo gridInfo(const openvdb::GridBase& grid, const Field& f, const std::string& path) {
    const ShellLayout& g = f.layout;
    const char* expectedType = f.kind == FieldKind::SourceRadiance && !f.metadata.srfColour ? "vec3s" : "float";
    GridInfo gi;
    gi.name = grid.getName();
    gi.valueType = grid.valueType();
    if (gi.valueType != expectedType)
        throw Error(path + ": grid " + gi.name + " has value type " + gi.valueType + ", an " +
                    std::string(toString(f.kind)) + " needs " + expectedType);
    gi.savedAsHalf = grid.saveFloatAsHalf();
    const auto count = grid.getMetadata<openvdb::Int64Metadata>(openvdb::GridBase::META_FILE_VOXEL_COUNT);
    const auto bmin = grid.getMetadata<openvdb::Vec3IMetadata>(openvdb::GridBase::META_FILE_BBOX_MIN);
    const auto bmax = grid.getMetadata<openvdb::Vec3IMetadata>(openvdb::GridBase::META_FILE_BBOX_MAX);
    if (count) gi.activeVoxels = count->value();
    for (int a = 0; a < 3; ++a) {
        if (bmin) gi.bboxMin[a] = bmin->value()[a];
        if (bmax) gi.bboxMax[a] = bmax->value()[a];
    }
    const bool shapeOk = count && bmin && bmax && gi.activeVoxels == std::int64_t(g.sampleCount()) &&
                         gi.bboxMin[0] == 0 && gi.bboxMin[1] == 0 && gi.bboxMin[2] == 0 &&
                         gi.bboxMax[0] == g.nShells - 1 && gi.bboxMax[1] == g.nTheta - 1 && gi.bboxMax[2] == g.nPhi - 1;
    if (!shapeOk)
        throw Error(path + ": grid " + gi.name + ": recorded shape (" + std::to_string(gi.activeVoxels) +
                    " voxels) does not match the layout " + std::to_string(g.nShells) + "×" +
                    std::to_string(g.nTheta) + "×" + std::to_string(g.nPhi));
    return gi;
}

/// Copies the voxels of one coefficient grid into channel `channel` (or all
/// three channels of a Vec3 grid) of coefficient n of `field`.
template <class GridT, class Store>
void readGridValues(const openvdb::GridBase::Ptr& grid, Field& field, const char* needs, const std::string& path,
                    Store store) {
    const auto typed = openvdb::GridBase::grid<GridT>(grid);
    if (!typed)
        throw Error(path + ": grid " + grid->getName() + " has value type " + grid->valueType() + ", " + needs);
    const ShellLayout& g = field.layout;
    checkGridShape<GridT>(*typed, g, path);
    auto accessor = typed->getConstAccessor();
    for (int i = 0; i < g.nShells; ++i)
        for (int j = 0; j < g.nTheta; ++j)
            for (int k = 0; k < g.nPhi; ++k) store(field.sample(i, j, k), accessor.getValue(openvdb::Coord(i, j, k)));
}

/// The coefficients of every grid into `field` (kind, order and layout set):
/// RGB grids for an RGB SRF, else float grids; a scalar SRF's float grids
/// are expanded to colour × scalar (SPEC §6.8).
void readCoefficients(const std::vector<openvdb::GridBase::Ptr>& ordered, Field& field, const std::string& path) {
    const int nCoeff = field.coefficientCount();
    const bool scalarSrf = field.kind == FieldKind::SourceRadiance && field.metadata.srfColour;
    Field scalar;
    if (scalarSrf) {
        scalar.kind = FieldKind::ObjectOcclusion; // one channel
        scalar.shOrder = field.shOrder;
        scalar.layout = field.layout;
        scalar.allocate();
    }
    Field& target = scalarSrf ? scalar : field;
    target.allocate();
    for (int n = 0; n < nCoeff; ++n) {
        const auto& grid = ordered[std::size_t(n)];
        if (field.kind == FieldKind::SourceRadiance && !scalarSrf)
            readGridValues<openvdb::Vec3SGrid>(grid, target, "an srf needs vec3s", path,
                                               [&](float* s, const openvdb::Vec3s& v) {
                                                   for (int c = 0; c < 3; ++c) s[c * nCoeff + n] = v[c];
                                               });
        else
            readGridValues<openvdb::FloatGrid>(grid, target, scalarSrf ? "a scalar srf needs float" : "an oof needs float",
                                               path, [&](float* s, float v) { s[n] = v; });
    }
    if (scalarSrf) {
        field.allocate();
        setSrfChannels(field, *field.metadata.srfColour, scalar.coefficients.data());
    }
}

void throwIfInvalid(const Field& field, const std::string& path) {
    const auto issues = validate(field);
    if (issues.empty()) return;
    std::string message = path + ": " + issues.front().where + ": " + issues.front().message;
    for (std::size_t n = 1; n < std::min<std::size_t>(issues.size(), 3); ++n)
        message += "; " + issues[n].where + ": " + issues[n].message;
    if (issues.size() > 3) message += " (and " + std::to_string(issues.size() - 3) + " more)";
    throw Error(message);
}

} // namespace

FieldFileInfo readFieldInfo(const std::string& path) {
    FieldFileInfo info;
    info.path = path;
    detail::ContainerCheck container(path);
    info.fileSizeBytes = container.fileSize();
    detail::initializeOpenVdb();
    detail::guarded(path, "cannot read", [&] {
        openvdb::io::File file(path);
        file.open(false);
        const detail::FileHeader header = detail::readFileMetadata(*file.getMetadata(), info.header, path);
        info.versionMajor = header.major;
        info.versionMinor = header.minor;
        info.compression = header.compression;
        // Grid metadata and transforms are parsed below: checked first. A
        // damaged or unverifiable file still shows its file metadata; what
        // is wrong is reported by readField() (haze-view info's validation).
        try {
            checkGridsBeforeParsing(container, info.header, path);
        } catch (const Error& e) {
            info.gridsUnread = e.what();
            file.close();
            return;
        }
        openvdb::GridPtrVecPtr grids = file.readAllGridMetadata();
        file.close();
        for (const auto& grid : gridsInOrder(grids, info.header, path)) info.grids.push_back(gridInfo(*grid, info.header, path));
    });
    return info;
}

Field readField(const std::string& path) {
    detail::ContainerCheck container(path);
    detail::initializeOpenVdb();
    Field field;
    detail::guarded(path, "cannot read", [&] {
        openvdb::io::File file(path);
        file.open(false);
        const detail::FileHeader header = detail::readFileMetadata(*file.getMetadata(), field, path);
        checkGridsBeforeParsing(container, field, path);
        const std::uint64_t floats = std::uint64_t(field.layout.sampleCount()) * field.sampleStride();
        if (floats > kMaxFieldFloats)
            throw Error(path + ": " + std::to_string(floats) + " coefficients exceed the limit of " +
                        std::to_string(kMaxFieldFloats));
        openvdb::GridPtrVecPtr grids = file.getGrids();
        file.close();
        readCoefficients(gridsInOrder(grids, field, path), field, path);
        if (!header.coefficientSha256.empty() &&
            detail::coefficientHash(field.coefficients, std::vector<bool>(std::size_t(field.coefficientCount()), false)) !=
                header.coefficientSha256)
            throw Error(path + ": coefficients do not match " + detail::kKeyCoefficientSha256 + " (the file is corrupted)");
    });
    throwIfInvalid(field, path);
    return field;
}

} // namespace haze
