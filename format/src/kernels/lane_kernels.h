#pragma once
// The per-ISA kernels of the batched field evaluation (not a public header).
// lane_kernels.cpp is compiled once per ISA level (CMake: haze_format_kernels_*)
// into its own namespace; isa.cpp picks one table of function pointers.

#include <cstddef>
#include <cstdint>

#include "haze/format/isa.h"

namespace haze::detail {

/// Points are evaluated 16 at a time ("lanes"); per-lane arrays are
/// structure-of-arrays, element n of lane p at [n·16 + p].
constexpr int kLanes = 16;

/// The 8 trilinear corners of every lane: sample offsets (floats from the
/// start of the coefficients) and weights, as Field::evaluate() picks them.
struct LaneCoordinates {
    std::int32_t offset[8][kLanes];
    float weight[8][kLanes];
    std::int32_t inside[kLanes]; ///< within rMax (1) or not (0)
};

/// A layout's interpolation constants in single precision.
struct LayoutConstants {
    float rMin2, rMax2, shellScale, logRMin, thetaScale, phiScale;
    int nShells, nTheta, nPhi, stride;
};

/// One ISA level's kernels. Every kernel is deterministic for a given level;
/// different levels may round differently (FMA, vector math).
struct LaneKernels {
    IsaLevel level;
    /// Corners and weights of the 16 lanes at offsets (dx, dy, dz) from the layout's centre.
    void (*laneCoordinates)(const LayoutConstants& g, const float* dx, const float* dy, const float* dz,
                            LaneCoordinates& c);
    /// Blends every lane p < lanes with blend[p] into aos row p (stride floats).
    void (*blendLanes)(const float* data, const LaneCoordinates& c, const std::uint8_t* blend, int lanes, int stride,
                       float* aos);
    /// out[e·16 + p] = rows[p][e] for 16 lanes p and 16 elements e.
    void (*transpose16)(const float* const* rows, float* out);
    /// dst = lanes where `relevant`: (valid ? product : occ), elsewhere cur (dst may alias cur).
    void (*selectLanes)(int n, const std::uint8_t* relevant, const std::uint8_t* valid, const float* product,
                        const float* occ, const float* cur, float* dst);
    /// sums[c][p] = Σ_k S[c][k][p] · (valid[p] ? product[k][p] : kernel[k][p]).
    void (*shadeLanes)(const float* srf, int channels, int n, const float* product, const float* kernel,
                       const std::uint8_t* valid, bool anyValid, float* sums);
    /// The sparse Gaunt product (sh_plan.h) of `lanes` SoA vectors (lanes ≤ 64).
    void (*productLanes)(int n, const std::uint32_t* begin, const std::uint8_t* first, const std::uint8_t* second,
                         const float* weight, const float* a, const float* b, float* c, int lanes);
};

/// The kernels of the active level (isa.h: activeIsaLevel()).
const LaneKernels& laneKernels();

namespace isa_baseline { extern const LaneKernels kLaneKernels; }
#if defined(HAZE_HAVE_ISA_X86_64_V3)
namespace isa_x86_64_v3 { extern const LaneKernels kLaneKernels; }
#endif
#if defined(HAZE_HAVE_ISA_X86_64_V4)
namespace isa_x86_64_v4 { extern const LaneKernels kLaneKernels; }
#endif

} // namespace haze::detail
