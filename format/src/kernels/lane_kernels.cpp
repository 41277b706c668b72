// The batched field evaluation's kernels (lane_kernels.h), compiled once per
// ISA level with that level's -march into namespace HAZE_ISA_NAMESPACE.
//
// Everything here is static or in that namespace and uses no inline function
// of another header (only compiler builtins and intrinsics): an inline
// function instantiated here with, say, AVX-512 code could otherwise be the
// copy the linker keeps for every other translation unit.

#include "lane_kernels.h"

#if defined(__GNUC__) && !defined(__clang__)
// GCC 12 reports the intentionally undefined destination of _mm512_sqrt_ps
// (_mm512_undefined_ps) as uninitialised where it inlines it.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <immintrin.h>
#include <sleef.h>
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

#ifndef HAZE_ISA_NAMESPACE
#error "lane_kernels.cpp is compiled by CMake once per ISA level with HAZE_ISA_NAMESPACE and HAZE_ISA_LEVEL"
#endif

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wpsabi" // vector arguments stay inside this file
#endif

namespace haze::detail::HAZE_ISA_NAMESPACE {
namespace {

#define HAZE_INLINE [[gnu::always_inline]] inline

// The lane loop in GCC vector types: one vector per quantity, so that it
// compiles to straight-line SIMD (comparisons make masks, ?: selects). With
// AVX-512 the 16 lanes are one 64-byte vector; elsewhere two 32-byte halves,
// because the compilers split 64-byte comparisons, selects and shuffles lane
// by lane where the target has no such registers.
typedef float VecF16 __attribute__((vector_size(64)));
typedef float VecF8 __attribute__((vector_size(32)));
typedef float VecF4 __attribute__((vector_size(16)));
#if defined(__AVX512F__)
using LaneVec = VecF16;
#else
using LaneVec = VecF8;
#endif
template <class F> using IntVec = decltype(F{} < F{}); // the int32 vector of F's width
template <class F> constexpr int kWidth = int(sizeof(F) / sizeof(float));
constexpr int kHalves = kLanes / kWidth<LaneVec>;

HAZE_INLINE void copyBytes(void* to, const void* from, unsigned long size) { __builtin_memcpy(to, from, size); }

template <class F> HAZE_INLINE F vminf(F a, F b) { return b < a ? b : a; }
template <class F> HAZE_INLINE F vmaxf(F a, F b) { return a < b ? b : a; }
template <class F> HAZE_INLINE F splat(float v) { return F{} + v; }

// sqrt (correctly rounded), atan2 and ln (SLEEF, ≤ 3.5 ulp) of a lane vector.
#if defined(__AVX512F__)
HAZE_INLINE VecF16 vsqrt(VecF16 x) { return (VecF16)_mm512_sqrt_ps((__m512)x); }
HAZE_INLINE VecF16 vatan2(VecF16 y, VecF16 x) { return (VecF16)Sleef_atan2f16_u35avx512f((__m512)y, (__m512)x); }
HAZE_INLINE VecF16 vlog(VecF16 x) { return (VecF16)Sleef_logf16_u35avx512f((__m512)x); }
#elif defined(__AVX2__)
HAZE_INLINE VecF8 vsqrt(VecF8 x) { return (VecF8)_mm256_sqrt_ps((__m256)x); }
HAZE_INLINE VecF8 vatan2(VecF8 y, VecF8 x) { return (VecF8)Sleef_atan2f8_u35avx2((__m256)y, (__m256)x); }
HAZE_INLINE VecF8 vlog(VecF8 x) { return (VecF8)Sleef_logf8_u35avx2((__m256)x); }
#else
// Two SSE2 halves per 8-lane vector.
template <class Op> HAZE_INLINE VecF8 byHalves(VecF8 a, VecF8 b, Op op) {
    VecF4 a0, a1, b0, b1;
    copyBytes(&a0, &a, 16), copyBytes(&a1, reinterpret_cast<const char*>(&a) + 16, 16);
    copyBytes(&b0, &b, 16), copyBytes(&b1, reinterpret_cast<const char*>(&b) + 16, 16);
    const VecF4 r0 = op(a0, b0), r1 = op(a1, b1);
    VecF8 r;
    copyBytes(&r, &r0, 16), copyBytes(reinterpret_cast<char*>(&r) + 16, &r1, 16);
    return r;
}
HAZE_INLINE VecF8 vsqrt(VecF8 x) {
    return byHalves(x, x, [](VecF4 a, VecF4) { return (VecF4)_mm_sqrt_ps((__m128)a); });
}
HAZE_INLINE VecF8 vatan2(VecF8 y, VecF8 x) {
    return byHalves(y, x, [](VecF4 a, VecF4 b) { return (VecF4)Sleef_atan2f4_u35sse2((__m128)a, (__m128)b); });
}
HAZE_INLINE VecF8 vlog(VecF8 x) {
    return byHalves(x, x, [](VecF4 a, VecF4) { return (VecF4)Sleef_logf4_u35sse2((__m128)a); });
}
#endif

// Lanes [first, first + width) of laneCoordinates: the same corners and
// weights as Field::evaluate() in single precision.
HAZE_INLINE void laneCoordinatesOf(const LayoutConstants& g, const float* dxs, const float* dys, const float* dzs,
                                   LaneCoordinates& c, int first) {
    using F = LaneVec;
    using I = IntVec<F>;
    F dx, dy, dz;
    copyBytes(&dx, dxs + first, sizeof dx);
    copyBytes(&dy, dys + first, sizeof dy);
    copyBytes(&dz, dzs + first, sizeof dz);
    const F rho2 = dx * dx + dz * dz, r2 = rho2 + dy * dy;
    const I inside = r2 <= g.rMax2;
    // ln r² of 0 is −∞ and is replaced below: inside rMin the shell is 0.
    F sh = g.shellScale * (0.5f * vlog(r2) - g.logRMin);
    sh = r2 <= g.rMin2 ? splat<F>(0.f) : sh;
    sh = vminf(vmaxf(sh, splat<F>(0.f)), splat<F>(float(g.nShells - 1)));
    const F theta = vatan2(vsqrt(rho2), dy);
    F phi = vatan2(dx, dz);
    phi = phi < 0.f ? phi + 6.28318530718f : phi;
    const F u = vminf(vmaxf(theta * g.thetaScale - 0.5f, splat<F>(0.f)), splat<F>(float(g.nTheta - 1)));
    const F v = phi * g.phiScale - 0.5f; // in [−½, nPhi − ½]
    const I i0 = __builtin_convertvector(sh, I), j0 = __builtin_convertvector(u, I);
    I k0 = __builtin_convertvector(v + 1.f, I) - 1; // floor for v > −1
    const F fs = sh - __builtin_convertvector(i0, F), fu = u - __builtin_convertvector(j0, F);
    const F fv = v - __builtin_convertvector(k0, F);
    const I i1 = i0 + 1 < g.nShells ? i0 + 1 : i0, j1 = j0 + 1 < g.nTheta ? j0 + 1 : j0;
    k0 = k0 < 0 ? k0 + g.nPhi : k0;
    k0 = k0 >= g.nPhi ? k0 - g.nPhi : k0;
    const I k1 = k0 + 1 >= g.nPhi ? I{} : k0 + 1;
    const I r00 = (i0 * g.nTheta + j0) * g.nPhi, r01 = (i0 * g.nTheta + j1) * g.nPhi;
    const I r10 = (i1 * g.nTheta + j0) * g.nPhi, r11 = (i1 * g.nTheta + j1) * g.nPhi;
    const I offsets[8] = {(r00 + k0) * g.stride, (r00 + k1) * g.stride, (r01 + k0) * g.stride,
                          (r01 + k1) * g.stride, (r10 + k0) * g.stride, (r10 + k1) * g.stride,
                          (r11 + k0) * g.stride, (r11 + k1) * g.stride};
    const F ws0 = 1.f - fs, wu0 = 1.f - fu, wv0 = 1.f - fv;
    const F weights[8] = {ws0 * wu0 * wv0, ws0 * wu0 * fv, ws0 * fu * wv0, ws0 * fu * fv,
                          fs * wu0 * wv0,  fs * wu0 * fv,  fs * fu * wv0,  fs * fu * fv};
    for (int k = 0; k < 8; ++k) {
        copyBytes(c.offset[k] + first, &offsets[k], sizeof offsets[k]);
        copyBytes(c.weight[k] + first, &weights[k], sizeof weights[k]);
    }
    const I one = inside & 1;
    copyBytes(c.inside + first, &one, sizeof one);
}

void laneCoordinates(const LayoutConstants& g, const float* dx, const float* dy, const float* dz, LaneCoordinates& c) {
    for (int h = 0; h < kHalves; ++h) laneCoordinatesOf(g, dx, dy, dz, c, h * kWidth<LaneVec>);
}

// One lane's 8-corner blend into out[0..stride); the stride as a constant
// where it is a common one (16: an L = 4 OOF, 48: an L = 4 SRF).
template <int S>
HAZE_INLINE void blendCorners(const float* data, const LaneCoordinates& c, int p, int stride, float* out) {
    if constexpr (S != 0) stride = S;
    const float* q[8];
    float w[8];
    for (int k = 0; k < 8; ++k) q[k] = data + c.offset[k][p], w[k] = c.weight[k][p];
    for (int n = 0; n < stride; ++n)
        out[n] = ((w[0] * q[0][n] + w[1] * q[1][n]) + (w[2] * q[2][n] + w[3] * q[3][n])) +
                 ((w[4] * q[4][n] + w[5] * q[5][n]) + (w[6] * q[6][n] + w[7] * q[7][n]));
}

template <int S>
HAZE_INLINE void blendMarkedLanes(const float* data, const LaneCoordinates& c, const std::uint8_t* blend, int lanes,
                                  int stride, float* aos) {
    for (int p = 0; p < lanes; ++p) {
        if (!blend[p]) continue;
        // The corners of a later lane, while this one blends: they are
        // scattered over the field (cache misses, not arithmetic, bound this).
        if (p + 2 < lanes && blend[p + 2])
            for (int k = 0; k < 8; ++k) __builtin_prefetch(data + c.offset[k][p + 2]);
        blendCorners<S>(data, c, p, stride, aos + static_cast<std::size_t>(p) * static_cast<std::size_t>(stride));
    }
}

void blendLanes(const float* data, const LaneCoordinates& c, const std::uint8_t* blend, int lanes, int stride,
                float* aos) {
    switch (stride) {
    case 16: blendMarkedLanes<16>(data, c, blend, lanes, stride, aos); break;
    case 48: blendMarkedLanes<48>(data, c, blend, lanes, stride, aos); break;
    case 9: blendMarkedLanes<9>(data, c, blend, lanes, stride, aos); break;
    case 27: blendMarkedLanes<27>(data, c, blend, lanes, stride, aos); break;
    default: blendMarkedLanes<0>(data, c, blend, lanes, stride, aos); break;
    }
}

// One stage of the transpose on two rows (upper, lower) of W floats, B < W:
// top[e] = e & B ? lower[e − B] : upper[e]; bottom[e] = e & B ? lower[e] : upper[e + B].
// __builtin_shufflevector (GCC ≥ 12 and Clang) takes the indices as constants,
// so they are expanded from the element pack.
template <int... E> struct Indices {};
template <int N, int... E> struct MakeIndices : MakeIndices<N - 1, N - 1, E...> {};
template <int... E> struct MakeIndices<0, E...> { using Type = Indices<E...>; };

template <int B, class F, int... E>
HAZE_INLINE void swapOffDiagonal(F& upper, F& lower, Indices<E...>) {
    constexpr int W = kWidth<F>;
    const F u = upper, l = lower;
    upper = __builtin_shufflevector(u, l, ((E & B) ? E - B + W : E)...);
    lower = __builtin_shufflevector(u, l, ((E & B) ? E + W : E + B)...);
}

template <int B, class F>
HAZE_INLINE void transposeStage(F* row) {
    for (int i = 0; i < kWidth<F>; ++i)
        if (!(i & B)) swapOffDiagonal<B>(row[i], row[i + B], typename MakeIndices<kWidth<F>>::Type{});
}

// Swapping the off-diagonal blocks of 8, 4, 2, 1: 64 two-vector shuffles
// instead of 256 scalar moves.
void transpose16(const float* const* rows, float* out) {
#if defined(__AVX512F__)
    VecF16 row[16];
    for (int p = 0; p < 16; ++p) copyBytes(&row[p], rows[p], sizeof(VecF16));
    transposeStage<8>(row);
    transposeStage<4>(row);
    transposeStage<2>(row);
    transposeStage<1>(row);
    for (int e = 0; e < 16; ++e) copyBytes(out + e * 16, &row[e], sizeof(VecF16));
#else
    // As four 8 × 8 blocks, each transposed in registers (16 rows of two
    // halves would not fit 16 registers): out block (r, c) is the transpose
    // of in block (c, r).
    for (int blockRow = 0; blockRow < 2; ++blockRow)
        for (int blockColumn = 0; blockColumn < 2; ++blockColumn) {
            VecF8 row[8];
            for (int p = 0; p < 8; ++p) copyBytes(&row[p], rows[8 * blockColumn + p] + 8 * blockRow, sizeof(VecF8));
            transposeStage<4>(row);
            transposeStage<2>(row);
            transposeStage<1>(row);
            for (int e = 0; e < 8; ++e) copyBytes(out + (8 * blockRow + e) * 16 + 8 * blockColumn, &row[e], sizeof(VecF8));
        }
#endif
}

HAZE_INLINE void selectLanesOf(int n, const std::uint8_t* relevant, const std::uint8_t* valid, const float* product,
                               const float* occ, const float* cur, float* dst, int first) {
    using F = LaneVec;
    F takeProduct = splat<F>(0.f), takeOcc = splat<F>(0.f);
    for (int p = 0; p < kWidth<F>; ++p) {
        takeProduct[p] = relevant[first + p] && valid[first + p] ? 1.f : 0.f;
        takeOcc[p] = relevant[first + p] && !valid[first + p] ? 1.f : 0.f;
    }
    for (int k = 0; k < n; ++k) {
        const int at = k * kLanes + first;
        F a, b, c;
        copyBytes(&a, product + at, sizeof a);
        copyBytes(&b, occ + at, sizeof b);
        copyBytes(&c, cur + at, sizeof c);
        const F r = takeProduct > 0.f ? a : (takeOcc > 0.f ? b : c);
        copyBytes(dst + at, &r, sizeof r);
    }
}

void selectLanes(int n, const std::uint8_t* relevant, const std::uint8_t* valid, const float* product, const float* occ,
                 const float* cur, float* dst) {
    for (int h = 0; h < kHalves; ++h) selectLanesOf(n, relevant, valid, product, occ, cur, dst, h * kWidth<LaneVec>);
}

HAZE_INLINE void shadeLanesOf(const float* srf, int channels, int n, const float* product, const float* kernel,
                              const std::uint8_t* valid, bool anyValid, float* sums, int first) {
    using F = LaneVec;
    F mask = splat<F>(0.f);
    if (anyValid)
        for (int p = 0; p < kWidth<F>; ++p) mask[p] = valid[first + p] ? 1.f : 0.f;
    for (int ch = 0; ch < channels; ++ch) {
        F sum = splat<F>(0.f);
        const float* sc = srf + ch * n * kLanes;
        for (int k = 0; k < n; ++k) {
            const int at = k * kLanes + first;
            F sv, pv, kv;
            copyBytes(&sv, sc + at, sizeof sv);
            copyBytes(&kv, kernel + at, sizeof kv);
            if (anyValid) {
                copyBytes(&pv, product + at, sizeof pv);
                kv = mask > 0.f ? pv : kv;
            }
            sum += sv * kv;
        }
        copyBytes(sums + ch * kLanes + first, &sum, sizeof sum);
    }
}

void shadeLanes(const float* srf, int channels, int n, const float* product, const float* kernel,
                const std::uint8_t* valid, bool anyValid, float* sums) {
    for (int h = 0; h < kHalves; ++h)
        shadeLanesOf(srf, channels, n, product, kernel, valid, anyValid, sums, h * kWidth<LaneVec>);
}

// Two accumulators per output (even and odd entries) halve the chain of
// dependent additions, which bounds this loop (about 7 entries per output at L = 4).
template <int W>
HAZE_INLINE void productLanesOf(int n, const std::uint32_t* begin, const std::uint8_t* first,
                                const std::uint8_t* second, const float* weight, const float* a, const float* b,
                                float* c, int w) {
    if constexpr (W != 0) w = W;
    auto term = [&](std::uint32_t e, float* acc) {
        const float g = weight[e];
        const float* ai = a + first[e] * w;
        const float* aj = a + second[e] * w;
        const float* bi = b + first[e] * w;
        const float* bj = b + second[e] * w;
        for (int p = 0; p < w; ++p) acc[p] += g * (ai[p] * bj[p] + aj[p] * bi[p]);
    };
    for (int k = 0; k < n; ++k) {
        float even[64], odd[64];
        for (int p = 0; p < w; ++p) even[p] = 0, odd[p] = 0;
        std::uint32_t e = begin[k];
        for (; e + 1 < begin[k + 1]; e += 2) {
            term(e, even);
            term(e + 1, odd);
        }
        if (e < begin[k + 1]) term(e, even);
        float* ck = c + k * w;
        for (int p = 0; p < w; ++p) ck[p] = even[p] + odd[p];
    }
}

void productLanes(int n, const std::uint32_t* begin, const std::uint8_t* first, const std::uint8_t* second,
                  const float* weight, const float* a, const float* b, float* c, int lanes) {
    if (lanes == kLanes)
        productLanesOf<kLanes>(n, begin, first, second, weight, a, b, c, lanes);
    else
        productLanesOf<0>(n, begin, first, second, weight, a, b, c, lanes);
}

} // namespace

extern const LaneKernels kLaneKernels = {IsaLevel::HAZE_ISA_LEVEL, laneCoordinates, blendLanes, transpose16,
                                         selectLanes, shadeLanes, productLanes};

} // namespace haze::detail::HAZE_ISA_NAMESPACE
