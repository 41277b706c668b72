#pragma once
// The per-ISA lane forms of the lobe integrals (light_integral.h: polygonLobe
// and sphereLobe, float), 16 points per call (not a public header).
// lobe_kernels.cpp is compiled once per ISA level beside lane_kernels.cpp
// (CMake: haze_format_kernels_*); isa.cpp picks one table of function
// pointers. lobe_lanes.cpp (compiled once) prepares the plain structs below
// from the scalar forms' light and table classes.
//
// Every lane repeats the scalar float form's operations in the same order
// (lobe_kernels.cpp is compiled without floating-point contraction), so a
// lane's result has the same bits as polygonLobe(const LightPolygonF&, ...) or
// sphereLobe(const Vec3f&, float, ...) at that point, on every ISA level.

#include <cstdint>

#include "haze/format/isa.h"
#include "lane_kernels.h"

namespace haze::lobe {
class HgEdgeTable;
class HgCapTable;
struct Vec3f;
template <class V> struct LightPolygonT;
} // namespace haze::lobe

namespace haze::detail {

/// A lookup axis of the lobe tables (HgEdgeTable::Axis): a coordinate's cell
/// and fraction from the bits of coordinate + offset.
struct LobeLaneAxis {
    float offset;
    std::uint32_t base;
    std::int32_t shift, count;
    float scale;
};

/// A light polygon (LightPolygonF) as the lane kernels read it: structure of
/// arrays, entries [0, count) meaningful.
struct LobeLanePolygon {
    float px[8], py[8], pz[8]; ///< vertices, counter-clockwise seen from the front
    float ex[8], ey[8], ez[8]; ///< edges P[i+1] − P[i]
    float fx[8], fy[8], fz[8]; ///< fan vectors (P[i] − P[0]) × (P[i+1] − P[0]), i = 1..count−2
    float nx, ny, nz, offset;  ///< unit front normal and normal·P
    std::int32_t count;        ///< 3..8
    std::int32_t twoSided;     ///< 0 or 1
};

/// A sphere light: centre and radius (the frame of the points).
struct LobeLaneSphere {
    float cx, cy, cz, radius;
};

/// An HgEdgeTable as the lane kernels read it: its constants in the scalar
/// form's float values and raw pointers into the table (which must outlive it).
struct LobeLaneTable {
    float g;                ///< float(table.g())
    float viewSign;         ///< table.viewSign()
    float singularity;      ///< float(θ_s); +inf for g = 0
    std::int32_t isotropic; ///< g = 0: the guard alone, exact
    float guardBand[2];     ///< float(kGuardRatio)
    float cubatureBand[2];  ///< float(kCubatureRatio)
    float nearPeak;         ///< float(kNearPeak·θ_s), d0 of the near/far blend
    LobeLaneAxis c, t;      ///< row (z = tan(δ/2)) and column (t) axes
    std::int32_t stride;    ///< columns per row
    const float* nodes;     ///< J and W side by side, row-major (HgEdgeTable::nodeData)
    const float* atPi;      ///< J(c_i, π)
    const float* farAtZero; ///< W(c_i, 0)
};

/// An HgCapTable as the lane kernels read it.
struct LobeLaneCapTable {
    float g, viewSign, singularity;
    std::int32_t isotropic;
    float guardBand[2], cubatureBand[2];
    LobeLaneAxis alpha, uPositive, uNegative;
    std::int32_t stride; ///< u nodes per α row
    std::int32_t uZero;  ///< column of u = 0
    const float* values; ///< P̄, row-major [α][u]
};

/// The lobe kernels of one ISA level. x, y, z: 16 points (in a frame near the
/// light, the one the light's coordinates are in); vx, vy, vz: 16 unit view
/// directions; integral, solidAngle: the 16 results (I, Ω as LobeF). Arrays of
/// 16 floats, any alignment; the outputs may not alias the inputs. Lanes are
/// independent; a lane behind a one-sided light (or in its plane) gives 0, 0;
/// inside a sphere 1, 4π. Deterministic, thread-safe (no state), and the same
/// bits as the scalar float forms polygonLobe / sphereLobe on every level.
struct LobeKernels {
    IsaLevel level;
    void (*polygonLobeLanes)(const LobeLanePolygon& light, const LobeLaneTable& table, const float* x,
                             const float* y, const float* z, const float* vx, const float* vy,
                             const float* vz, float* integral, float* solidAngle);
    void (*sphereLobeLanes)(const LobeLaneSphere& light, const LobeLaneCapTable& table, const float* x,
                            const float* y, const float* z, const float* vx, const float* vy, const float* vz,
                            float* integral, float* solidAngle);
};

/// The lobe kernels of the active level (isa.h: activeIsaLevel()).
const LobeKernels& lobeKernels();

/// Prepared once per light and g (lobe_lanes.cpp).
LobeLanePolygon lobeLanePolygon(const lobe::LightPolygonT<lobe::Vec3f>& light);
LobeLaneSphere lobeLaneSphere(const lobe::Vec3f& center, float radius);
LobeLaneTable lobeLaneTable(const lobe::HgEdgeTable& table);
LobeLaneCapTable lobeLaneCapTable(const lobe::HgCapTable& table);

namespace isa_baseline {
extern const LobeKernels kLobeKernels;
}
#if defined(HAZE_HAVE_ISA_X86_64_V3)
namespace isa_x86_64_v3 {
extern const LobeKernels kLobeKernels;
}
#endif
#if defined(HAZE_HAVE_ISA_X86_64_V4)
namespace isa_x86_64_v4 {
extern const LobeKernels kLobeKernels;
}
#endif

} // namespace haze::detail
