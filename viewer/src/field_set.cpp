// FieldSet: matching field assets to scene objects (name, kind, mesh hash,
// σt, rigid motion since the bake) and the per-point SH evaluation of
// DESIGN.md §5 (interpolate, rotate, multiply, dot with a zonal kernel).

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <sstream>
#include <utility>

#include <unistd.h>

#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/sh_plan.h"
#include "haze/view/render.h"

// The per-point loops run in clones for x86-64-v4 (AVX-512), x86-64-v3
// (AVX2 + FMA: a bare "avx2" or "avx512f" clone has no FMA) and the baseline,
// picked once at load time (GCC ifunc); a machine always runs the same clone,
// so images stay identical for any thread count.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__)
#define HAZE_SIMD_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"), optimize("no-trapping-math")))
#define HAZE_HAVE_SIMD_CLONES 1
#else
#define HAZE_SIMD_CLONES
#endif

namespace haze::view {

namespace {

// One asset in use, with the motion of its object since the bake.
struct Asset {
    std::string path;
    Field field;
    bool moved = false;
    Affine bakeFromRender;           // M⁻¹: render world → bake world (the field frame)
    std::unique_ptr<sh::Rotation> rotation; // M.linear: field-frame SH → render-frame SH
    Vec3 centre;                     // layout centre, field frame
    double rMax2 = 0;
    bool alwaysEvaluate = false;     // an OOF with a far-field model
    // An SRF whose three channels are one colour times one scalar field
    // (every light of one emissive colour: the bake multiplies L_e per
    // channel): interpolated once as `scalar` (samples × N), times `colour`.
    bool monochrome = false;
    float colour[3] = {1, 1, 1};
    std::vector<float> scalar;
    // SRF samples whose coefficients are all 0 (behind a one-sided emitter,
    // shadowed by the light itself): a point whose 8 corners are all such
    // samples gets exactly 0 from this light, so nothing else is evaluated there.
    std::vector<std::uint8_t> zeroSample;
    Vec3 centreRender;               // layout centre, render frame

    // Interpolation constants in single precision (the batched path).
    float rMin2 = 0, rMaxF2 = 0;     // squared radii
    float shellScale = 0, logRMin = 0; // s = shellScale·(½ ln r² − ln rMin)
    float thetaScale = 0, phiScale = 0;

    Vec3 toField(const Vec3& x) const { return moved ? bakeFromRender.applyPoint(x) : x; }
};

struct ObjectAssets {
    int object = -1;
    std::string name;
    std::unique_ptr<Asset> srf; // lights only
    std::unique_ptr<Asset> oof;
    Vec3 boxMin, boxMax;        // world bounds in the render pose, with a rounding margin
    Vec3 sphereCentre;          // a bounding sphere in the render pose (box centre), with the margin
    double sphereRadius = 0;
};

std::string describe(FieldKind kind) {
    return kind == FieldKind::SourceRadiance ? "an SRF (source radiance field)" : "an OOF (object occlusion field)";
}

std::string formatNumber(double v) {
    std::ostringstream s;
    s.precision(9);
    s << v;
    return s.str();
}

// Splits "<dir>/<name>.srf.vdb" into name and kind; false for other names.
bool parseAssetFileName(const std::string& path, std::string& name, FieldKind& kind) {
    const std::string file = std::filesystem::path(path).filename().string();
    auto endsWith = [&](const char* suffix) {
        const std::size_t n = std::char_traits<char>::length(suffix);
        return file.size() > n && file.compare(file.size() - n, n, suffix) == 0;
    };
    if (endsWith(".srf.vdb")) {
        name = file.substr(0, file.size() - 8);
        kind = FieldKind::SourceRadiance;
        return true;
    }
    if (endsWith(".oof.vdb")) {
        name = file.substr(0, file.size() - 8);
        kind = FieldKind::ObjectOcclusion;
        return true;
    }
    return false;
}

std::string assetPath(const std::string& dir, const std::string& name, FieldKind kind) {
    return (std::filesystem::path(dir) / (name + "." + std::string(toString(kind)) + ".vdb")).string();
}

// Whether an SRF is colour × scalar to float rounding (then the renderer
// blends 16 floats per corner instead of 48 and dots once instead of three
// times; the result differs from the RGB path by < 1e-5 relative).
void detectMonochrome(Asset& asset) {
    const Field& f = asset.field;
    const int n = f.coefficientCount();
    const std::size_t samples = f.layout.sampleCount();
    if (f.metadata.srfColour) { // exactly colour × scalar (validated on read)
        const std::array<float, 3>& colour = *f.metadata.srfColour;
        const std::size_t reference = std::size_t(srfColourReference(colour));
        asset.scalar.resize(samples * std::size_t(n));
        for (std::size_t s = 0; s < samples; ++s)
            std::copy_n(f.coefficients.data() + (s * 3 + reference) * std::size_t(n), n,
                        asset.scalar.data() + s * std::size_t(n));
        asset.monochrome = true;
        std::copy(colour.begin(), colour.end(), asset.colour);
        return;
    }
    double sum[3] = {};
    float largest = 0;
    for (std::size_t s = 0; s < samples; ++s)
        for (int ch = 0; ch < 3; ++ch) {
            const float dc = f.coefficients[(s * 3 + std::size_t(ch)) * std::size_t(n)];
            sum[ch] += std::abs(double(dc));
        }
    for (float v : f.coefficients) largest = std::max(largest, std::abs(v));
    const int reference = sum[0] >= sum[1] && sum[0] >= sum[2] ? 0 : (sum[1] >= sum[2] ? 1 : 2);
    if (!(sum[reference] > 0)) return;
    float colour[3];
    for (int ch = 0; ch < 3; ++ch) colour[ch] = float(sum[ch] / sum[reference]);
    std::vector<float> scalar(samples * std::size_t(n));
    for (std::size_t s = 0; s < samples; ++s)
        for (int k = 0; k < n; ++k) {
            const float r = f.coefficients[(s * 3 + std::size_t(reference)) * std::size_t(n) + std::size_t(k)];
            for (int ch = 0; ch < 3; ++ch) {
                const float v = f.coefficients[(s * 3 + std::size_t(ch)) * std::size_t(n) + std::size_t(k)];
                if (std::abs(v - colour[ch] * r) > 1e-5f * std::abs(r) + 1e-7f * largest) return;
            }
            scalar[s * std::size_t(n) + std::size_t(k)] = r;
        }
    asset.monochrome = true;
    std::copy(colour, colour + 3, asset.colour);
    asset.scalar = std::move(scalar);
}

// M = T_now · T_bake⁻¹; refuses anything but a proper rigid motion.
void computeMotion(Asset& asset, const scene::Object& object) {
    const Affine& bake = asset.field.metadata.worldFromObject;
    Affine objectFromBake;
    if (!invert(bake, objectFromBake))
        throw Error(asset.path + ": object \"" + object.name +
                    "\": the bake-time transform (haze:world_from_object) is singular");
    const Affine m = object.worldFromObject * objectFromBake;
    const Mat3& r = m.linear;
    const Mat3 rrt = r * r.transposed();
    double offIdentity = 0;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) offIdentity = std::max(offIdentity, std::abs(rrt.m[i][j] - (i == j ? 1.0 : 0.0)));
    const double det = dot(Vec3(r.m[0][0], r.m[0][1], r.m[0][2]),
                           cross(Vec3(r.m[1][0], r.m[1][1], r.m[1][2]), Vec3(r.m[2][0], r.m[2][1], r.m[2][2])));
    if (!(offIdentity <= 1e-5) || !(det > 0))
        throw Error(asset.path + ": object \"" + object.name +
                    "\" moved non-rigidly since the bake (scale/shear); rebake it");
    double fromIdentity = 0;
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) fromIdentity = std::max(fromIdentity, std::abs(r.m[i][j] - (i == j ? 1.0 : 0.0)));
        fromIdentity = std::max(fromIdentity, std::abs(m.translation[i]) / (1.0 + asset.field.layout.rMax));
    }
    asset.moved = fromIdentity > 1e-9;
    asset.centre = asset.field.layout.centre;
    asset.centreRender = asset.moved ? m.applyPoint(asset.centre) : asset.centre;
    asset.rMax2 = asset.field.layout.rMax * asset.field.layout.rMax;
    {
        const ShellLayout& g = asset.field.layout;
        asset.rMin2 = float(g.rMin * g.rMin);
        asset.rMaxF2 = float(g.rMax * g.rMax * (1 + 4e-12));
        asset.shellScale = float((g.nShells - 1) / std::log(g.rMax / g.rMin));
        asset.logRMin = float(std::log(g.rMin));
        asset.thetaScale = float(g.nTheta / M_PI);
        asset.phiScale = float(g.nPhi / (2 * M_PI));
    }
    asset.alwaysEvaluate = asset.field.kind == FieldKind::ObjectOcclusion && asset.field.metadata.farField != FarField::None;
    if (asset.field.kind == FieldKind::SourceRadiance) {
        detectMonochrome(asset);
        const Field& f = asset.field;
        const std::size_t stride = std::size_t(f.sampleStride());
        asset.zeroSample.assign(f.layout.sampleCount(), 0);
        for (std::size_t s = 0; s < asset.zeroSample.size(); ++s) {
            const float* v = f.coefficients.data() + s * stride;
            asset.zeroSample[s] = std::all_of(v, v + stride, [](float x) { return x == 0.f; });
        }
    }
    if (asset.moved) {
        // Exact inverse of a rigid motion: Rᵀ, −Rᵀ·t.
        asset.bakeFromRender.linear = r.transposed();
        asset.bakeFromRender.translation = -(asset.bakeFromRender.linear * m.translation);
        asset.rotation = std::make_unique<sh::Rotation>(asset.field.shOrder, r);
    }
}


