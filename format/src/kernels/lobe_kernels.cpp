// The lane forms of the lobe integrals (lobe_kernels.h), compiled once per ISA
// level with that level's -march into namespace HAZE_ISA_NAMESPACE, and
// without floating-point contraction (CMake: -ffp-contract=off), so that
// every lane repeats the scalar float form of light_integral.cpp operation by
// operation: the same rounding, the same bits. Where the scalar form branches,
// both sides are computed and selected per lane; a regime, the near or far
// edge form or a table column is evaluated only when a lane of the vector
// needs it, and the lanes a regime needs are packed (see "Lane compaction"),
// which changes no lane's operations. Keep this file in step with
// light_integral.cpp (its test, tests/format/lobe_lanes_test.cpp, compares the
// bits).
//
// As lane_kernels.cpp: everything is static or in that namespace and uses no
// inline function of another header (only compiler builtins and intrinsics).

#include "lobe_kernels.h"

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <immintrin.h>
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

#ifndef HAZE_ISA_NAMESPACE
#error "lobe_kernels.cpp is compiled by CMake once per ISA level with HAZE_ISA_NAMESPACE and HAZE_ISA_LEVEL"
#endif

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wpsabi" // vector arguments stay inside this file
#endif

namespace haze::detail::HAZE_ISA_NAMESPACE {
namespace {

#define HAZE_INLINE [[gnu::always_inline]] inline

// One vector per quantity. The main vectors, which every lane passes through,
// are the level's native width (16 lanes as one 64-byte vector with AVX-512,
// two 32-byte halves with AVX2, four 16-byte quarters at the baseline); the
// lanes that need the cubature or the edge form are then packed into groups
// of the narrowest width that holds them (8 or 4 on AVX2, where 4-wide
// instructions cost half as much on Zen), so that a regime few lanes need
// costs a fraction of a main vector.
typedef float VecF16 __attribute__((vector_size(64)));
typedef float VecF8 __attribute__((vector_size(32)));
typedef float VecF4 __attribute__((vector_size(16)));
template <class F> using IntOf = decltype(F{} < F{}); // int32 lanes: comparisons give −1 / 0
template <class F> constexpr int kWidthOf = int(sizeof(F) / sizeof(float));
#if defined(__AVX512F__)
using MainF = VecF16;
#elif defined(__AVX2__)
using MainF = VecF8;
#else
using MainF = VecF4;
#endif
constexpr int kMainWidth = kWidthOf<MainF>;
constexpr int kMainVectors = kLanes / kMainWidth;

// The scalar form's float constants: float(π), float(2π) (= 2·float(π)),
// float(1/(2π)), float(1/(4π)).
constexpr float kPiF = 3.14159265358979323846f;
constexpr float kHalfPiF = kPiF / 2;
constexpr float kTwoPiF = 6.28318530717958647692f;
constexpr float kInvTwoPiF = float(1 / 6.28318530717958647692);
constexpr float kInvFourPiF = float(1 / 12.56637061435917295384);
constexpr float kFourPiF = 4 * kPiF;

template <class F> HAZE_INLINE F load(const float* p) {
    F v;
    __builtin_memcpy(&v, p, sizeof v);
    return v;
}
template <class F> HAZE_INLINE void store(float* p, F v) {
    __builtin_memcpy(p, &v, sizeof v);
}
// x − (+0) is x for every x, −0 included (0 + x would turn −0 into +0).
template <class F> HAZE_INLINE F splat(float x) {
    return x - F{};
}
template <class F> HAZE_INLINE IntOf<F> splatI(int x) {
    return IntOf<F>{} + x;
}

// std::min, std::max and std::clamp as the standard library defines them
// (which operand wins a tie or a NaN matters for the bits).
template <class F> HAZE_INLINE F vmin(F a, F b) {
    return b < a ? b : a;
}
template <class F> HAZE_INLINE F vmax(F a, F b) {
    return a < b ? b : a;
}
template <class F> HAZE_INLINE F vclamp(F v, float lo, float hi) {
    return vmin(vmax(v, splat<F>(lo)), splat<F>(hi));
}
template <class F> HAZE_INLINE F vabs(F x) {
    return (F)((IntOf<F>)x & 0x7fffffff);
}
template <class F> HAZE_INLINE F vcopysign(F x, F y) {
    return (F)(((IntOf<F>)x & 0x7fffffff) | ((IntOf<F>)y & int(0x80000000u)));
}
template <class F> HAZE_INLINE F select(IntOf<F> m, F a, F b) {
    return m ? a : b;
}

// A double's worth of floats (two neighbours of a table).
HAZE_INLINE double pairAt(const float* base, int index) {
    double d;
    __builtin_memcpy(&d, base + index, sizeof d);
    return d;
}

// Per width: square root (correctly rounded), any lane set, the lane bits,
// loadPairs (first[p] = base[index[p]], second[p] = base[index[p] + 1]) and
// loadQuads (the four floats at base + index[p], transposed into four
// vectors). Table reads are 8- and 16-byte loads and in-register transposes:
// AVX2's gathers are slow on Zen 1–3.
HAZE_INLINE VecF4 vsqrt(VecF4 x) {
    return (VecF4)_mm_sqrt_ps((__m128)x);
}
HAZE_INLINE unsigned laneBits(IntOf<VecF4> m) {
    return unsigned(_mm_movemask_ps((__m128)m));
}
HAZE_INLINE bool any(IntOf<VecF4> m) {
    return laneBits(m) != 0;
}
HAZE_INLINE void loadPairs(const float* base, IntOf<VecF4> index, VecF4& first, VecF4& second) {
    int i[4];
    __builtin_memcpy(i, &index, sizeof i);
    const __m128 a = (__m128)_mm_setr_pd(pairAt(base, i[0]), pairAt(base, i[1]));
    const __m128 b = (__m128)_mm_setr_pd(pairAt(base, i[2]), pairAt(base, i[3]));
    first = (VecF4)_mm_shuffle_ps(a, b, 0x88);
    second = (VecF4)_mm_shuffle_ps(a, b, 0xdd);
}
HAZE_INLINE void loadQuads(const float* base, IntOf<VecF4> index, VecF4& q0, VecF4& q1, VecF4& q2,
                           VecF4& q3) {
    int i[4];
    __builtin_memcpy(i, &index, sizeof i);
    const __m128 r0 = _mm_loadu_ps(base + i[0]), r1 = _mm_loadu_ps(base + i[1]);
    const __m128 r2 = _mm_loadu_ps(base + i[2]), r3 = _mm_loadu_ps(base + i[3]);
    const __m128 t0 = _mm_unpacklo_ps(r0, r1), t1 = _mm_unpacklo_ps(r2, r3);
    const __m128 t2 = _mm_unpackhi_ps(r0, r1), t3 = _mm_unpackhi_ps(r2, r3);
    q0 = (VecF4)_mm_shuffle_ps(t0, t1, 0x44);
    q1 = (VecF4)_mm_shuffle_ps(t0, t1, 0xee);
    q2 = (VecF4)_mm_shuffle_ps(t2, t3, 0x44);
    q3 = (VecF4)_mm_shuffle_ps(t2, t3, 0xee);
}

#if defined(__AVX2__)
HAZE_INLINE VecF8 vsqrt(VecF8 x) {
    return (VecF8)_mm256_sqrt_ps((__m256)x);
}
HAZE_INLINE unsigned laneBits(IntOf<VecF8> m) {
    return unsigned(_mm256_movemask_ps((__m256)m));
}
HAZE_INLINE bool any(IntOf<VecF8> m) {
    return !_mm256_testz_si256((__m256i)m, (__m256i)m);
}
HAZE_INLINE void loadPairs(const float* base, IntOf<VecF8> index, VecF8& first, VecF8& second) {
    int i[8];
    __builtin_memcpy(i, &index, sizeof i);
    // Pairs of lanes (0, 1, 4, 5) and (2, 3, 6, 7): a shuffle within each
    // 128-bit half then puts the lanes in order.
    const __m256 a = (__m256)_mm256_setr_pd(pairAt(base, i[0]), pairAt(base, i[1]), pairAt(base, i[4]),
                                            pairAt(base, i[5]));
    const __m256 b = (__m256)_mm256_setr_pd(pairAt(base, i[2]), pairAt(base, i[3]), pairAt(base, i[6]),
                                            pairAt(base, i[7]));
    first = (VecF8)_mm256_shuffle_ps(a, b, 0x88);
    second = (VecF8)_mm256_shuffle_ps(a, b, 0xdd);
}
HAZE_INLINE void loadQuads(const float* base, IntOf<VecF8> index, VecF8& q0, VecF8& q1, VecF8& q2,
                           VecF8& q3) {
    int i[8];
    __builtin_memcpy(i, &index, sizeof i);
    auto row = [&](int k) {
        return _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_loadu_ps(base + i[k])),
                                    _mm_loadu_ps(base + i[k + 4]), 1);
    };
    const __m256 r0 = row(0), r1 = row(1), r2 = row(2), r3 = row(3);
    const __m256 t0 = _mm256_unpacklo_ps(r0, r1), t1 = _mm256_unpacklo_ps(r2, r3);
    const __m256 t2 = _mm256_unpackhi_ps(r0, r1), t3 = _mm256_unpackhi_ps(r2, r3);
    q0 = (VecF8)_mm256_shuffle_ps(t0, t1, 0x44);
    q1 = (VecF8)_mm256_shuffle_ps(t0, t1, 0xee);
    q2 = (VecF8)_mm256_shuffle_ps(t2, t3, 0x44);
    q3 = (VecF8)_mm256_shuffle_ps(t2, t3, 0xee);
}
#endif

