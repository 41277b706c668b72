// The lane forms of the lobe integrals (lobe_kernels.h), compiled once per ISA
// level with that level's -march into namespace HAZE_ISA_NAMESPACE, and
// without floating-point contraction (CMake: -ffp-contract=off), so that
// every lane repeats the scalar float form of light_integral.cpp operation by
// operation: the same rounding, the same bits. Where the scalar form branches,
// both sides are computed and selected per lane; a regime, the near or far
// edge form or a table column is evaluated only when a lane of the vector
// needs it. Keep this file in step with light_integral.cpp (its test,
// tests/format/lobe_lanes_test.cpp, compares the bits).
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

// One vector per quantity, 16 lanes as one 64-byte vector with AVX-512, else
// two 32-byte halves (as lane_kernels.cpp).
typedef float VecF16 __attribute__((vector_size(64)));
typedef float VecF8 __attribute__((vector_size(32)));
typedef float VecF4 __attribute__((vector_size(16)));
typedef int VecI4 __attribute__((vector_size(16)));
#if defined(__AVX512F__)
using F = VecF16;
#else
using F = VecF8;
#endif
using I = decltype(F{} < F{}); // int32 lanes: comparisons give −1 / 0
constexpr int kWidth = int(sizeof(F) / sizeof(float));
constexpr int kHalves = kLanes / kWidth;

// The scalar form's float constants: float(π), float(2π) (= 2·float(π)),
// float(1/(2π)), float(1/(4π)).
constexpr float kPiF = 3.14159265358979323846f;
constexpr float kHalfPiF = kPiF / 2;
constexpr float kTwoPiF = 6.28318530717958647692f;
constexpr float kInvTwoPiF = float(1 / 6.28318530717958647692);
constexpr float kInvFourPiF = float(1 / 12.56637061435917295384);
constexpr float kFourPiF = 4 * kPiF;

HAZE_INLINE F load(const float* p) {
    F v;
    __builtin_memcpy(&v, p, sizeof v);
    return v;
}
HAZE_INLINE void store(float* p, F v) { __builtin_memcpy(p, &v, sizeof v); }
// x − (+0) is x for every x, −0 included (0 + x would turn −0 into +0).
HAZE_INLINE F splat(float x) { return x - F{}; }
HAZE_INLINE I splatI(int x) { return I{} + x; }

// std::min, std::max and std::clamp as the standard library defines them
// (which operand wins a tie or a NaN matters for the bits).
HAZE_INLINE F vmin(F a, F b) { return b < a ? b : a; }
HAZE_INLINE F vmax(F a, F b) { return a < b ? b : a; }
HAZE_INLINE F vclamp(F v, F lo, F hi) { return vmin(vmax(v, lo), hi); }
HAZE_INLINE F vabs(F x) { return (F)((I)x & 0x7fffffff); }
HAZE_INLINE F vcopysign(F x, F y) { return (F)(((I)x & 0x7fffffff) | ((I)y & int(0x80000000u))); }
HAZE_INLINE F select(I m, F a, F b) { return m ? a : b; }
HAZE_INLINE I selectI(I m, I a, I b) { return m ? a : b; }

// A double's worth of floats (two neighbours of a table) per lane.
HAZE_INLINE double pairAt(const float* base, int index) {
    double d;
    __builtin_memcpy(&d, base + index, sizeof d);
    return d;
}