// ---- The batched per-point path (integrateMany) ---------------------------

constexpr int kLanes = 16;

// Helpers of the cloned loops must inline into every clone (GCC does not
// inline a default-target function into a target clone by itself), so they
// are forced inline and avoid std::min/max/fabs for the same reason.
#define HAZE_INLINE [[gnu::always_inline]] inline
constexpr float kSqrt4PiF = 3.5449077018110320546f;

// atan2 and ln in single precision for the lane loop (vatan2, vlog below):
// octant reduction and Cephes' atanf polynomial (≈ 2 ulp); exponent plus an
// atanh series on [√½, √2) (< 1e-9 relative to ln 2).

// The 8 trilinear corners of every lane: sample offsets (floats from the
// start of the coefficients) and weights, as Field::evaluate() picks them.
struct LaneCoordinates {
    std::int32_t offset[8][kLanes];
    float weight[8][kLanes];
    std::int32_t inside[kLanes]; // within rMax (32-bit: one vector width for the whole loop)
};

struct LayoutConstants {
    float rMin2, rMax2, shellScale, logRMin, thetaScale, phiScale;
    int nShells, nTheta, nPhi, stride;
};

// The lane loop in GCC vector types: one vector per quantity, so every
// clone compiles it to straight-line SIMD (vector comparisons make masks, ?:
// selects), whatever the floating-point trapping rules. The x86-64-v4 clone
// holds the 16 lanes in one 64-byte vector; the others run them as two
// 32-byte halves, because GCC compiles 64-byte comparisons, selects,
// conversions and shuffles lane by lane where the target has no such
// registers (with the 16-wide loop, a frame on an AVX2-only EPYC took
// 0.084 s instead of 0.050 s).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wpsabi" // the vector helpers are always inlined: no ABI crosses
#endif
typedef float VecF16 __attribute__((vector_size(64)));
typedef float VecF8 __attribute__((vector_size(32)));
template <class F> using IntVec = decltype(F{} < F{}); // the int32 vector of F's width
template <class F> constexpr int kWidth = int(sizeof(F) / sizeof(float));

// True where the 16 lanes fit one vector register: exactly the machines
// whose clone is the x86-64-v4 one (the same test as GCC's clone resolver),
// so every clone runs the width it has registers for.
HAZE_INLINE bool sixteenLanesInOneVector() {
#ifdef HAZE_HAVE_SIMD_CLONES
    static const bool wide = [] {
        __builtin_cpu_init();
        return __builtin_cpu_supports("x86-64-v4") != 0;
    }();
    return wide;
#else
    return false;
#endif
}

template <class F> HAZE_INLINE F vminf(F a, F b) { return b < a ? b : a; }
template <class F> HAZE_INLINE F vmaxf(F a, F b) { return a < b ? b : a; }
template <class F> HAZE_INLINE F splat(float v) { return F{} + v; }

template <class F> HAZE_INLINE F vsqrt(F x) { // x ≥ 0; seed and two Newton steps (≈ 1 ulp)
    using I = IntVec<F>;
    F y = (F)((I{} + 0x5f3759df) - (((I)x >> 1) & 0x7fffffff));
    y = y * (1.5f - 0.5f * x * y * y);
    y = y * (1.5f - 0.5f * x * y * y);
    return x * y;
}

template <class F> HAZE_INLINE F vatan2(F y, F x) { // atan2(0, 0) = 0, like std::atan2
    using I = IntVec<F>;
    const F ax = (F)((I)x & 0x7fffffff), ay = (F)((I)y & 0x7fffffff);
    const F mx = vmaxf(ax, ay), mn = vminf(ax, ay);
    const F a = mn / vmaxf(mx, splat<F>(1e-30f));
    const F one = a > 0.41421356237f ? splat<F>(1.f) : splat<F>(0.f);
    const F t = (a - one) / (1.f + one * a);
    const F z = t * t;
    F r = (((8.05374449538e-2f * z - 1.38776856032e-1f) * z + 1.99777106478e-1f) * z - 3.33329491539e-1f) * z * t + t;
    r += one * 0.78539816340f;
    r = ay > ax ? 1.57079632679f - r : r;
    r = x < 0.f ? 3.14159265359f - r : r;
    return y < 0.f ? -r : r;
}

template <class F> HAZE_INLINE F vlog(F x) { // x ≥ 0; ln 0 is a large negative number (callers clamp)
    using I = IntVec<F>;
    const I bits = (I)x;
    I e = ((bits >> 23) & 0xff) - 127;
    F m = (F)((bits & 0x007fffff) | 0x3f800000);
    const I high = m > 1.41421356237f;
    m = high ? 0.5f * m : m;
    e = high ? e + 1 : e;
    const F t = (m - 1.f) / (m + 1.f), t2 = t * t;
    const F lnm = 2.f * t * (1.f + t2 * (1.f / 3 + t2 * (1.f / 5 + t2 * (1.f / 7 + t2 * (1.f / 9)))));
    return __builtin_convertvector(e, F) * 0.69314718056f + lnm;
}