#if defined(__AVX512F__)
HAZE_INLINE VecF16 vsqrt(VecF16 x) {
    return (VecF16)_mm512_sqrt_ps((__m512)x);
}
HAZE_INLINE unsigned laneBits(IntOf<VecF16> m) {
    return unsigned(_mm512_test_epi32_mask((__m512i)m, (__m512i)m));
}
HAZE_INLINE bool any(IntOf<VecF16> m) {
    return laneBits(m) != 0;
}
HAZE_INLINE void loadPairs(const float* base, IntOf<VecF16> index, VecF16& first, VecF16& second) {
    first = (VecF16)_mm512_i32gather_ps((__m512i)index, base, 4);
    second = (VecF16)_mm512_i32gather_ps((__m512i)(index + 1), base, 4);
}
HAZE_INLINE void loadQuads(const float* base, IntOf<VecF16> index, VecF16& q0, VecF16& q1, VecF16& q2,
                           VecF16& q3) {
    int i[16];
    __builtin_memcpy(i, &index, sizeof i);
    auto row = [&](int k) {
        __m512 r = _mm512_castps128_ps512(_mm_loadu_ps(base + i[k]));
        r = _mm512_insertf32x4(r, _mm_loadu_ps(base + i[k + 4]), 1);
        r = _mm512_insertf32x4(r, _mm_loadu_ps(base + i[k + 8]), 2);
        return _mm512_insertf32x4(r, _mm_loadu_ps(base + i[k + 12]), 3);
    };
    const __m512 r0 = row(0), r1 = row(1), r2 = row(2), r3 = row(3);
    const __m512 t0 = _mm512_unpacklo_ps(r0, r1), t1 = _mm512_unpacklo_ps(r2, r3);
    const __m512 t2 = _mm512_unpackhi_ps(r0, r1), t3 = _mm512_unpackhi_ps(r2, r3);
    q0 = (VecF16)_mm512_shuffle_ps(t0, t1, 0x44);
    q1 = (VecF16)_mm512_shuffle_ps(t0, t1, 0xee);
    q2 = (VecF16)_mm512_shuffle_ps(t2, t3, 0x44);
    q3 = (VecF16)_mm512_shuffle_ps(t2, t3, 0xee);
}
#endif