// loadPairs: first[p] = base[index[p]], second[p] = base[index[p] + 1] (the two
// columns a bilinear lookup reads from a row). AVX2's gathers are slow on some
// CPUs (Zen 1–3); 64-bit loads of each pair and two shuffles are not.
#if defined(__AVX512F__)
HAZE_INLINE F vsqrt(F x) { return (F)_mm512_sqrt_ps((__m512)x); }
HAZE_INLINE F gather(const float* base, I index) { return (F)_mm512_i32gather_ps((__m512i)index, base, 4); }
HAZE_INLINE void loadPairs(const float* base, I index, F& first, F& second) {
    first = gather(base, index);
    second = gather(base, index + 1);
}
HAZE_INLINE bool any(I m) { return _mm512_test_epi32_mask((__m512i)m, (__m512i)m) != 0; }
// loadQuads: the four floats at base + index[p] of every lane p, transposed
// into four vectors (a 4 × 4 transpose within each 128-bit quarter).
HAZE_INLINE void loadQuads(const float* base, I index, F& q0, F& q1, F& q2, F& q3) {
    int i[16];
    __builtin_memcpy(i, &index, sizeof i);
    __m512 r[4];
    for (int k = 0; k < 4; ++k) {
        r[k] = _mm512_castps128_ps512(_mm_loadu_ps(base + i[k]));
        r[k] = _mm512_insertf32x4(r[k], _mm_loadu_ps(base + i[k + 4]), 1);
        r[k] = _mm512_insertf32x4(r[k], _mm_loadu_ps(base + i[k + 8]), 2);
        r[k] = _mm512_insertf32x4(r[k], _mm_loadu_ps(base + i[k + 12]), 3);
    }
    const __m512 t0 = _mm512_unpacklo_ps(r[0], r[1]), t1 = _mm512_unpacklo_ps(r[2], r[3]);
    const __m512 t2 = _mm512_unpackhi_ps(r[0], r[1]), t3 = _mm512_unpackhi_ps(r[2], r[3]);
    q0 = (F)_mm512_shuffle_ps(t0, t1, 0x44);
    q1 = (F)_mm512_shuffle_ps(t0, t1, 0xee);
    q2 = (F)_mm512_shuffle_ps(t2, t3, 0x44);
    q3 = (F)_mm512_shuffle_ps(t2, t3, 0xee);
}
#elif defined(__AVX2__)
HAZE_INLINE F vsqrt(F x) { return (F)_mm256_sqrt_ps((__m256)x); }
HAZE_INLINE void loadPairs(const float* base, I index, F& first, F& second) {
    int i[8];
    __builtin_memcpy(i, &index, sizeof i);
    // Pairs of lanes (0, 1, 4, 5) and (2, 3, 6, 7): a shuffle within each
    // 128-bit half then puts the lanes in order.
    const __m256 a = (__m256)_mm256_setr_pd(pairAt(base, i[0]), pairAt(base, i[1]), pairAt(base, i[4]), pairAt(base, i[5]));
    const __m256 b = (__m256)_mm256_setr_pd(pairAt(base, i[2]), pairAt(base, i[3]), pairAt(base, i[6]), pairAt(base, i[7]));
    first = (F)_mm256_shuffle_ps(a, b, 0x88);
    second = (F)_mm256_shuffle_ps(a, b, 0xdd);
}
HAZE_INLINE bool any(I m) { return !_mm256_testz_si256((__m256i)m, (__m256i)m); }
HAZE_INLINE void loadQuads(const float* base, I index, F& q0, F& q1, F& q2, F& q3) {
    int i[8];
    __builtin_memcpy(i, &index, sizeof i);
    auto row = [&](int k) {
        return _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_loadu_ps(base + i[k])), _mm_loadu_ps(base + i[k + 4]), 1);
    };
    const __m256 r0 = row(0), r1 = row(1), r2 = row(2), r3 = row(3);
    const __m256 t0 = _mm256_unpacklo_ps(r0, r1), t1 = _mm256_unpacklo_ps(r2, r3);
    const __m256 t2 = _mm256_unpackhi_ps(r0, r1), t3 = _mm256_unpackhi_ps(r2, r3);
    q0 = (F)_mm256_shuffle_ps(t0, t1, 0x44);
    q1 = (F)_mm256_shuffle_ps(t0, t1, 0xee);
    q2 = (F)_mm256_shuffle_ps(t2, t3, 0x44);
    q3 = (F)_mm256_shuffle_ps(t2, t3, 0xee);
}
#else
HAZE_INLINE F vsqrt(F x) {
    VecF4 a, b;
    __builtin_memcpy(&a, &x, 16);
    __builtin_memcpy(&b, reinterpret_cast<const char*>(&x) + 16, 16);
    a = (VecF4)_mm_sqrt_ps((__m128)a);
    b = (VecF4)_mm_sqrt_ps((__m128)b);
    F r;
    __builtin_memcpy(&r, &a, 16);
    __builtin_memcpy(reinterpret_cast<char*>(&r) + 16, &b, 16);
    return r;
}
HAZE_INLINE void loadPairs(const float* base, I index, F& first, F& second) {
    int i[8];
    __builtin_memcpy(i, &index, sizeof i);
    VecF4 f[2], s[2];
    for (int h = 0; h < 2; ++h) {
        const __m128 a = (__m128)_mm_setr_pd(pairAt(base, i[4 * h]), pairAt(base, i[4 * h + 1]));
        const __m128 b = (__m128)_mm_setr_pd(pairAt(base, i[4 * h + 2]), pairAt(base, i[4 * h + 3]));
        f[h] = (VecF4)_mm_shuffle_ps(a, b, 0x88);
        s[h] = (VecF4)_mm_shuffle_ps(a, b, 0xdd);
    }
    __builtin_memcpy(&first, f, sizeof first);
    __builtin_memcpy(&second, s, sizeof second);
}
HAZE_INLINE void loadQuads(const float* base, I index, F& q0, F& q1, F& q2, F& q3) {
    int i[8];
    __builtin_memcpy(i, &index, sizeof i);
    VecF4 q[4][2];
    for (int h = 0; h < 2; ++h) {
        __m128 r[4];
        for (int k = 0; k < 4; ++k) r[k] = _mm_loadu_ps(base + i[4 * h + k]);
        const __m128 t0 = _mm_unpacklo_ps(r[0], r[1]), t1 = _mm_unpacklo_ps(r[2], r[3]);
        const __m128 t2 = _mm_unpackhi_ps(r[0], r[1]), t3 = _mm_unpackhi_ps(r[2], r[3]);
        q[0][h] = (VecF4)_mm_shuffle_ps(t0, t1, 0x44);
        q[1][h] = (VecF4)_mm_shuffle_ps(t0, t1, 0xee);
        q[2][h] = (VecF4)_mm_shuffle_ps(t2, t3, 0x44);
        q[3][h] = (VecF4)_mm_shuffle_ps(t2, t3, 0xee);
    }
    __builtin_memcpy(&q0, q[0], sizeof q0);
    __builtin_memcpy(&q1, q[1], sizeof q1);
    __builtin_memcpy(&q2, q[2], sizeof q2);
    __builtin_memcpy(&q3, q[3], sizeof q3);
}
HAZE_INLINE bool any(I m) {
    VecI4 a, b;
    __builtin_memcpy(&a, &m, 16);
    __builtin_memcpy(&b, reinterpret_cast<const char*>(&m) + 16, 16);
    return _mm_movemask_epi8((__m128i)(a | b)) != 0;
}
#endif