// Lanes [first, first + width of F) of laneCoordinates.
template <class F>
HAZE_INLINE void laneCoordinatesOf(const LayoutConstants& g, const float* dxs, const float* dys, const float* dzs,
                                   LaneCoordinates& c, int first) {
    using I = IntVec<F>;
    F dx, dy, dz;
    std::memcpy(&dx, dxs + first, sizeof dx);
    std::memcpy(&dy, dys + first, sizeof dy);
    std::memcpy(&dz, dzs + first, sizeof dz);
    const F rho2 = dx * dx + dz * dz, r2 = rho2 + dy * dy;
    const I inside = r2 <= g.rMax2;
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
        std::memcpy(c.offset[k] + first, &offsets[k], sizeof offsets[k]);
        std::memcpy(c.weight[k] + first, &weights[k], sizeof weights[k]);
    }
    const I one = inside & 1;
    std::memcpy(c.inside + first, &one, sizeof one);
}

HAZE_SIMD_CLONES void laneCoordinates(const LayoutConstants& g, const float* dxs, const float* dys, const float* dzs,
                                      LaneCoordinates& c) {
    if (sixteenLanesInOneVector()) {
        laneCoordinatesOf<VecF16>(g, dxs, dys, dzs, c, 0);
    } else {
        laneCoordinatesOf<VecF8>(g, dxs, dys, dzs, c, 0);
        laneCoordinatesOf<VecF8>(g, dxs, dys, dzs, c, 8);
    }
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
        blendCorners<S>(data, c, p, stride, aos + std::size_t(p) * std::size_t(stride));
    }
}

// Blends every lane p < lanes with blend[p] into aos row p (stride floats).
HAZE_SIMD_CLONES void blendLanes(const float* data, const LaneCoordinates& c, const std::uint8_t* blend, int lanes,
                                 int stride, float* aos) {
    switch (stride) {
    case 16: blendMarkedLanes<16>(data, c, blend, lanes, stride, aos); break;
    case 48: blendMarkedLanes<48>(data, c, blend, lanes, stride, aos); break;
    case 9: blendMarkedLanes<9>(data, c, blend, lanes, stride, aos); break;
    case 27: blendMarkedLanes<27>(data, c, blend, lanes, stride, aos); break;
    default: blendMarkedLanes<0>(data, c, blend, lanes, stride, aos); break;
    }
}

// One stage of transpose16 on two rows (upper, lower) of W floats, B < W:
// top[e] = e & B ? lower[e − B] : upper[e]; bottom[e] = e & B ? lower[e] : upper[e + B].
// __builtin_shufflevector (GCC ≥ 12 and Clang) takes the indices as constants,
// so they are expanded from the element pack.
template <int B, class F, std::size_t... E>
HAZE_INLINE void swapOffDiagonal(F& upper, F& lower, std::index_sequence<E...>) {
    constexpr int W = kWidth<F>;
    const F u = upper, l = lower;
    upper = __builtin_shufflevector(u, l, ((E & B) ? int(E) - B + W : int(E))...);
    lower = __builtin_shufflevector(u, l, ((E & B) ? int(E) + W : int(E) + B)...);
}

template <int B, class F>
HAZE_INLINE void transposeStage(F* row) {
    for (int i = 0; i < kWidth<F>; ++i)
        if (!(i & B)) swapOffDiagonal<B>(row[i], row[i + B], std::make_index_sequence<kWidth<F>>{});
}

HAZE_INLINE void transposeBlock8(VecF8* row) {
    transposeStage<4>(row);
    transposeStage<2>(row);
    transposeStage<1>(row);
}

// out[e·16 + p] = in[p·inStride + e] for 16 lanes p and 16 elements e, by
// swapping the off-diagonal blocks of 8, 4, 2, 1 (64 two-vector shuffles
// instead of 256 scalar moves).
HAZE_SIMD_CLONES void transpose16(const float* const* rows, float* out) {
    if (sixteenLanesInOneVector()) {
        VecF16 row[16];
        for (int p = 0; p < 16; ++p) std::memcpy(&row[p], rows[p], sizeof(VecF16));
        transposeStage<8>(row);
        transposeStage<4>(row);
        transposeStage<2>(row);
        transposeStage<1>(row);
        for (int e = 0; e < 16; ++e) std::memcpy(out + std::size_t(e) * 16, &row[e], sizeof(VecF16));
        return;
    }
    // As four 8 × 8 blocks, each transposed in registers (16 rows of two
    // halves would not fit the 16 AVX2 registers): out block (r, c) is the
    // transpose of in block (c, r).
    for (int blockRow = 0; blockRow < 2; ++blockRow)
        for (int blockColumn = 0; blockColumn < 2; ++blockColumn) {
            VecF8 row[8];
            for (int p = 0; p < 8; ++p) std::memcpy(&row[p], rows[8 * blockColumn + p] + 8 * blockRow, sizeof(VecF8));
            transposeBlock8(row);
            for (int e = 0; e < 8; ++e)
                std::memcpy(out + std::size_t(8 * blockRow + e) * 16 + std::size_t(8 * blockColumn), &row[e],
                            sizeof(VecF8));
        }
}

// Lanes [first, first + width of F) of selectLanes.
template <class F>
HAZE_INLINE void selectLanesOf(int n, const std::uint8_t* relevant, const std::uint8_t* valid, const float* product,
                               const float* occ, const float* cur, float* dst, int first) {
    F takeProduct = splat<F>(0.f), takeOcc = splat<F>(0.f);
    for (int p = 0; p < kWidth<F>; ++p) {
        takeProduct[p] = relevant[first + p] && valid[first + p] ? 1.f : 0.f;
        takeOcc[p] = relevant[first + p] && !valid[first + p] ? 1.f : 0.f;
    }
    for (int k = 0; k < n; ++k) {
        const std::size_t at = std::size_t(k) * kLanes + std::size_t(first);
        F a, b, c;
        std::memcpy(&a, product + at, sizeof a);
        std::memcpy(&b, occ + at, sizeof b);
        std::memcpy(&c, cur + at, sizeof c);
        const F r = takeProduct > 0.f ? a : (takeOcc > 0.f ? b : c);
        std::memcpy(dst + at, &r, sizeof r);
    }
}

// dst = lanes where `relevant`: (valid ? product : occ), elsewhere cur.
// dst may alias cur.
HAZE_SIMD_CLONES void selectLanes(int n, const std::uint8_t* relevant, const std::uint8_t* valid, const float* product,
                                  const float* occ, const float* cur, float* dst) {
    if (sixteenLanesInOneVector()) {
        selectLanesOf<VecF16>(n, relevant, valid, product, occ, cur, dst, 0);
    } else {
        selectLanesOf<VecF8>(n, relevant, valid, product, occ, cur, dst, 0);
        selectLanesOf<VecF8>(n, relevant, valid, product, occ, cur, dst, 8);
    }
}