// lobe::fastAtan2 (A&S 4.4.49 with the branch-free octant fix-up), lane by lane.
template <class F> HAZE_INLINE F atan2v(F y, F x) {
    const F zero = splat<F>(0.f), one = splat<F>(1.f);
    const F ax = vabs(x), ay = vabs(y);
    const F big = vmax(ax, ay), small = vmin(ax, ay);
    const F z = select(big > 0.f, small / big, zero);
    const F z2 = z * z;
    F p = splat<F>(0.0028662257f);
    p = p * z2 - 0.0161657367f;
    p = p * z2 + 0.0429096138f;
    p = p * z2 - 0.0752896400f;
    p = p * z2 + 0.1065626393f;
    p = p * z2 - 0.1420889944f;
    p = p * z2 + 0.1999355085f;
    p = p * z2 - 0.3333314528f;
    F r = z + z * z2 * p;
    const F swap = select(ay > ax, one, zero), negative = select(x < 0.f, one, zero);
    r += swap * (kHalfPiF - 2.f * r);
    r += negative * (kPiF - 2.f * r);
    return vcopysign(r, y);
}

template <class F> HAZE_INLINE F smoothstep(float e0, float e1, F x) {
    const F t = vclamp((x - e0) * (1 / (e1 - e0)), 0.f, 1.f);
    return t * t * (3.f - 2.f * t);
}

// lobe::hgPhase(float g, float mu).
template <class F> HAZE_INLINE F hgPhase(float g, F mu) {
    const F q = (1 + g * g) - 2 * g * mu;
    return (1 - g * g) / (kFourPiF * q * vsqrt(q));
}

template <class F> struct Regime { F guard, cubature, table; };

// regimeT: the hybrid's weights from ρ/min(1, √(θ²/2 + θ_s²)).
template <class F, class Table> HAZE_INLINE Regime<F> regime(const Table& T, F rho, F theta) {
    Regime<F> w;
    if (T.isotropic) {
        w.guard = splat<F>(1.f);
        w.cubature = w.table = splat<F>(0.f);
        return w;
    }
    const F ratio = rho / vmin(splat<F>(1.f), vsqrt(theta * theta / 2.f + T.singularity * T.singularity));
    w.table = smoothstep(T.cubatureBand[0], T.cubatureBand[1], ratio);
    w.guard = 1.f - smoothstep(T.guardBand[0], T.guardBand[1], ratio);
    w.cubature = 1.f - w.guard - w.table;
    return w;
}

// The table axes' lookup (light_integral.cpp: locate): cell and fraction from
// the bits of value + offset; never outside [0, count − 2] whatever the value.
template <class F> HAZE_INLINE void locate(const LobeLaneAxis& a, F value, IntOf<F>& cell, F& frac) {
    using I = IntOf<F>;
    const F y = select(value > 0.f, value, splat<F>(0.f)) + a.offset;
    const I d = (I)y - int(a.base);
    cell = d >> a.shift;
    frac = __builtin_convertvector(d & ((1 << a.shift) - 1), F) * a.scale;
    const I over = cell >= a.count - 1;
    cell = over ? splatI<F>(a.count - 2) : cell;
    frac = select(over, splat<F>(1.f), frac);
}

// HgEdgeTable::primitives: J and W at t ∈ [0, π] in one cell, the row (ic, fc)
// located once per edge. A node's J and W sit side by side, so one 16-byte
// load per lane and row gives both columns of both tables.
template <class F> HAZE_INLINE void primitives(const LobeLaneTable& T, IntOf<F> ic, F fc, F t, F& j, F& w) {
    IntOf<F> it;
    F ft;
    locate(T.t, t, it, ft);
    const IntOf<F> at = (ic * T.stride + it) * 2;
    F j00, w00, j01, w01, j10, w10, j11, w11;
    loadQuads(T.nodes, at, j00, w00, j01, w01);
    loadQuads(T.nodes, at + 2 * T.stride, j10, w10, j11, w11);
    const F ja = j00 + ft * (j01 - j00), jb = j10 + ft * (j11 - j10);
    const F wa = w00 + ft * (w01 - w00), wb = w10 + ft * (w11 - w10);
    j = ja + fc * (jb - ja);
    w = wa + fc * (wb - wa);
}