// lobe::fastAtan2 (A&S 4.4.49 with the branch-free octant fix-up), lane by lane.
HAZE_INLINE F atan2v(F y, F x) {
    const F zero = splat(0.f), one = splat(1.f);
    const F ax = vabs(x), ay = vabs(y);
    const F big = vmax(ax, ay), small = vmin(ax, ay);
    const F z = select(big > 0.f, small / big, zero);
    const F z2 = z * z;
    F p = splat(0.0028662257f);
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

HAZE_INLINE F smoothstep(float e0, float e1, F x) {
    const F t = vclamp((x - e0) * (1 / (e1 - e0)), splat(0.f), splat(1.f));
    return t * t * (3.f - 2.f * t);
}

// lobe::hgPhase(float g, float mu).
HAZE_INLINE F hgPhase(float g, F mu) {
    const F q = (1 + g * g) - 2 * g * mu;
    return (1 - g * g) / (kFourPiF * q * vsqrt(q));
}

struct Regime {
    F guard, cubature, table;
};

// regimeT: the hybrid's weights from ρ/min(1, √(θ²/2 + θ_s²)).
HAZE_INLINE Regime regime(std::int32_t isotropic, float singularity, const float* guardBand,
                          const float* cubatureBand, F rho, F theta) {
    Regime w;
    if (isotropic) {
        w.guard = splat(1.f);
        w.cubature = w.table = splat(0.f);
        return w;
    }
    const F ratio = rho / vmin(splat(1.f), vsqrt(theta * theta / 2.f + singularity * singularity));
    w.table = smoothstep(cubatureBand[0], cubatureBand[1], ratio);
    w.guard = 1.f - smoothstep(guardBand[0], guardBand[1], ratio);
    w.cubature = 1.f - w.guard - w.table;
    return w;
}

// The table axes' lookup (light_integral.cpp: locate): cell and fraction from
// the bits of value + offset; never outside [0, count − 2] whatever the value.
HAZE_INLINE void locate(const LobeLaneAxis& a, F value, I& cell, F& frac) {
    const F y = select(value > 0.f, value, splat(0.f)) + a.offset;
    const I d = (I)y - int(a.base);
    cell = d >> a.shift;
    frac = __builtin_convertvector(d & ((1 << a.shift) - 1), F) * a.scale;
    const I over = cell >= a.count - 1;
    cell = selectI(over, splatI(a.count - 2), cell);
    frac = select(over, splat(1.f), frac);
}

HAZE_INLINE F bilinear(const float* values, int stride, I ic, F fc, I it, F ft) {
    const I i0 = ic * stride + it;
    F r00, r01, r10, r11;
    loadPairs(values, i0, r00, r01);
    loadPairs(values, i0 + stride, r10, r11);
    const F a = r00 + ft * (r01 - r00);
    const F b = r10 + ft * (r11 - r10);
    return a + fc * (b - a);
}

// HgEdgeTable::primitives: J and W at t ∈ [0, π] in one cell, the row (ic, fc)
// located once per edge. A node's J and W sit side by side, so one 16-byte
// load per lane and row gives both columns of both tables.
HAZE_INLINE void primitives(const LobeLaneTable& T, I ic, F fc, F t, F& j, F& w) {
    I it;
    F ft;
    locate(T.t, t, it, ft);
    const I at = (ic * T.stride + it) * 2;
    F j00, w00, j01, w01, j10, w10, j11, w11;
    loadQuads(T.nodes, at, j00, w00, j01, w01);
    loadQuads(T.nodes, at + 2 * T.stride, j10, w10, j11, w11);
    const F ja = j00 + ft * (j01 - j00), jb = j10 + ft * (j11 - j10);
    const F wa = w00 + ft * (w01 - w00), wb = w10 + ft * (w11 - w10);
    j = ja + fc * (jb - ja);
    w = wa + fc * (wb - wa);
}

// A column of the edge table (J(c, π) or W(c, 0)), linear in the row.
HAZE_INLINE F column(const float* values, I ic, F fc) {
    F a, b;
    loadPairs(values, ic, a, b);
    return a + fc * (b - a);
}

// halfAngleVector: a positive multiple of (cos(t/2), sin(t/2)) from r(cos t, sin t).
HAZE_INLINE void halfAngleVector(F x, F y, F r, F& ch, F& sh) {
    const I positive = x >= 0.f;
    ch = select(positive, r + x, vabs(y));
    sh = select(positive, y, vcopysign(r - x, y));
}

struct V3 {
    F x, y, z;
};
HAZE_INLINE F dot(const V3& a, const V3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
HAZE_INLINE V3 cross(const V3& a, const V3& b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

// tableEdge: one edge's term of the lobe edge form from the tables, near form
// (J) and far form (ψ and W) blended; 0 where m = 0 and where `need` is clear.
HAZE_INLINE F tableEdge(const V3& qa, const V3& m, F dab, F muA, F muB, const V3& vp, const LobeLaneTable& T,
                        I need) {
    const F zero = splat(0.f);
    const F mm = dot(m, m);
    const I ok = need & (mm > 0.f);
    const F inv = 1.f / vsqrt(mm);
    const F sinD = mm * inv;
    const F c = vclamp(dot(m, vp) * inv, splat(-1.f), splat(1.f));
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
    if (!any(wantNear | wantFar)) return zero;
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
        if (any(wantNear & beyond)) jB = select(beyond, 2 * column(T.atPi, ic, fc) - jb, jB);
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
HAZE_INLINE F triangleCubature(const V3& A, const V3& B, const V3& C, F omega, const V3& v, float g) {
    const V3 m = {A.x + B.x + C.x, A.y + B.y + C.y, A.z + B.z + C.z};
    const F da = dot(A, m), db = dot(B, m), dc = dot(C, m);
    const F sa = db * dc, sb = da * dc, sc = da * db;
    const V3 ta = {A.x * sa, A.y * sa, A.z * sa}, tb = {B.x * sb, B.y * sb, B.z * sb},
             tc = {C.x * sc, C.y * sc, C.z * sc};
    const V3 sum3 = {ta.x + tb.x + tc.x, ta.y + tb.y + tc.y, ta.z + tb.z + tc.z};
    const V3* corners[3] = {&tc, &tb, &ta};
    const float onePlusG2 = 1 + g * g, twoG = 2 * g;
    F sum = splat(0.f), jacobian = splat(0.f);
    for (int k = 0; k < 7; ++k) {
        F ux, uy, uz;
        float w;
        if (k == 0) {
            ux = sum3.x * kRadon.third, uy = sum3.y * kRadon.third, uz = sum3.z * kRadon.third;
            w = kRadon.centreWeight;
        } else {
            const int group = (k - 1) / 3;
            const float a = kRadon.a[group], d = kRadon.d[group];
            const V3& corner = *corners[(k - 1) % 3];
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

// polygonLobe (viewFrom, hybridParts, combine) on one vector of lanes.
template <int N>
HAZE_INLINE void polygonVector(const LobeLanePolygon& L, const LobeLaneTable& T, const float* xs, const float* ys,
                               const float* zs, const float* vxs, const float* vys, const float* vzs,
                               float* integral, float* solidAngle, int first) {
    const F zero = splat(0.f), one = splat(1.f);
    const V3 x = {load(xs + first), load(ys + first), load(zs + first)};
    const V3 v = {load(vxs + first), load(vys + first), load(vzs + first)};
    // viewFrom
    const F h = L.nx * x.x + L.ny * x.y + L.nz * x.z - L.offset;
    const I front = h > 0.f;
    const I back = L.twoSided ? I(h < 0.f) : I{};
    const F sign = select(front, splat(-1.f), select(back, one, zero));
    V3 q[N], u[N];
    F len[N];
    for (int i = 0; i < N; ++i) {
        q[i] = {L.px[i] - x.x, L.py[i] - x.y, L.pz[i] - x.z};
        len[i] = vsqrt(dot(q[i], q[i]));
        const F inv = 1.f / len[i];
        u[i] = {q[i].x * inv, q[i].y * inv, q[i].z * inv};
    }
    F omega = zero;
    V3 centroid = {zero, zero, zero};
    F fan[N];
    for (int i = 1; i + 1 < N; ++i) {
        const V3& qi = q[i];
        const V3& qj = q[i + 1];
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
    if (!any(valid)) {
        store(integral + first, zero);
        store(solidAngle + first, zero);
        return;
    }
    const F cinv = 1.f / vsqrt(dot(centroid, centroid));
    const V3 a = {centroid.x * cinv, centroid.y * cinv, centroid.z * cinv};
    // hybridParts: ρ and θ as chords from the centroid direction.
    F rho2 = zero;
    for (int i = 0; i < N; ++i) {
        const V3 d = {u[i].x - a.x, u[i].y - a.y, u[i].z - a.z};
        rho2 = vmax(rho2, dot(d, d));
    }
    const F rho = vsqrt(rho2);
    const V3 toPeak = {a.x - v.x * T.viewSign, a.y - v.y * T.viewSign, a.z - v.z * T.viewSign};
    const F theta = vsqrt(dot(toPeak, toPeak));
    const Regime w = regime(T.isotropic, T.singularity, T.guardBand, T.cubatureBand, rho, theta);
    const I useGuard = valid & (w.guard > 0.f), useCubature = valid & (w.cubature > 0.f),
            useTable = valid & (w.table > 0.f);
    F lobe = zero;
    if (any(useGuard)) {
        const F guard = omega * hgPhase(T.g, vclamp(dot(a, v), splat(-1.f), one));
        lobe = select(useGuard, lobe + w.guard * guard, lobe);
    }
    if (any(useCubature)) {
        F cubature = zero;
        for (int i = 1; i + 1 < N; ++i) cubature += triangleCubature(u[0], u[i], u[i + 1], fan[i], v, T.g);
        lobe = select(useCubature, lobe + w.cubature * cubature, lobe);
    }
    if (any(useTable)) {
        const V3 vp = {v.x * T.viewSign, v.y * T.viewSign, v.z * T.viewSign};
        F mu[N];
        for (int i = 0; i < N; ++i) mu[i] = dot(u[i], vp);
        F sum = zero;
        for (int i = 0; i < N; ++i) {
            const int j = i + 1 == N ? 0 : i + 1;
            const V3 e = {splat(L.ex[i]), splat(L.ey[i]), splat(L.ez[i])};
            sum += tableEdge(q[i], cross(q[i], e), dot(q[i], q[i]) + dot(q[i], e), mu[i], mu[j], vp, T, useTable);
        }
        const F table = omega * kInvFourPiF + sign * sum;
        lobe = select(useTable, lobe + w.table * table, lobe);
    }
    store(integral + first, select(valid, lobe, zero));
    store(solidAngle + first, select(valid, omega, zero));
}

template <int N>
void polygonLanesOf(const LobeLanePolygon& light, const LobeLaneTable& table, const float* x, const float* y,
                    const float* z, const float* vx, const float* vy, const float* vz, float* integral,
                    float* solidAngle) {
    for (int h = 0; h < kHalves; ++h)
        polygonVector<N>(light, table, x, y, z, vx, vy, vz, integral, solidAngle, h * kWidth);
}

void polygonLobeLanes(const LobeLanePolygon& light, const LobeLaneTable& table, const float* x, const float* y,
                      const float* z, const float* vx, const float* vy, const float* vz, float* integral,
                      float* solidAngle) {
    switch (light.count) {
    case 3: polygonLanesOf<3>(light, table, x, y, z, vx, vy, vz, integral, solidAngle); return;
    case 4: polygonLanesOf<4>(light, table, x, y, z, vx, vy, vz, integral, solidAngle); return;
    case 5: polygonLanesOf<5>(light, table, x, y, z, vx, vy, vz, integral, solidAngle); return;
    case 6: polygonLanesOf<6>(light, table, x, y, z, vx, vy, vz, integral, solidAngle); return;
    case 7: polygonLanesOf<7>(light, table, x, y, z, vx, vy, vz, integral, solidAngle); return;
    case 8: polygonLanesOf<8>(light, table, x, y, z, vx, vy, vz, integral, solidAngle); return;
    default: // lobeLanePolygon() refuses other counts
        for (int p = 0; p < kLanes; ++p) integral[p] = solidAngle[p] = 0;
    }
}

// HgCapTable::average: bilinear in (α, u = γ − α), u < 0 on the mirrored axis.
HAZE_INLINE F capAverage(const LobeLaneCapTable& T, F alpha, F gamma) {
    I ia, kp, kn;
    F fa, fp, fn;
    locate(T.alpha, alpha, ia, fa);
    const F u = gamma - alpha;
    locate(T.uPositive, u, kp, fp);
    locate(T.uNegative, -u, kn, fn);
    const I positive = u >= 0.f;
    const I iu = selectI(positive, T.uZero + kp, T.uZero - kn - 1);
    const F fu = select(positive, fp, 1.f - fn);
    return bilinear(T.values, T.stride, ia, fa, iu, fu);
}

// sphereLobeT on one vector of lanes.
HAZE_INLINE void sphereVector(const LobeLaneSphere& S, const LobeLaneCapTable& T, const float* xs, const float* ys,
                              const float* zs, const float* vxs, const float* vys, const float* vzs, float* integral,
                              float* solidAngle, int first) {
    const F zero = splat(0.f), one = splat(1.f);
    const V3 v = {load(vxs + first), load(vys + first), load(vzs + first)};
    const V3 d = {S.cx - load(xs + first), S.cy - load(ys + first), S.cz - load(zs + first)};
    const F dd = dot(d, d);
    const float radius = S.radius;
    const I inside = dd <= radius * radius;
    const F dist = vsqrt(dd);
    const F sinA = radius / dist;
    const F cosA = vsqrt((dist - radius) * (dist + radius)) / dist;
    const F omega = kTwoPiF * sinA * sinA / (1.f + cosA);
    const V3 a = {d.x / dist, d.y / dist, d.z / dist};
    const V3 peak = {a.x * T.viewSign, a.y * T.viewSign, a.z * T.viewSign};
    const F theta = vsqrt(vmax(zero, 2.f * (1.f - dot(peak, v))));
    const Regime w = regime(T.isotropic, T.singularity, T.guardBand, T.cubatureBand, sinA, theta);
    const F beta = 1.f - w.guard;
    const I outside = ~inside;
    F average = zero;
    if (any(outside & (beta < 1.f)))
        average = select(beta < 1.f, (1.f - beta) * hgPhase(T.g, vclamp(dot(a, v), splat(-1.f), one)), zero);
    if (any(outside & (beta > 0.f))) {
        const V3 ax = cross(a, v);
        F gamma = atan2v(vsqrt(dot(ax, ax)), dot(a, v));
        if (T.g < 0) gamma = kPiF - gamma;
        average = select(beta > 0.f, average + beta * capAverage(T, atan2v(sinA, cosA), gamma), average);
    }
    store(integral + first, select(inside, one, omega * average));
    store(solidAngle + first, select(inside, splat(kFourPiF), omega));
}

void sphereLobeLanes(const LobeLaneSphere& light, const LobeLaneCapTable& table, const float* x, const float* y,
                     const float* z, const float* vx, const float* vy, const float* vz, float* integral,
                     float* solidAngle) {
    for (int h = 0; h < kHalves; ++h)
        sphereVector(light, table, x, y, z, vx, vy, vz, integral, solidAngle, h * kWidth);
}

} // namespace

extern const LobeKernels kLobeKernels = {IsaLevel::HAZE_ISA_LEVEL, polygonLobeLanes, sphereLobeLanes};

} // namespace haze::detail::HAZE_ISA_NAMESPACE