// dst = lanes where `relevant`: (valid ? cur ⊗ occ : occ), elsewhere cur;
// then valid |= relevant. dst may alias cur; tmp is scratch.
void multiplyLanes(const sh::ProductPlan& plan, int n, const float* cur, const float* occ, const std::uint8_t* relevant,
                   std::uint8_t* valid, float* tmp, float* dst) {
    bool anyProduct = false;
    for (int p = 0; p < kLanes; ++p) anyProduct |= relevant[p] && valid[p];
    if (anyProduct) plan.productLanes(cur, occ, tmp, kLanes);
    selectLanes(n, relevant, valid, tmp, occ, cur, dst);
    for (int p = 0; p < kLanes; ++p) valid[p] = valid[p] | relevant[p];
}

// Whether `occluder` may block some ray from x toward `light`: false when
// its bounds are separated from the convex hull of x and the light's bounds
// along an axis, when the cones of directions from x toward the two bounding
// spheres do not overlap (angle between the axes > α + β), or when the
// occluder lies wholly beyond the light's far side. Conservative: true
// whenever x lies inside either sphere.
bool mayLieBetween(const Vec3& x, const ObjectAssets& light, const ObjectAssets& occluder) {
    for (int k = 0; k < 3; ++k)
        if (std::max(x[k], light.boxMax[k]) < occluder.boxMin[k] || std::min(x[k], light.boxMin[k]) > occluder.boxMax[k])
            return false;
    const Vec3 toLight = light.sphereCentre - x, toOccluder = occluder.sphereCentre - x;
    const double dl2 = dot(toLight, toLight), do2 = dot(toOccluder, toOccluder);
    const double rl = light.sphereRadius, ro = occluder.sphereRadius;
    if (dl2 <= rl * rl || do2 <= ro * ro) return true;
    const double dl = std::sqrt(dl2), dOcc = std::sqrt(do2);
    if (dOcc - ro > dl + rl) return false;
    const double sinA = rl / dl, sinB = ro / dOcc;
    const double cosA = std::sqrt(1 - sinA * sinA), cosB = std::sqrt(1 - sinB * sinB);
    const double cosAB = cosA * cosB - sinA * sinB; // cos(α + β)
    if (cosAB <= -1 + 1e-12) return true;           // α + β ≥ π: the cones overlap
    const double cosTheta = dot(toLight, toOccluder) / (dl * dOcc);
    // A small slack keeps rounding on the conservative side.
    return cosTheta >= cosAB - 1e-9;
}

// Lanes [first, first + width of F) of shadeLanes.
template <class F>
HAZE_INLINE void shadeLanesOf(const float* srf, int channels, int n, const float* product, const float* kernel,
                              const std::uint8_t* valid, bool anyValid, float* sums, int first) {
    F mask = splat<F>(0.f);
    if (anyValid)
        for (int p = 0; p < kWidth<F>; ++p) mask[p] = valid[first + p] ? 1.f : 0.f;
    for (int ch = 0; ch < channels; ++ch) {
        F sum = splat<F>(0.f);
        const float* sc = srf + std::size_t(ch) * std::size_t(n) * kLanes;
        for (int k = 0; k < n; ++k) {
            const std::size_t at = std::size_t(k) * kLanes + std::size_t(first);
            F sv, pv, kv;
            std::memcpy(&sv, sc + at, sizeof sv);
            std::memcpy(&kv, kernel + at, sizeof kv);
            if (anyValid) {
                std::memcpy(&pv, product + at, sizeof pv);
                kv = mask > 0.f ? pv : kv;
            }
            sum += sv * kv;
        }
        std::memcpy(sums + std::size_t(ch) * kLanes + std::size_t(first), &sum, sizeof sum);
    }
}

// sums[c][p] = Σ_k S[c][k][p] · (valid[p] ? product[k][p] : kernel[k][p]):
// the last step of the triple product for `channels` channels.
HAZE_SIMD_CLONES void shadeLanes(const float* srf, int channels, int n, const float* product, const float* kernel,
                                 const std::uint8_t* valid, bool anyValid, float* sums) {
    if (sixteenLanesInOneVector()) {
        shadeLanesOf<VecF16>(srf, channels, n, product, kernel, valid, anyValid, sums, 0);
    } else {
        shadeLanesOf<VecF8>(srf, channels, n, product, kernel, valid, anyValid, sums, 0);
        shadeLanesOf<VecF8>(srf, channels, n, product, kernel, valid, anyValid, sums, 8);
    }
}

} // namespace

struct FieldSet::Impl {
    int order = 0;
    std::vector<ObjectAssets> objects; // one per scene object, scene order
    std::vector<int> lights;           // indices into objects, scene order
    std::vector<int> nonLights;
    int maxStride = 0;
};

// Points go through integrateMany() 16 at a time ("lanes"); every per-lane
// array is structure-of-arrays, element n of lane p at [n·16 + p].

struct FieldSet::Scratch::Data {
    std::vector<float> occlusion;  // objects × N × lanes: interpolated OOFs (render frame)
    std::vector<std::uint8_t> relevant;      // objects × lanes: the OOF is not ≡ 1 there
    std::vector<std::uint8_t> anyRelevant;   // objects
    std::vector<std::uint8_t> lightActive;   // objects: the SRF reaches some lane
    std::vector<std::uint8_t> inSupport;     // objects × lanes: that light's SRF may be non-zero at the lane
    std::vector<LaneCoordinates> srfCoordinates; // objects: the lanes' corners in that light's SRF
    std::vector<float> srf;        // 3 × N × lanes
    std::vector<float> kernel;     // N × lanes
    std::vector<float> prodA, prodB, prodC, chainA, chainB; // N × lanes each
    // The lights' OOF chains (integrateMany): the lights in them, prefix and
    // suffix products (pointers into the buffers or to an OOF) and their lanes.
    std::vector<int> chainLights;
    std::vector<const float*> prefix, suffix;
    std::vector<float> prefixBuffer, suffixBuffer; // (lights + 2) × N × lanes
    std::vector<std::uint8_t> prefixValid, suffixValid; // (lights + 2) × lanes
    std::vector<float> tmp, tmp2;  // maxStride: scalar evaluate() and rotation
    std::vector<float> aos;        // lanes × maxStride: interpolated samples before the transpose
};

FieldSet::FieldSet(std::unique_ptr<Impl> impl) : mImpl(std::move(impl)) {}
FieldSet::FieldSet(FieldSet&&) noexcept = default;
FieldSet& FieldSet::operator=(FieldSet&&) noexcept = default;
FieldSet::~FieldSet() = default;

int FieldSet::order() const { return mImpl->order; }
int FieldSet::lightCount() const { return int(mImpl->lights.size()); }

std::vector<FieldSet::Support> FieldSet::lightSupports() const {
    std::vector<Support> out;
    for (int l : mImpl->lights) {
        const Asset& a = *mImpl->objects[std::size_t(l)].srf;
        out.push_back({a.centreRender, a.field.layout.rMax});
    }
    return out;
}