// A column of the edge table (J(c, π) or W(c, 0)), linear in the row.
template <class F> HAZE_INLINE F column(const float* values, IntOf<F> ic, F fc) {
    F a, b;
    loadPairs(values, ic, a, b);
    return a + fc * (b - a);
}

// halfAngleVector: a positive multiple of (cos(t/2), sin(t/2)) from r(cos t, sin t).
template <class F> HAZE_INLINE void halfAngleVector(F x, F y, F r, F& ch, F& sh) {
    const IntOf<F> positive = x >= 0.f;
    ch = select(positive, r + x, vabs(y));
    sh = select(positive, y, vcopysign(r - x, y));
}

template <class F> struct V3 { F x, y, z; };
template <class F> HAZE_INLINE F dot(const V3<F>& a, const V3<F>& b) {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}
template <class F> HAZE_INLINE V3<F> cross(const V3<F>& a, const V3<F>& b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

// tableEdge: one edge's term of the lobe edge form from the tables, near form
// (J) and far form (ψ and W) blended; 0 where m = 0.
template <class F>
HAZE_INLINE F tableEdge(const V3<F>& qa, const V3<F>& m, F dab, F muA, F muB, const V3<F>& vp,
                        const LobeLaneTable& T) {
    using I = IntOf<F>;
    const F zero = splat<F>(0.f);
    const F mm = dot(m, m);
    const I ok = mm > 0.f;
    const F inv = 1.f / vsqrt(mm);
    const F sinD = mm * inv;
    const F c = vclamp(dot(m, vp) * inv, -1.f, 1.f);
    const F ac = vabs(c);
    const F s = vsqrt((1.f - ac) * (1.f + ac));
    const F delta = atan2v(sinD, dab);
    const F ya = dot(vp, cross(qa, m)) * inv, xa = dot(qa, vp);
    const F ta = atan2v(ya, xa);
    const F tb = ta + delta;
    const I containsNearest = (ta < 0.f) & (tb > 0.f);
    const F muNear = select(containsNearest, s, vmax(muA, muB));
    const F d2 = 2.f * (1.f - muNear);
    const float d0 = T.nearPeak;
    const F beta = 1.f - smoothstep(d0 * d0, 4 * d0 * d0, d2);
    const I wantNear = ok & (beta > 0.f), wantFar = ok & (beta < 1.f);
    if (!any(wantNear | wantFar))
        return zero;
    // HgEdgeTable's row coordinate z = |c|/(1 + √(1 − c²)), shared by every lookup of the edge.
    I ic;
    F fc;
    locate(T.c, ac / (1.f + s), ic, fc);
    // Both end points folded into [0, π] (light_integral.cpp: tableEdge).
    const I beyond = tb > kPiF;
    const F fa = vabs(ta), fb = select(tb < 0.f, -tb, select(beyond, kTwoPiF - tb, tb));
    F ja, wa, jb, wb;
    primitives(T, ic, fc, fa, ja, wa);
    primitives(T, ic, fc, fb, jb, wb);
    F x = zero;
    if (any(wantNear)) {
        const F jA = select(ta < 0.f, -ja, ja);
        F jB = select(tb < 0.f, -jb, jb);
        if (any(wantNear & beyond))
            jB = select(beyond, 2 * column(T.atPi, ic, fc) - jb, jB);
        x = select(beta > 0.f, 0.f + beta * c * (jB - jA), zero);
    }
    if (any(wantFar)) {
        F cha, sha, chd, shd;
        halfAngleVector(xa, ya, vsqrt(xa * xa + ya * ya), cha, sha);
        halfAngleVector(dab, sinD, vsqrt(dab * dab + mm), chd, shd);
        const F chb = cha * chd - sha * shd, shb = sha * chd + cha * shd;
        const F k = 1.f + s;
        const F uax = ac * cha, uay = k * sha, ubx = ac * chb, uby = k * shb;
        const F psi = atan2v(uax * uby - uay * ubx, uax * ubx + uay * uby);
        F dw = select(ta >= 0.f, select(beyond, -wb, wb) - wa, wa - wb);
        if (any(wantFar & containsNearest))
            dw = select(containsNearest, wa + wb - 2 * column(T.farAtZero, ic, fc), dw);
        const F term = select(c >= 0.f, psi, -psi) * kInvTwoPiF - c * dw;
        x = select(beta < 1.f, x + (1.f - beta) * term, x);
    }
    return select(ok, x, zero);
}

// Radon's 7-point rule (light_integral.cpp: RadonRule): the centre and
// a_k·(A + B + C) + (b_k − a_k)·X, X = C, B, A; the same double constants
// rounded to float.
struct Radon {
    float third, centreWeight, a[2], d[2], weight[2];
};
constexpr Radon radonRule() {
    const double r = 3.872983346207416885; // √15
    const double a1 = (6 - r) / 21, a2 = (6 + r) / 21;
    return {float(1.0 / 3),
            float(9.0 / 40),
            {float(a1), float(a2)},
            {float((9 + 2 * r) / 21 - a1), float((9 - 2 * r) / 21 - a2)},
            {float((155 - r) / 1200), float((155 + r) / 1200)}};
}
constexpr Radon kRadon = radonRule();

// triangleCubature: the ratio estimator Ω·Σ w p/|u|³ / Σ w/|u|³ on the gnomonic
// plane u·m = (A·m)(B·m)(C·m), m = A + B + C (the scalar form's eighth node has
// weight 0 and adds +0 to positive sums: left out).
template <class F>
HAZE_INLINE F triangleCubature(const V3<F>& A, const V3<F>& B, const V3<F>& C, F omega, const V3<F>& v,
                               float g) {
    const V3<F> m = {A.x + B.x + C.x, A.y + B.y + C.y, A.z + B.z + C.z};
    const F da = dot(A, m), db = dot(B, m), dc = dot(C, m);
    const F sa = db * dc, sb = da * dc, sc = da * db;
    const V3<F> ta = {A.x * sa, A.y * sa, A.z * sa}, tb = {B.x * sb, B.y * sb, B.z * sb},
                tc = {C.x * sc, C.y * sc, C.z * sc};
    const V3<F> sum3 = {ta.x + tb.x + tc.x, ta.y + tb.y + tc.y, ta.z + tb.z + tc.z};
    const V3<F>* corners[3] = {&tc, &tb, &ta};
    const float onePlusG2 = 1 + g * g, twoG = 2 * g;
    F sum = splat<F>(0.f), jacobian = splat<F>(0.f);
    for (int k = 0; k < 7; ++k) {
        F ux, uy, uz;
        float w;
        if (k == 0) {
            ux = sum3.x * kRadon.third, uy = sum3.y * kRadon.third, uz = sum3.z * kRadon.third;
            w = kRadon.centreWeight;
        } else {
            const int group = (k - 1) / 3;
            const float a = kRadon.a[group], d = kRadon.d[group];
            const V3<F>& corner = *corners[(k - 1) % 3];
            ux = sum3.x * a + corner.x * d, uy = sum3.y * a + corner.y * d, uz = sum3.z * a + corner.z * d;
            w = kRadon.weight[group];
        }
        const F l2 = ux * ux + uy * uy + uz * uz;
        const F len = vsqrt(l2);
        const F x = (onePlusG2 * len - twoG * (ux * v.x + uy * v.y + uz * v.z)) * len;
        const F p = x * vsqrt(x), j = l2 * len;
        const F inv = w / (p * j);
        sum += inv * j;
        jacobian += inv * p;
    }
    return omega * sum / jacobian * (1 - g * g) * kInvFourPiF;
}

// ---------------------------------------------------------------------------
// Lane compaction: what a regime needs of each lane, stored by the main
// vectors (structure of arrays, lane p at [p]) and read back by the groups.

// The lanes of `bits` in groups of the narrowest width that holds the rest,
// each group's lane list padded with its last lane (whose result is ignored):
// op.template operator()<G>(lanes, count).
template <class G, class Op> HAZE_INLINE void runGroup(const int* list, int count, const Op& op) {
    constexpr int W = kWidthOf<G>;
    int lanes[W];
    for (int p = 0; p < W; ++p)
        lanes[p] = list[p < count ? p : count - 1];
    op.template operator()<G>(lanes, count);
}
template <class Op> HAZE_INLINE void forGroups(unsigned bits, const Op& op) {
    int list[kLanes];
    int n = 0;
    for (; bits; bits &= bits - 1)
        list[n++] = __builtin_ctz(bits);
    for (int at = 0; at < n;) {
        const int left = n - at;
#if defined(__AVX512F__)
        const int width = left > 8 ? 16 : left > 4 ? 8 : 4;
        if (width == 16)
            runGroup<VecF16>(list + at, left < 16 ? left : 16, op);
        else if (width == 8)
            runGroup<VecF8>(list + at, left, op);
        else
            runGroup<VecF4>(list + at, left, op);
#elif defined(__AVX2__)
        const int width = left > 4 ? 8 : 4;
        if (width == 8)
            runGroup<VecF8>(list + at, left < 8 ? left : 8, op);
        else
            runGroup<VecF4>(list + at, left, op);
#else
        const int width = 4;
        runGroup<VecF4>(list + at, left < 4 ? left : 4, op);
#endif
        at += width;
    }
}

// A group's values of one stored quantity: one load where the lanes are
// contiguous (ascending and distinct, so not padded: the last two differ).
template <class G> HAZE_INLINE G gatherLanes(const float* values, const int* lanes) {
    constexpr int W = kWidthOf<G>;
    if (lanes[W - 1] != lanes[W - 2] && lanes[W - 1] - lanes[0] == W - 1)
        return load<G>(values + lanes[0]);
    G v;
    for (int p = 0; p < W; ++p)
        v[p] = values[lanes[p]];
    return v;
}
template <class G> HAZE_INLINE void scatterLanes(float* values, const int* lanes, int count, G v) {
    for (int p = 0; p < count; ++p)
        values[lanes[p]] = v[p];
}

// What the polygon lobe's regimes need of each lane, for N vertices.
template <int N> struct PolygonLanes {
    float qx[N][kLanes], qy[N][kLanes], qz[N][kLanes]; // P_i − x
    float ux[N][kLanes], uy[N][kLanes], uz[N][kLanes]; // unit directions
    float fan[N][kLanes];                              // fan solid angles, i = 1..N−2
    float mu[N][kLanes];                               // unit directions · vp (table lanes)
    float vx[kLanes], vy[kLanes], vz[kLanes];
    float omega[kLanes], sign[kLanes];
    float lobe[kLanes]; // after the guard's term
    float wCubature[kLanes], wTable[kLanes];
    float cubature[kLanes] = {}, table[kLanes] = {}; // read (and discarded) for lanes that need neither
    std::int32_t valid[kLanes], useCubature[kLanes], useTable[kLanes];
    unsigned cubatureBits = 0, tableBits = 0;
};

// The cubature over the fan of one vector of lanes (hybridParts).
template <int N, class F> HAZE_INLINE F fanCubature(const V3<F>* u, const F* fan, const V3<F>& v, float g) {
    F cubature = splat<F>(0.f);
    for (int i = 1; i + 1 < N; ++i)
        cubature += triangleCubature(u[0], u[i], u[i + 1], fan[i], v, g);
    return cubature;
}

// The edge form from the tables of one vector of lanes (polygonPartsT's
// tablePart: edges from the world-space edge vectors).
template <int N, class F>
HAZE_INLINE F edgeForm(const LobeLanePolygon& L, const LobeLaneTable& T, const V3<F>* q, const F* mu,
                       const V3<F>& vp, F omega, F sign) {
    F sum = splat<F>(0.f);
    for (int i = 0; i < N; ++i) {
        const V3<F> e = {splat<F>(L.ex[i]), splat<F>(L.ey[i]), splat<F>(L.ez[i])};
        sum += tableEdge(q[i], cross(q[i], e), dot(q[i], q[i]) + dot(q[i], e), mu[i],
                         mu[i + 1 == N ? 0 : i + 1], vp, T);
    }
    return omega * kInvFourPiF + sign * sum;
}

// viewFrom, the centroid, the regime and the guard's term (hybridParts) on one
// main vector of lanes. A regime more than half of its lanes need is computed
// here; fewer lanes are left to the packed groups, with what they need stored.
template <int N>
HAZE_INLINE void polygonView(const LobeLanePolygon& L, const LobeLaneTable& T, const float* xs,
                             const float* ys, const float* zs, const float* vxs, const float* vys,
                             const float* vzs, PolygonLanes<N>& S, int first) {
    using F = MainF;
    using I = IntOf<F>;
    const F zero = splat<F>(0.f), one = splat<F>(1.f);
    const V3<F> x = {load<F>(xs + first), load<F>(ys + first), load<F>(zs + first)};
    const V3<F> v = {load<F>(vxs + first), load<F>(vys + first), load<F>(vzs + first)};
    const F h = L.nx * x.x + L.ny * x.y + L.nz * x.z - L.offset;
    const I front = h > 0.f;
    const I back = L.twoSided ? I(h < 0.f) : I{};
    const F sign = select(front, splat<F>(-1.f), select(back, one, zero));
    V3<F> q[N], u[N];
    F len[N];
    for (int i = 0; i < N; ++i) {
        q[i] = {L.px[i] - x.x, L.py[i] - x.y, L.pz[i] - x.z};
        len[i] = vsqrt(dot(q[i], q[i]));
        const F inv = 1.f / len[i];
        u[i] = {q[i].x * inv, q[i].y * inv, q[i].z * inv};
    }
    F omega = zero;
    V3<F> centroid = {zero, zero, zero};
    F fan[N] = {}; // entries 1..N−2 used
    for (int i = 1; i + 1 < N; ++i) {
        const V3<F>& qi = q[i];
        const V3<F>& qj = q[i + 1];
        const F num = q[0].x * L.fx[i] + q[0].y * L.fy[i] + q[0].z * L.fz[i];
        const F den = len[0] * len[i] * len[i + 1] + dot(q[0], qi) * len[i + 1] + dot(q[0], qj) * len[i] +
                      dot(qi, qj) * len[0];
        const F part = sign * 2.f * atan2v(num, den);
        fan[i] = part;
        omega += part;
        centroid.x += (u[0].x + u[i].x + u[i + 1].x) * part;
        centroid.y += (u[0].y + u[i].y + u[i + 1].y) * part;
        centroid.z += (u[0].z + u[i].z + u[i + 1].z) * part;
    }
    const I valid = (front | back) & (omega > 0.f);
    store(S.omega + first, omega);
    __builtin_memcpy(S.valid + first, &valid, sizeof valid);
    if (!any(valid)) {
        __builtin_memset(S.useCubature + first, 0, sizeof valid);
        __builtin_memset(S.useTable + first, 0, sizeof valid);
        return;
    }
    const F cinv = 1.f / vsqrt(dot(centroid, centroid));
    const V3<F> a = {centroid.x * cinv, centroid.y * cinv, centroid.z * cinv};
    // hybridParts: ρ and θ as chords from the centroid direction.
    F rho2 = zero;
    for (int i = 0; i < N; ++i) {
        const V3<F> d = {u[i].x - a.x, u[i].y - a.y, u[i].z - a.z};
        rho2 = vmax(rho2, dot(d, d));
    }
    const F rho = vsqrt(rho2);
    const V3<F> toPeak = {a.x - v.x * T.viewSign, a.y - v.y * T.viewSign, a.z - v.z * T.viewSign};
    const F theta = vsqrt(dot(toPeak, toPeak));
    const Regime<F> w = regime(T, rho, theta);
    const I useGuard = valid & (w.guard > 0.f), useCubature = valid & (w.cubature > 0.f),
            useTable = valid & (w.table > 0.f);
    F lobe = zero;
    if (any(useGuard)) {
        const F guard = omega * hgPhase(T.g, vclamp(dot(a, v), -1.f, 1.f));
        lobe = select(useGuard, lobe + w.guard * guard, lobe);
    }
    store(S.lobe + first, lobe);
    store(S.wCubature + first, w.cubature);
    store(S.wTable + first, w.table);
    __builtin_memcpy(S.useCubature + first, &useCubature, sizeof useCubature);
    __builtin_memcpy(S.useTable + first, &useTable, sizeof useTable);
    const unsigned cubatureBits = laneBits(useCubature), tableBits = laneBits(useTable);
    const int cubatureLanes = __builtin_popcount(cubatureBits), tableLanes = __builtin_popcount(tableBits);
    const V3<F> vp = {v.x * T.viewSign, v.y * T.viewSign, v.z * T.viewSign};
    F mu[N];
    if (tableLanes > 0)
        for (int i = 0; i < N; ++i)
            mu[i] = dot(u[i], vp);
    if (cubatureLanes > kMainWidth / 2)
        store(S.cubature + first, fanCubature<N>(u, fan, v, T.g));
    else
        S.cubatureBits |= cubatureBits << first;
    if (tableLanes > kMainWidth / 2)
        store(S.table + first, edgeForm<N>(L, T, q, mu, vp, omega, sign));
    else
        S.tableBits |= tableBits << first;
    const bool deferCubature = cubatureLanes > 0 && cubatureLanes <= kMainWidth / 2;
    const bool deferTable = tableLanes > 0 && tableLanes <= kMainWidth / 2;
    if (!deferCubature && !deferTable)
        return;
    store(S.vx + first, v.x), store(S.vy + first, v.y), store(S.vz + first, v.z);
    for (int i = 0; i < N; ++i) {
        if (deferCubature) {
            store(S.ux[i] + first, u[i].x), store(S.uy[i] + first, u[i].y), store(S.uz[i] + first, u[i].z);
            if (i >= 1 && i + 1 < N)
                store(S.fan[i] + first, fan[i]);
        }
        if (deferTable) {
            store(S.qx[i] + first, q[i].x), store(S.qy[i] + first, q[i].y), store(S.qz[i] + first, q[i].z);
            store(S.mu[i] + first, mu[i]);
        }
    }
    if (deferTable)
        store(S.sign + first, sign);
}

template <int N>
void polygonLanesOf(const LobeLanePolygon& L, const LobeLaneTable& T, const float* xs, const float* ys,
                    const float* zs, const float* vxs, const float* vys, const float* vzs, float* integral,
                    float* solidAngle) {
    PolygonLanes<N> S;
    for (int k = 0; k < kMainVectors; ++k)
        polygonView<N>(L, T, xs, ys, zs, vxs, vys, vzs, S, k * kMainWidth);
    // The sparse lanes of the regimes, packed.
    forGroups(S.cubatureBits, [&]<class G>(const int* lanes, int count) {
        V3<G> u[N];
        G fan[N] = {}; // entries 1..N−2 used
        for (int i = 0; i < N; ++i) {
            u[i] = {gatherLanes<G>(S.ux[i], lanes), gatherLanes<G>(S.uy[i], lanes),
                    gatherLanes<G>(S.uz[i], lanes)};
            if (i >= 1 && i + 1 < N)
                fan[i] = gatherLanes<G>(S.fan[i], lanes);
        }
        const V3<G> v = {gatherLanes<G>(S.vx, lanes), gatherLanes<G>(S.vy, lanes),
                         gatherLanes<G>(S.vz, lanes)};
        scatterLanes(S.cubature, lanes, count, fanCubature<N>(u, fan, v, T.g));
    });
    forGroups(S.tableBits, [&]<class G>(const int* lanes, int count) {
        V3<G> q[N];
        G mu[N];
        for (int i = 0; i < N; ++i) {
            q[i] = {gatherLanes<G>(S.qx[i], lanes), gatherLanes<G>(S.qy[i], lanes),
                    gatherLanes<G>(S.qz[i], lanes)};
            mu[i] = gatherLanes<G>(S.mu[i], lanes);
        }
        const V3<G> vp = {gatherLanes<G>(S.vx, lanes) * T.viewSign, gatherLanes<G>(S.vy, lanes) * T.viewSign,
                          gatherLanes<G>(S.vz, lanes) * T.viewSign};
        scatterLanes(
            S.table, lanes, count,
            edgeForm<N>(L, T, q, mu, vp, gatherLanes<G>(S.omega, lanes), gatherLanes<G>(S.sign, lanes)));
    });
    // combine: guard, then cubature, then table, as the scalar form adds them.
    for (int k = 0; k < kMainVectors; ++k) {
        using F = MainF;
        using I = IntOf<F>;
        const int first = k * kMainWidth;
        I valid, useCubature, useTable;
        __builtin_memcpy(&valid, S.valid + first, sizeof valid);
        __builtin_memcpy(&useCubature, S.useCubature + first, sizeof useCubature);
        __builtin_memcpy(&useTable, S.useTable + first, sizeof useTable);
        const F zero = splat<F>(0.f);
        F lobe = zero;
        if (any(valid)) {
            lobe = load<F>(S.lobe + first);
            if (any(useCubature))
                lobe = select(useCubature, lobe + load<F>(S.wCubature + first) * load<F>(S.cubature + first),
                              lobe);
            if (any(useTable))
                lobe = select(useTable, lobe + load<F>(S.wTable + first) * load<F>(S.table + first), lobe);
        }
        store(integral + first, select(valid, lobe, zero));
        store(solidAngle + first, select(valid, load<F>(S.omega + first), zero));
    }
}

void polygonLobeLanes(const LobeLanePolygon& light, const LobeLaneTable& table, const float* x,
                      const float* y, const float* z, const float* vx, const float* vy, const float* vz,
                      float* integral, float* solidAngle) {
    switch (light.count) {
    case 3:
        polygonLanesOf<3>(light, table, x, y, z, vx, vy, vz, integral, solidAngle);
        return;
    case 4:
        polygonLanesOf<4>(light, table, x, y, z, vx, vy, vz, integral, solidAngle);
        return;
    case 5:
        polygonLanesOf<5>(light, table, x, y, z, vx, vy, vz, integral, solidAngle);
        return;
    case 6:
        polygonLanesOf<6>(light, table, x, y, z, vx, vy, vz, integral, solidAngle);
        return;
    case 7:
        polygonLanesOf<7>(light, table, x, y, z, vx, vy, vz, integral, solidAngle);
        return;
    case 8:
        polygonLanesOf<8>(light, table, x, y, z, vx, vy, vz, integral, solidAngle);
        return;
    default: // lobeLanePolygon() refuses other counts
        for (int p = 0; p < kLanes; ++p)
            integral[p] = solidAngle[p] = 0;
    }
}

// HgCapTable::average: bilinear in (α, u = γ − α), u < 0 on the mirrored axis.
template <class F> HAZE_INLINE F capAverage(const LobeLaneCapTable& T, F alpha, F gamma) {
    using I = IntOf<F>;
    I ia, kp, kn;
    F fa, fp, fn;
    locate(T.alpha, alpha, ia, fa);
    const F u = gamma - alpha;
    locate(T.uPositive, u, kp, fp);
    locate(T.uNegative, -u, kn, fn);
    const I positive = u >= 0.f;
    const I iu = positive ? T.uZero + kp : T.uZero - kn - 1;
    const F fu = select(positive, fp, 1.f - fn);
    const I i0 = ia * T.stride + iu;
    F r00, r01, r10, r11;
    loadPairs(T.values, i0, r00, r01);
    loadPairs(T.values, i0 + T.stride, r10, r11);
    const F a = r00 + fu * (r01 - r00);
    const F b = r10 + fu * (r11 - r10);
    return a + fa * (b - a);
}

// sphereLobeT on one main vector of lanes.
HAZE_INLINE void sphereVector(const LobeLaneSphere& S, const LobeLaneCapTable& T, const float* xs,
                              const float* ys, const float* zs, const float* vxs, const float* vys,
                              const float* vzs, float* integral, float* solidAngle, int first) {
    using F = MainF;
    using I = IntOf<F>;
    const F zero = splat<F>(0.f), one = splat<F>(1.f);
    const V3<F> v = {load<F>(vxs + first), load<F>(vys + first), load<F>(vzs + first)};
    const V3<F> d = {S.cx - load<F>(xs + first), S.cy - load<F>(ys + first), S.cz - load<F>(zs + first)};
    const F dd = dot(d, d);
    const float radius = S.radius;
    const I inside = dd <= radius * radius;
    const F dist = vsqrt(dd);
    const F sinA = radius / dist;
    const F cosA = vsqrt((dist - radius) * (dist + radius)) / dist;
    const F omega = kTwoPiF * sinA * sinA / (1.f + cosA);
    const V3<F> a = {d.x / dist, d.y / dist, d.z / dist};
    const V3<F> peak = {a.x * T.viewSign, a.y * T.viewSign, a.z * T.viewSign};
    const F theta = vsqrt(vmax(zero, 2.f * (1.f - dot(peak, v))));
    const Regime<F> w = regime(T, sinA, theta);
    const F beta = 1.f - w.guard;
    const I outside = ~inside;
    F average = zero;
    if (any(outside & (beta < 1.f)))
        average = select(beta < 1.f, (1.f - beta) * hgPhase(T.g, vclamp(dot(a, v), -1.f, 1.f)), zero);
    if (any(outside & (beta > 0.f))) {
        const V3<F> ax = cross(a, v);
        F gamma = atan2v(vsqrt(dot(ax, ax)), dot(a, v));
        if (T.g < 0)
            gamma = kPiF - gamma;
        average = select(beta > 0.f, average + beta * capAverage(T, atan2v(sinA, cosA), gamma), average);
    }
    store(integral + first, select(inside, one, omega * average));
    store(solidAngle + first, select(inside, splat<F>(kFourPiF), omega));
}

void sphereLobeLanes(const LobeLaneSphere& light, const LobeLaneCapTable& table, const float* x,
                     const float* y, const float* z, const float* vx, const float* vy, const float* vz,
                     float* integral, float* solidAngle) {
    for (int k = 0; k < kMainVectors; ++k)
        sphereVector(light, table, x, y, z, vx, vy, vz, integral, solidAngle, k * kMainWidth);
}

} // namespace

extern const LobeKernels kLobeKernels = {IsaLevel::HAZE_ISA_LEVEL, polygonLobeLanes, sphereLobeLanes};

} // namespace haze::detail::HAZE_ISA_NAMESPACE
