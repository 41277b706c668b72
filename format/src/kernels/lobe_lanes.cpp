// The lane kernels' view of a light and of a table (lobe_kernels.h), prepared
// once per light and g. Compiled once (not per ISA level).
#include <string>

#include "haze/format/error.h"
#include "haze/format/light_integral.h"
#include "lobe_kernels.h"

namespace haze::detail {
namespace {

LobeLaneAxis laneAxis(const lobe::HgEdgeTable::Axis& a) {
    return {a.offset, a.base, a.shift, a.count, a.scale};
}

// The constants the scalar float forms derive from θ_s, in the same float values.
template <class Out, class Table> void commonConstants(const Table& table, Out& out) {
    out.g = float(table.g());
    out.viewSign = table.viewSign();
    out.singularity = float(table.singularityDistance());
    out.isotropic = !(out.singularity < float(1e30)); // regimeT's test for g = 0
    out.guardBand[0] = float(lobe::kGuardRatio[0]);
    out.guardBand[1] = float(lobe::kGuardRatio[1]);
    out.cubatureBand[0] = float(lobe::kCubatureRatio[0]);
    out.cubatureBand[1] = float(lobe::kCubatureRatio[1]);
}

} // namespace

LobeLanePolygon lobeLanePolygon(const lobe::LightPolygonF& light) {
    if (light.count < 3 || light.count > lobe::kMaxLightVertices)
        throw Error("lobe lane kernels: light polygon has " + std::to_string(light.count) + " vertices (3.." +
                    std::to_string(lobe::kMaxLightVertices) + " supported)");
    static_assert(lobe::kMaxLightVertices == 8, "LobeLanePolygon holds 8 vertices");
    LobeLanePolygon out{};
    for (int i = 0; i < light.count; ++i) {
        const std::size_t k = std::size_t(i);
        out.px[i] = light.vertices[k].x, out.py[i] = light.vertices[k].y, out.pz[i] = light.vertices[k].z;
        out.ex[i] = light.edges[k].x, out.ey[i] = light.edges[k].y, out.ez[i] = light.edges[k].z;
        out.fx[i] = light.fan[k].x, out.fy[i] = light.fan[k].y, out.fz[i] = light.fan[k].z;
    }
    out.nx = light.normal.x, out.ny = light.normal.y, out.nz = light.normal.z;
    out.offset = light.offset;
    out.count = light.count;
    out.twoSided = light.twoSided ? 1 : 0;
    return out;
}

LobeLaneSphere lobeLaneSphere(const lobe::Vec3f& center, float radius) {
    return {center.x, center.y, center.z, radius};
}

LobeLaneTable lobeLaneTable(const lobe::HgEdgeTable& table) {
    LobeLaneTable out{};
    commonConstants(table, out);
    out.nearPeak = float(lobe::kNearPeak * table.singularityDistance());
    out.c = laneAxis(table.rowAxis());
    out.t = laneAxis(table.columnAxis());
    out.stride = int(table.tNodes().size());
    out.nodes = table.nodeData();
    out.atPi = table.atPiData();
    out.farAtZero = table.farAtZeroData();
    return out;
}

LobeLaneCapTable lobeLaneCapTable(const lobe::HgCapTable& table) {
    LobeLaneCapTable out{};
    commonConstants(table, out);
    out.alpha = laneAxis(table.alphaAxis());
    out.uPositive = laneAxis(table.uPositiveAxis());
    out.uNegative = laneAxis(table.uNegativeAxis());
    out.stride = int(table.uNodes().size());
    out.uZero = table.uZeroColumn();
    out.values = table.valueData();
    return out;
}

} // namespace haze::detail