FieldSet FieldSet::load(const scene::Scene& scene, const std::string& dir, const Options& options) {
    std::vector<NamedField> fields;
    // The budget is checked from the metadata alone, before any coefficient is read.
    std::uint64_t needBytes = 0;
    for (const scene::Object& object : scene.objects)
        for (FieldKind kind : {FieldKind::SourceRadiance, FieldKind::ObjectOcclusion}) {
            const std::string path = assetPath(dir, object.name, kind);
            std::error_code ec;
            if (!std::filesystem::is_regular_file(path, ec)) continue; // reported below
            const FieldFileInfo info = readFieldInfo(path);
            needBytes += std::uint64_t(info.header.layout.sampleCount()) * std::uint64_t(info.header.sampleStride()) * 4;
        }
    std::uint64_t budget = options.maxMemoryBytes;
    if (budget == 0) {
        const long pages = ::sysconf(_SC_PHYS_PAGES), pageSize = ::sysconf(_SC_PAGE_SIZE);
        budget = pages > 0 && pageSize > 0 ? std::uint64_t(pages) * std::uint64_t(pageSize) / 2 : std::uint64_t(4) << 30;
    }
    if (needBytes > budget) {
        char text[200];
        std::snprintf(text, sizeof text,
                      ": the assets need %.2f GiB of coefficients in memory, above the memory budget of %.2f GiB "
                      "(--max-memory)",
                      needBytes / 1073741824.0, budget / 1073741824.0);
        throw Error(dir + text);
    }
    for (const scene::Object& object : scene.objects) {
        std::vector<FieldKind> kinds{FieldKind::ObjectOcclusion};
        if (object.isLight(scene.materials)) kinds.insert(kinds.begin(), FieldKind::SourceRadiance);
        for (FieldKind kind : kinds) {
            const std::string path = assetPath(dir, object.name, kind);
            std::error_code ec;
            if (!std::filesystem::is_regular_file(path, ec))
                throw Error(path + ": missing asset for " +
                            (kind == FieldKind::SourceRadiance ? "light \"" : "object \"") + object.name +
                            "\" (" + (kind == FieldKind::SourceRadiance ? "every light needs an SRF"
                                                                         : "every object needs an OOF") +
                            "; bake it with haze-bake)");
            fields.push_back({path, readField(path)});
        }
    }
    return fromFields(scene, std::move(fields), options, dir);
}

FieldSet FieldSet::fromFields(const scene::Scene& scene, std::vector<NamedField> fields, const Options& options,
                              const std::string& dir) {
    auto impl = std::make_unique<Impl>();
    std::map<std::string, int> byName;
    impl->objects.resize(scene.objects.size());
    for (std::size_t o = 0; o < scene.objects.size(); ++o) {
        ObjectAssets& slot = impl->objects[o];
        slot.object = int(o);
        slot.name = scene.objects[o].name;
        byName[scene.objects[o].name] = int(o);
        const double inf = std::numeric_limits<double>::infinity();
        slot.boxMin = Vec3(inf, inf, inf);
        slot.boxMax = Vec3(-inf, -inf, -inf);
        for (const Vec3& v : scene::worldPositions(scene.objects[o]))
            for (int k = 0; k < 3; ++k) {
                slot.boxMin[k] = std::min(slot.boxMin[k], v[k]);
                slot.boxMax[k] = std::max(slot.boxMax[k], v[k]);
            }
        // A margin for float rounding of the points the renderer passes in.
        double largestMargin = 0;
        for (int k = 0; k < 3; ++k) {
            const double margin = 1e-5 * (1 + std::abs(slot.boxMin[k]) + std::abs(slot.boxMax[k]));
            slot.boxMin[k] -= margin;
            slot.boxMax[k] += margin;
            largestMargin = std::max(largestMargin, margin);
        }
        slot.sphereCentre = (slot.boxMin + slot.boxMax) * 0.5;
        for (const Vec3& v : scene::worldPositions(scene.objects[o]))
            slot.sphereRadius = std::max(slot.sphereRadius, length(v - slot.sphereCentre));
        slot.sphereRadius = slot.sphereRadius * (1 + 1e-6) + largestMargin;
    }
    auto warn = [&](const std::string& m) {
        if (options.log) options.log(m);
    };

    std::string firstPath;
    for (NamedField& nf : fields) {
        std::string name;
        FieldKind kind = nf.field.kind;
        if (!parseAssetFileName(nf.path, name, kind)) name = nf.field.metadata.nodeName;
        if (nf.field.kind != kind)
            throw Error(nf.path + ": wrong kind: expected " + describe(kind) + " for object \"" + name +
                        "\", the file holds " + describe(nf.field.kind));
        auto it = byName.find(name);
        if (it == byName.end()) {
            warn(nf.path + ": no object named \"" + name + "\" in the scene; asset ignored");
            continue;
        }
        const scene::Object& object = scene.objects[std::size_t(it->second)];
        ObjectAssets& slot = impl->objects[std::size_t(it->second)];
        const bool light = object.isLight(scene.materials);
        if (kind == FieldKind::SourceRadiance && !light) {
            warn(nf.path + ": object \"" + name + "\" is not emissive in the scene; its SRF is ignored");
            continue;
        }
        if (!nf.field.metadata.nodeName.empty() && nf.field.metadata.nodeName != name)
            throw Error(nf.path + ": the asset was baked for object \"" + nf.field.metadata.nodeName +
                        "\", not \"" + name + "\"");
        if (const std::vector<ValidationIssue> issues = validate(nf.field); !issues.empty())
            throw Error(nf.path + ": invalid field: " + issues.front().where + ": " + issues.front().message);
        const std::string hash = scene::meshHash(object, scene.materials);
        if (nf.field.metadata.sourceMeshHash != hash)
            throw Error(nf.path + ": stale asset for object \"" + name + "\": mesh changed since the bake (hash " +
                        (nf.field.metadata.sourceMeshHash.empty() ? std::string("<none>")
                                                                  : nf.field.metadata.sourceMeshHash) +
                        " != " + hash + "); rebake it");
        if (impl->order == 0) {
            impl->order = nf.field.shOrder;
            firstPath = nf.path;
        } else if (nf.field.shOrder != impl->order) {
            throw Error(nf.path + ": SH order L = " + std::to_string(nf.field.shOrder) + " differs from " + firstPath +
                        " (L = " + std::to_string(impl->order) + "); bake every asset with one order");
        }
        if (kind == FieldKind::SourceRadiance) {
            const double baked = nf.field.metadata.sigmaT, wanted = options.sigmaT;
            if (std::abs(baked - wanted) > 1e-6 * std::max(std::abs(wanted), 1e-6)) {
                const std::string message = nf.path + ": light \"" + name + "\" was baked with sigma_t = " +
                                            formatNumber(baked) + " 1/m but the render uses sigma_t = " +
                                            formatNumber(wanted) + " 1/m";
                if (!options.allowSigmaMismatch)
                    throw Error(message + "; rebake it or pass --allow-sigma-mismatch");
                warn(message + " (allowed: the attenuation inside the SRF is wrong)");
            }
        }
        std::unique_ptr<Asset>& target = kind == FieldKind::SourceRadiance ? slot.srf : slot.oof;
        if (target) throw Error(nf.path + ": duplicate asset for object \"" + name + "\" (also " + target->path + ")");
        target = std::make_unique<Asset>();
        target->path = nf.path;
        target->field = std::move(nf.field);
        computeMotion(*target, object);
        impl->maxStride = std::max(impl->maxStride, target->field.sampleStride());
    }

    for (std::size_t o = 0; o < scene.objects.size(); ++o) {
        const scene::Object& object = scene.objects[o];
        ObjectAssets& slot = impl->objects[o];
        const bool light = object.isLight(scene.materials);
        if (light && !slot.srf)
            throw Error(assetPath(dir, object.name, FieldKind::SourceRadiance) + ": missing asset for light \"" +
                        object.name + "\" (every light needs an SRF; bake it with haze-bake)");
        if (!slot.oof)
            throw Error(assetPath(dir, object.name, FieldKind::ObjectOcclusion) + ": missing asset for object \"" +
                        object.name + "\" (every object needs an OOF; bake it with haze-bake)");
        (light ? impl->lights : impl->nonLights).push_back(int(o));
    }
    if (impl->order == 0) impl->order = 1;
    return FieldSet(std::move(impl));
}

FieldSet::Scratch::Scratch(const FieldSet& set) : mData(std::make_unique<Data>()) {
    const std::size_t n = std::size_t(set.coefficientCount()), objects = set.mImpl->objects.size();
    const std::size_t stride = std::max<std::size_t>(std::size_t(set.mImpl->maxStride), 3 * n);
    mData->occlusion.assign(objects * n * kLanes, 0.f);
    mData->relevant.assign(objects * kLanes, 0);
    mData->anyRelevant.assign(objects, 0);
    mData->lightActive.assign(objects, 0);
    mData->inSupport.assign(objects * kLanes, 0);
    mData->srfCoordinates.resize(objects);
    mData->srf.assign(3 * n * kLanes, 0.f);
    mData->kernel.assign(n * kLanes, 0.f);
    mData->prodA.assign(n * kLanes, 0.f);
    mData->prodB.assign(n * kLanes, 0.f);
    mData->prodC.assign(n * kLanes, 0.f);
    mData->chainA.assign(n * kLanes, 0.f);
    mData->chainB.assign(n * kLanes, 0.f);
    const std::size_t lights = set.mImpl->lights.size();
    mData->chainLights.assign(lights, -1);
    mData->prefix.assign(lights + 2, nullptr);
    mData->suffix.assign(lights + 2, nullptr);
    mData->prefixBuffer.assign((lights + 2) * n * kLanes, 0.f);
    mData->suffixBuffer.assign((lights + 2) * n * kLanes, 0.f);
    mData->prefixValid.assign((lights + 2) * kLanes, 0);
    mData->suffixValid.assign((lights + 2) * kLanes, 0);
    mData->tmp.assign(stride, 0.f);
    mData->tmp2.assign(stride, 0.f);
    mData->aos.assign(stride * kLanes, 0.f);
}
FieldSet::Scratch::~Scratch() = default;
FieldSet::Scratch::Scratch(Scratch&&) noexcept = default;
FieldSet::Scratch& FieldSet::Scratch::operator=(Scratch&&) noexcept = default;

Vec3 FieldSet::integrate(const Vec3& x, const float* kernel, int excludeObject, Scratch& scratch) const {
    Vec3 out;
    integrateMany(&x, 1, kernel, 0, excludeObject, scratch, &out);
    return out;
}

namespace {

LayoutConstants layoutConstants(const Asset& a) {
    const ShellLayout& g = a.field.layout;
    return {a.rMin2, a.rMaxF2, a.shellScale, a.logRMin, a.thetaScale, a.phiScale,
            g.nShells, g.nTheta, g.nPhi, a.monochrome ? a.field.coefficientCount() : a.field.sampleStride()};
}

// Interpolates asset `a` at the lanes (render-frame points X, Y, Z) into
// soa (stride × lanes, channel-major like the field: [(c·N + n)·16 + p];
// one channel for a monochrome SRF),
// rotated into the render frame. Lanes beyond rMax: an SRF is 0 there
// (inside = 0); an OOF follows its far-field model (Field::evaluate) when it
// has one, else it is ≡ 1 there and `inside` says so.
void coordinatesOfLanes(const Asset& a, const double* X, const double* Y, const double* Z, int lanes,
                        LaneCoordinates& c) {
    float dx[kLanes], dy[kLanes], dz[kLanes];
    for (int p = 0; p < kLanes; ++p) {
        const int q = p < lanes ? p : 0;
        Vec3 v(X[q], Y[q], Z[q]);
        if (a.moved) v = a.bakeFromRender.applyPoint(v);
        dx[p] = float(v.x - a.centre.x), dy[p] = float(v.y - a.centre.y), dz[p] = float(v.z - a.centre.z);
    }
    laneCoordinates(layoutConstants(a), dx, dy, dz, c);
}

// Whether the lane's 8 corners are all zero samples of an SRF (then its value is exactly 0).
bool cornersAllZero(const Asset& a, const LaneCoordinates& c, int p) {
    const std::int32_t stride = a.monochrome ? a.field.coefficientCount() : a.field.sampleStride();
    for (int k = 0; k < 8; ++k)
        if (!a.zeroSample[std::size_t(c.offset[k][p] / stride)]) return false;
    return true;
}

// Lanes where `wanted` is 0 (when given) are skipped: zero, and `inside` 0.
// `coordinates` are the lanes' corners when the caller computed them already.
void interpolateLanes(const Asset& a, const double* X, const double* Y, const double* Z, int lanes,
                      const std::uint8_t* wanted, const LaneCoordinates* coordinates, float* aos, float* tmp,
                      float* tmp2, std::uint8_t* inside, float* soa) {
    const int n = a.field.coefficientCount();
    const int stride = a.monochrome ? n : a.field.sampleStride();
    LaneCoordinates computed;
    if (!coordinates) coordinatesOfLanes(a, X, Y, Z, lanes, computed);
    const LaneCoordinates& c = coordinates ? *coordinates : computed;
    const float* data = a.monochrome ? a.scalar.data() : a.field.coefficients.data();
    const bool oof = a.field.kind == FieldKind::ObjectOcclusion;
    std::uint8_t blend[kLanes];
    for (int p = 0; p < lanes; ++p) blend[p] = (!wanted || wanted[p]) && c.inside[p];
    blendLanes(data, c, blend, lanes, stride, aos);
    for (int p = 0; p < lanes; ++p) {
        float* row = aos + std::size_t(p) * std::size_t(stride);
        inside[p] = c.inside[p];
        if (wanted && !wanted[p]) {
            std::fill(row, row + stride, 0.f);
            inside[p] = 0;
            continue;
        }
        if (c.inside[p]) {
            // blended above
        } else if (oof && a.alwaysEvaluate) {
            a.field.evaluate(a.toField(Vec3(X[p], Y[p], Z[p])), row);
            inside[p] = 1;
        } else {
            std::fill(row, row + stride, 0.f);
            if (oof) row[0] = kSqrt4PiF;
            continue;
        }
        if (a.moved)
            for (int ch = 0; ch < stride / n; ++ch) {
                std::copy(row + ch * n, row + (ch + 1) * n, tmp);
                a.rotation->apply(tmp, tmp2);
                std::copy(tmp2, tmp2 + n, row + ch * n);
            }
    }
    static_assert(kLanes == 16);
    if (stride % 16 == 0) {
        std::fill(aos + std::size_t(lanes) * std::size_t(stride), aos + std::size_t(kLanes) * std::size_t(stride), 0.f);
        for (int e = 0; e < stride; e += 16) {
            const float* rows[16];
            for (int p = 0; p < 16; ++p) rows[p] = aos + std::size_t(p) * std::size_t(stride) + std::size_t(e);
            transpose16(rows, soa + std::size_t(e) * kLanes);
        }
    } else {
        for (int e = 0; e < stride; ++e) {
            float* dst = soa + std::size_t(e) * kLanes;
            for (int p = 0; p < lanes; ++p) dst[p] = aos[std::size_t(p) * std::size_t(stride) + std::size_t(e)];
            for (int p = lanes; p < kLanes; ++p) dst[p] = 0.f;
        }
    }
    for (int p = lanes; p < kLanes; ++p) inside[p] = 0;
}

} // namespace

void FieldSet::integrateMany(const Vec3* points, int count, const float* kernels, int kernelStride, int excludeObject,
                             Scratch& scratch, Vec3* out, const int* kernelOf) const {
    const Impl& impl = *mImpl;
    Scratch::Data& s = *scratch.mData;
    const int n = impl.order * impl.order;
    const std::size_t block = std::size_t(n) * kLanes;
    const sh::ProductPlan& plan = sh::productPlan(impl.order);
    const std::size_t objectCount = impl.objects.size();

    for (int first = 0; first < count; first += kLanes) {
        const int lanes = std::min(kLanes, count - first);
        double X[kLanes], Y[kLanes], Z[kLanes];
        for (int p = 0; p < lanes; ++p) X[p] = points[first + p].x, Y[p] = points[first + p].y, Z[p] = points[first + p].z;

        // Lights whose SRF reaches some lane; nothing else matters where none does.
        int activeLights = 0;
        std::uint8_t* lightActive = s.lightActive.data();
        for (int l : impl.lights) {
            lightActive[l] = 0;
            std::uint8_t* support = s.inSupport.data() + std::size_t(l) * kLanes;
            std::fill(support, support + kLanes, std::uint8_t(0));
            if (l == excludeObject) continue;
            const Asset& a = *impl.objects[std::size_t(l)].srf;
            LaneCoordinates& c = s.srfCoordinates[std::size_t(l)];
            coordinatesOfLanes(a, X, Y, Z, lanes, c);
            for (int p = 0; p < lanes; ++p) {
                const Vec3 d = a.toField(Vec3(X[p], Y[p], Z[p])) - a.centre;
                support[p] = dot(d, d) <= a.rMax2 && !(c.inside[p] && cornersAllZero(a, c, p));
                lightActive[l] |= support[p];
            }
            activeLights += lightActive[l];
        }
        if (activeLights == 0) {
            for (int p = 0; p < lanes; ++p) out[first + p] = Vec3();
            continue;
        }

        // Interpolated OOFs that some active light sees. An object that
        // cannot lie between x and a light (its bounds are separated from the
        // convex hull of x and the light's bounds along an axis) has
        // O(x, ω) = 1 wherever that light's S(x, ω) ≠ 0, so the exact product
        // is S itself and the OOF is skipped at x: that costs nothing,
        // removes the SH ringing of a product with ≈ 1, and drops what the
        // plain product of paper eq. (4) would wrongly include, an object
        // behind the light along ω.
        for (std::size_t o = 0; o < objectCount; ++o) {
            s.anyRelevant[o] = 0;
            if (int(o) == excludeObject) continue;
            const bool isLight = impl.objects[o].srf != nullptr;
            if (isLight && activeLights - lightActive[o] == 0) continue; // only its own light would see it
            const ObjectAssets& occluder = impl.objects[o];
            std::uint8_t between[kLanes] = {};
            bool anyBetween = false;
            for (int l : impl.lights) {
                if (!lightActive[l] || l == int(o)) continue;
                const ObjectAssets& light = impl.objects[std::size_t(l)];
                const std::uint8_t* support = s.inSupport.data() + std::size_t(l) * kLanes;
                for (int p = 0; p < lanes; ++p) {
                    if (!support[p] || between[p]) continue;
                    between[p] = mayLieBetween(Vec3(X[p], Y[p], Z[p]), light, occluder);
                    anyBetween |= between[p] != 0;
                }
            }
            if (!anyBetween) continue;
            std::uint8_t* relevant = s.relevant.data() + o * kLanes;
            interpolateLanes(*occluder.oof, X, Y, Z, lanes, between, nullptr, s.aos.data(), s.tmp.data(),
                             s.tmp2.data(), relevant, s.occlusion.data() + o * block);
            for (int p = 0; p < lanes; ++p) {
                relevant[p] &= between[p];
                s.anyRelevant[o] |= relevant[p];
            }
        }

        // The kernel, structure-of-arrays (once per call when it is shared).
        auto kernelRow = [&](int point) {
            return kernels + std::size_t(kernelOf ? kernelOf[point] : point) * std::size_t(kernelStride);
        };
        if (kernelStride != 0 && lanes == kLanes && n % 16 == 0) {
            for (int e = 0; e < n; e += 16) {
                const float* rows[16];
                for (int p = 0; p < 16; ++p) rows[p] = kernelRow(first + p) + e;
                transpose16(rows, s.kernel.data() + std::size_t(e) * kLanes);
            }
        } else if (kernelStride != 0) {
            for (int k = 0; k < n; ++k)
                for (int p = 0; p < kLanes; ++p)
                    s.kernel[std::size_t(k) * kLanes + std::size_t(p)] = p < lanes ? kernelRow(first + p)[k] : 0.f;
        } else if (first == 0) {
            const float* kernelBase = kernels + (kernelStride ? std::size_t(first) * std::size_t(kernelStride) : 0);
            for (int k = 0; k < n; ++k)
                for (int p = 0; p < kLanes; ++p)
                    s.kernel[std::size_t(k) * kLanes + std::size_t(p)] =
                        p < lanes || kernelStride == 0 ? kernelBase[std::size_t(p < lanes ? p : 0) * std::size_t(kernelStride) + std::size_t(k)]
                                                       : 0.f;
        }

        // Multiplies the OOF of object o into `product` (truncated after each
        // factor). The first factor is used in place: lanes where it is not
        // relevant are not `valid` and never read. Products alternate between
        // bufferA and bufferB.
        auto multiplyFactor = [&](const float*& product, std::uint8_t* valid, int o, float* bufferA, float* bufferB) {
            const float* factor = s.occlusion.data() + std::size_t(o) * block;
            const std::uint8_t* relevant = s.relevant.data() + std::size_t(o) * kLanes;
            if (!product) {
                product = factor;
                std::copy(relevant, relevant + kLanes, valid);
                return;
            }
            float* next = product == bufferA ? bufferB : bufferA;
            multiplyLanes(plan, n, product, factor, relevant, valid, s.prodC.data(), next);
            product = next;
        };

        // Product of the relevant non-light OOFs.
        std::uint8_t baseValid[kLanes] = {};
        const float* base = nullptr;
        for (int o : impl.nonLights)
            if (s.anyRelevant[std::size_t(o)]) multiplyFactor(base, baseValid, o, s.prodA.data(), s.prodB.data());

        // The lights' OOFs some lane needs, in scene order r_1 … r_m. Light r_t
        // sees every other light's OOF: P_{t−1} ⊗ Q_{t+1}, with prefix products
        // P_t = base ⊗ O_{r_1} ⊗ … ⊗ O_{r_t} and suffix products Q_t = O_{r_t} ⊗
        // (… ⊗ O_{r_m}): O(m) products instead of O(m²) (a light whose OOF no
        // lane needs sees P_m). Each carries the lanes where it is not ≡ 1.
        int m = 0;
        for (int o : impl.lights)
            if (s.anyRelevant[std::size_t(o)]) s.chainLights[std::size_t(m++)] = o;
        const float** prefix = s.prefix.data();
        const float** suffix = s.suffix.data();
        std::uint8_t* prefixValid = s.prefixValid.data();
        std::uint8_t* suffixValid = s.suffixValid.data();
        // Like multiplyFactor, into buffer `into` (kept: later lights read it).
        auto multiplyInto = [&](const float* product, const std::uint8_t* productValid, const float* factor,
                                const std::uint8_t* factorValid, float* into, std::uint8_t* valid) -> const float* {
            std::copy(productValid, productValid + kLanes, valid);
            if (!product) {
                std::copy(factorValid, factorValid + kLanes, valid);
                return factor;
            }
            if (!factor) return product;
            multiplyLanes(plan, n, product, factor, factorValid, valid, s.prodC.data(), into);
            return into;
        };
        prefix[0] = base;
        std::copy(baseValid, baseValid + kLanes, prefixValid);
        suffix[m + 1] = nullptr;
        std::fill(suffixValid + std::size_t(m + 1) * kLanes, suffixValid + std::size_t(m + 2) * kLanes, std::uint8_t(0));
        int prefixDone = 0, suffixDone = m + 1; // P_0 … P_prefixDone and Q_suffixDone … Q_{m+1} exist
        auto prefixUpTo = [&](int t) {
            for (; prefixDone < t; ++prefixDone) {
                const int o = s.chainLights[std::size_t(prefixDone)];
                prefix[prefixDone + 1] = multiplyInto(
                    prefix[prefixDone], prefixValid + std::size_t(prefixDone) * kLanes,
                    s.occlusion.data() + std::size_t(o) * block, s.relevant.data() + std::size_t(o) * kLanes,
                    s.prefixBuffer.data() + std::size_t(prefixDone + 1) * block, prefixValid + std::size_t(prefixDone + 1) * kLanes);
            }
        };
        auto suffixDownTo = [&](int t) {
            for (; suffixDone > t; --suffixDone) {
                const int o = s.chainLights[std::size_t(suffixDone - 2)];
                suffix[suffixDone - 1] = multiplyInto(
                    suffix[suffixDone], suffixValid + std::size_t(suffixDone) * kLanes,
                    s.occlusion.data() + std::size_t(o) * block, s.relevant.data() + std::size_t(o) * kLanes,
                    s.suffixBuffer.data() + std::size_t(suffixDone - 1) * block, suffixValid + std::size_t(suffixDone - 1) * kLanes);
            }
        };

        double result[3][kLanes] = {};
        for (int l : impl.lights) {
            if (!lightActive[l]) continue;
            const Asset& a = *impl.objects[std::size_t(l)].srf;
            std::uint8_t srfInside[kLanes];
            interpolateLanes(a, X, Y, Z, lanes, s.inSupport.data() + std::size_t(l) * kLanes,
                             &s.srfCoordinates[std::size_t(l)], s.aos.data(), s.tmp.data(), s.tmp2.data(), srfInside,
                             s.srf.data());
            // Occlusion seen by this light: the base product times the other
            // lights' OOFs (never its own: its self-occlusion is in its SRF).
            std::uint8_t valid[kLanes];
            const float* occlusion = nullptr;
            const int t = int(std::find(s.chainLights.begin(), s.chainLights.begin() + m, l) - s.chainLights.begin()) + 1;
            if (t > m) { // its OOF is in no chain
                prefixUpTo(m);
                occlusion = prefix[m];
                std::copy(prefixValid + std::size_t(m) * kLanes, prefixValid + std::size_t(m + 1) * kLanes, valid);
            } else {
                prefixUpTo(t - 1);
                suffixDownTo(t + 1);
                occlusion = multiplyInto(prefix[t - 1], prefixValid + std::size_t(t - 1) * kLanes, suffix[t + 1],
                                         suffixValid + std::size_t(t + 1) * kLanes, s.chainA.data(), valid);
            }
            // Triple product Σ Γ_ijk S_i O_j k_k = S · (O·k)_N, exact because S
            // is band-limited to N (Zhou et al. 2005); k alone where no OOF applies.
            bool anyValid = false;
            for (int p = 0; p < kLanes; ++p) anyValid |= valid[p] != 0;
            if (anyValid) plan.productLanes(occlusion, s.kernel.data(), s.prodC.data(), kLanes);
            const int channels = a.monochrome ? 1 : 3;
            float sums[3 * kLanes];
            shadeLanes(s.srf.data(), channels, n, s.prodC.data(), s.kernel.data(), valid, anyValid, sums);
            for (int ch = 0; ch < 3; ++ch) {
                const float* sum = sums + (a.monochrome ? 0 : ch) * kLanes;
                const double scale = a.monochrome ? double(a.colour[ch]) : 1.0;
                for (int p = 0; p < lanes; ++p)
                    if (srfInside[p]) result[ch][p] += double(sum[p]) * scale;
            }
        }
        for (int p = 0; p < lanes; ++p) out[first + p] = Vec3(result[0][p], result[1][p], result[2][p]);
    }
}

void FieldSet::phaseCoefficients(const Vec3& v, double g, float* out) const {
    const int order = mImpl->order;
    float y[sh::kMaxOrder * sh::kMaxOrder];
    sh::evaluateBasis(order, float(v.x), float(v.y), float(v.z), y);
    float gl = 1;
    for (int l = 0; l < order; ++l) {
        for (int m = -l; m <= l; ++m) out[sh::index(l, m)] = gl * y[sh::index(l, m)];
        gl *= float(g);
    }
}

void FieldSet::cosineCoefficients(const Vec3& normal, float* out) const {
    const int order = mImpl->order;
    static thread_local int cachedOrder = 0;
    static thread_local sh::ZonalKernel kernel;
    if (cachedOrder != order) {
        kernel = sh::clampedCosineKernel(order);
        cachedOrder = order;
    }
    double c[sh::kMaxOrder * sh::kMaxOrder];
    sh::kernelCoefficients(order, kernel, normal, c);
    for (int i = 0; i < order * order; ++i) out[i] = float(c[i]);
}

Vec3 FieldSet::inScattering(const Vec3& x, const Vec3& viewDirection, const Medium& medium) const {
    Scratch scratch(*this);
    float rho[sh::kMaxOrder * sh::kMaxOrder];
    phaseCoefficients(viewDirection, medium.g, rho);
    const Vec3 r = integrate(x, rho, -1, scratch);
    return Vec3(std::max(0.0, r.x), std::max(0.0, r.y), std::max(0.0, r.z)) * medium.sigmaS;
}

Vec3 FieldSet::irradiance(const Vec3& x, const Vec3& normal, int excludeObject) const {
    Scratch scratch(*this);
    float k[sh::kMaxOrder * sh::kMaxOrder];
    cosineCoefficients(normal, k);
    const Vec3 r = integrate(x, k, excludeObject, scratch);
    return Vec3(std::max(0.0, r.x), std::max(0.0, r.y), std::max(0.0, r.z));
}

} // namespace haze::view
