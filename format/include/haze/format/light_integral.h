#pragma once
/// \file light_integral.h
/// Exact integrals of the Henyey–Greenstein phase (the "lobe") and of the
/// clamped cosine over a light proxy seen from a point: the unoccluded
/// in-scatter U = ∫ S p_g dω of a light of uniform radiance, and Lambert's
/// polygon irradiance. Pure math: no I/O, no dependency beyond the standard
/// library.
///
/// Conventions. ω points from the point x toward where light comes from; v is
/// the unit view direction from the camera toward x; μ = ω·v;
///
///     p_g(μ) = (1 − g²) / (4π (1 + g² − 2gμ)^{3/2}),     ∫ p_g dω = 1,
///
/// g > 0 forward (looking toward the light sees the bright lobe).
///
/// ## The lobe integral as a contour integral (the "edge form")
///
/// p_g is zonal about v. In polar coordinates about v (μ = cos θ, azimuth φ)
/// dω = dφ ∧ dμ, so with the potential G(μ) = ∫_μ^1 p_g(t) dt,
/// p_g dω = d(G dφ), and Stokes turns the integral over a region P of the
/// unit sphere into one over its boundary. dφ is singular at ±v; G(1) = 0
/// makes G dφ regular at +v, and G(−1) = 1/(2π) leaves a pole of residue 1 at
/// −v: ∫_P p_g dω = ∮_∂P G dφ + [−v ∈ P]. Splitting off the isotropic part,
/// G = (1 − μ)/(4π) + H, the first term gives exactly Ω_P/(4π) (Ω_P the solid
/// angle) *including* the pole term, and H vanishes at both poles, so H dφ is
/// smooth everywhere and needs no correction:
///
///     I_g(P, v) = ∫_P p_g(ω·v) dω = Ω_P/(4π) + Σ_edges ∫_edge H(μ) dφ.      (lobe edge form)
///
/// The pole correction of the plain potential G is thus carried by the solid
/// angle, computed exactly from the vertices (Van Oosterom–Strackee), and no
/// point-in-polygon test is needed. On the great-circle arc a → b (unit
/// vectors, shorter arc) with unit normal n̂ = a×b/|a×b| write
///
///     c = n̂·v  (the sine of the great circle's elevation above v's equator:
///              v is at angular distance asin|c| from the circle),
///     s = √(1 − c²),
///     ω(t) = cos t·u₁ + sin t·u₂,  u₁ = (v − c n̂)/s (the circle's point nearest v),
///                                   u₂ = n̂ × u₁,
///
/// so that μ(t) = s·cos t and dφ = v·(ω × ω') dt/(1 − μ²) = c dt/(1 − μ²). With
/// the **edge kernel** w_g(μ) = H(μ)/(1 − μ²), which has the closed,
/// cancellation-free form
///
///     w_g(μ) = g (r + 2) / (2π r ((1 + r)² − g²)),   r = √(1 + g² − 2gμ),   (edge kernel)
///
/// (w_0 ≡ 0), each edge contributes c·[J_g(c, t_b) − J_g(c, t_a)] with the
/// **edge primitive**
///
///     J_g(c, t) = ∫_0^t w_g(√(1 − c²) cos τ) dτ,                           (edge primitive)
///
/// even in c, odd in t, J(c, t + 2π) = J(c, t) + 2 J(c, π). The end angles need
/// no frame: t_a = atan2(v·(a × n̂), a·v) and t_b = t_a + Δ, Δ = atan2(|a×b|, a·b)
/// the arc length, which stays well conditioned when the circle is nearly
/// perpendicular to v (s → 0, where t_a itself is ill defined but J is linear
/// in t). For g < 0, p_g(ω·v) = p_{−g}(ω·(−v)): the same with |g| and −v.
///
/// **Edge-integral table** (HgEdgeTable): J_{|g|} tabulated once per g on a
/// grid in (z, t) ∈ [0, 1] × [0, π], z = tan(δ/2) = |c|/(1 + s) (J is smooth
/// in δ = asin|c|; in |c| it has an infinite slope at |c| = 1), geometric away
/// from 0 and uniform near it at the scale σ = 1 − |g| of the HG peak (nodes
/// at the floats whose bit patterns step evenly from σ/4 and σ/2: a lookup
/// finds its cell from the bits of z + σ/4, t + σ/2, without a logarithm; 16
/// and 32 nodes per binade); one bilinear lookup per end point, J(c, π) from a
/// 1-D column.
///
/// **Far form.** The table's error per lookup is absolute, and J is large
/// wherever the arc's circle passes the peak, so arcs far from the peak would
/// lose their small integrals. With F(μ) = ∫_{−1}^μ p_g (small where p is) and
/// the far kernel w_F = F/(1 − μ²) = (1 − g)/(2π r (1 + g + r)(1 − μ)) (singular
/// only at the peak), the identity w_H = 1/(4π(1 − μ)) − w_F and the closed form
/// ∫ dτ/(1 − s cos τ) = (2/|c|)·atan(((1 + s)/|c|) tan(τ/2)) give each edge as
///
///     X = sign(c)/(2π)·[ψ(t_b) − ψ(t_a)] − c·[W(t_b) − W(t_a)],               (far edge form)
///     ψ(τ) = arg(|c| cos(τ/2), (1 + s) sin(τ/2)),   W(t) = ∫_π^t w_F dτ,
///
/// W tabulated on the same grid (accumulated outward from π). An edge whose arc
/// comes within kNearPeak·θ_s of the peak takes the near form, one beyond twice
/// that the far form, smoothstep between.

/// ## Where the edge form is ill conditioned: the guard and the cubature
/// For a polygon of angular radius ρ away from the lobe, the edge terms are
/// O(ρ·H) while their sum is O(ρ²·p): a cancellation by ~(H/p)/(θρ), up to
/// 10³–10⁴ for small lights looking away from them at g ≥ 0.9, which no table
/// survives (the table's error per lookup does not shrink with the arc).
/// There the lobe is integrated directly instead: p_g is analytic on the
/// sphere except where 1 + g² − 2gμ = 0, at the imaginary angular distance
/// θ_s = ln(1/|g|) from the peak direction (v, or −v for g < 0), so about a
/// point at angle θ from the peak its radius of analyticity is about
/// R = √(θ²/2 + θ_s²), and a cubature over a polygon of radius ρ converges
/// like (ρ/R)^k; the gnomonic map's Jacobian 1/|u|³ caps R at 1 whatever g.
/// With r = ρ/min(R, 1) (ρ, θ measured as chords from the centroid):
///
/// - r < kGuardRatio: the **guard**, I = Ω·p_g(a·v), a the solid-angle-
///   weighted centroid direction (exact for linear p; its error is
///   ≈ (ρ²/8)|Δp|/p ≤ 0.75 g (ρ/(1 − g))², ≤ 0.07% below kGuardRatio);
/// - kGuardRatio[1] ≤ r < kCubatureRatio: Radon's 7-point degree-5 rule on
///   each fan triangle, mapped by the gnomonic projection at the triangle's
///   centre (error ~(r)^6, measured ≤ 1.2e-4 at r = 0.5);
/// - r ≥ kCubatureRatio[1]: the edge form with the table (the polygon is near
///   the lobe and I is large against the table's absolute error);
///
/// with smoothstep blends over each band, so the result is C¹ in x and v: no
/// seam where the evaluation switches.
///
/// ## Sphere proxies
/// A sphere of radius R at distance d from x subtends the cap of half-angle
/// α = asin(R/d) about a = (C − x)/d, Ω = 2π(1 − cos α). HgCapTable holds the
/// cap-averaged phase P̄_g(α, γ) = I_cap/Ω against α and u = γ − α (γ the angle
/// between v and a; features sit at α ≈ 0 and on the rim, γ ≈ α), built from
/// the same edge form on the cap's boundary circle; the sphere lobe is
/// I = Ω·P̄, with the same guard.
///
/// ## Lambert's polygon irradiance
/// ∫_P max(0, ω·n) dω over the part of P above the plane ω·n = 0 is, by the
/// same Stokes argument with the vector irradiance (Lambert 1760; Arvo 1995),
///
///     E = ½ Σ_edges Δ_e (n̂_e·n),                                          (Lambert irradiance)
///
/// Δ_e the arc length and n̂_e the unit edge normal, after clipping P to the
/// upper hemisphere.
///
/// ## Orientation
/// A *spherical polygon* (SphericalPolygonT) is a loop of unit directions,
/// convex, positively oriented: counter-clockwise seen from outside the unit
/// sphere, so the interior is on the positive side of every a_i × a_{i+1}. A
/// *light polygon* (LightPolygonT) is a convex planar polygon in world space
/// whose vertices are counter-clockwise seen from its front (the emitting side;
/// glTF's front faces); a one-sided light is seen only from its front.
///
/// ## Precision and cost
/// The double forms with "Exact" in their name are the reference: adaptive
/// Gauss–Kronrod quadrature of the edge primitive (microseconds per edge). The
/// table forms exist in double and in float; the float form allocates nothing,
/// calls nothing virtual and uses a polynomial atan2 (A&S 4.4.49, |error| ≤
/// 2·10⁻⁸ before rounding), for per-lattice-point use. Float inputs round each
/// vertex by u·|P|, which moves I by about that over the light's size: give the
/// float kernels positions in a frame near the light (the field frame), not
/// far-from-origin world coordinates. Every function here is thread-safe; the
/// tables are immutable after construction.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "haze/format/math.h"

namespace haze::lobe {

/// Float 3-vector for the per-point kernels (Vec3 is double). Trivially
/// default-constructible, so that the kernels' fixed-size polygon buffers
/// cost nothing to declare: `Vec3f v;` is uninitialised, `Vec3f v{}` is zero.
struct Vec3f {
    float x, y, z;
    Vec3f() = default;
    constexpr Vec3f(float x_, float y_, float z_) : x(x_), y(y_), z(z_) {}
    explicit constexpr Vec3f(const Vec3& v) : x(float(v.x)), y(float(v.y)), z(float(v.z)) {}
    constexpr Vec3f operator+(const Vec3f& o) const { return {x + o.x, y + o.y, z + o.z}; }
    constexpr Vec3f operator-(const Vec3f& o) const { return {x - o.x, y - o.y, z - o.z}; }
    constexpr Vec3f operator-() const { return {-x, -y, -z}; }
    constexpr Vec3f operator*(float s) const { return {x * s, y * s, z * s}; }
    constexpr Vec3f operator/(float s) const { return {x / s, y / s, z / s}; }
    constexpr Vec3f& operator+=(const Vec3f& o) {
        x += o.x;
        y += o.y;
        z += o.z;
        return *this;
    }
    constexpr bool operator==(const Vec3f&) const = default;
};
constexpr Vec3f operator*(float s, const Vec3f& v) {
    return v * s;
}
constexpr float dot(const Vec3f& a, const Vec3f& b) {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}
constexpr Vec3f cross(const Vec3f& a, const Vec3f& b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline float length(const Vec3f& v) {
    return std::sqrt(dot(v, v));
}
inline Vec3f normalize(const Vec3f& v) {
    return v / length(v);
}
inline Vec3 toDouble(const Vec3f& v) {
    return {v.x, v.y, v.z};
}

/// Largest |g| the tables support (beyond it the peak, (1+g)/(4π(1−g)²), is
/// too narrow for float lookups); the exact forms take any |g| < 1.
constexpr double kMaxTableG = 0.99;
/// Bands of r = ρ/R (see the file comment) where the hybrid lobe blends from
/// the 1-point guard to the cubature, and from the cubature to the edge table.
constexpr std::array<double, 2> kGuardRatio = {0.01, 0.02};
constexpr std::array<double, 2> kCubatureRatio = {0.5, 1.0};
/// Edges whose arc comes within kNearPeak·θ_s of the peak take the near
/// table (blended out by twice that distance); the others the far table.
constexpr double kNearPeak = 2.0;
/// Most vertices of a light polygon.
constexpr int kMaxLightVertices = 8;
/// Most vertices of a spherical polygon: a light polygon (≤ 8) clipped by up to
/// kMaxClipDepth = 3 silhouettes of ≤ 32 edges each (occluder_clip.h) has ≤ 104.
constexpr int kMaxSphericalVertices = 128;

/// The HG phase p_g(μ) (sr⁻¹). |g| < 1.
double hgPhase(double g, double mu);
float hgPhase(float g, float mu);
/// The edge kernel w_g(μ) = H(μ)/(1 − μ²) of the lobe edge form (see above).
double hgEdgeKernel(double g, double mu);
/// The edge primitive J_g(c, t) by adaptive Gauss–Kronrod quadrature, relative
/// accuracy ~1e-13. Any c ∈ [−1, 1], any t. Throws haze::Error unless |g| < 1.
double hgEdgePrimitiveExact(double g, double c, double t);

/// The edge-integral table of one g: J_{|g|} and W_{|g|} on a warped grid
/// (see the file comment), float values: at g = 0.9 89 × 194 nodes each,
/// 138 KB, built in 2.6 ms (more rows and columns as log(1/(1 − |g|)) grows).
/// Immutable, so thread-safe to share.
class HgEdgeTable {
  public:
    /// Builds the table; throws haze::Error unless |g| ≤ kMaxTableG.
    explicit HgEdgeTable(double g);
    /// The process-wide table of g, built on first use and kept for the
    /// process' lifetime (thread-safe; takes a mutex, so look it up once per
    /// light, not per point). Throws as the constructor.
    static const HgEdgeTable& get(double g);

    double g() const { return mG; }
    /// −1 when g < 0 (evaluate with −v), else +1.
    float viewSign() const { return mG < 0 ? -1.0f : 1.0f; }
    /// θ_s = ln(1/|g|), the imaginary angular distance of p_g's singularity
    /// from the peak (1e300 for g = 0).
    double singularityDistance() const { return mSingularity; }
    /// Bilinear J_{|g|}(|c|, t) for c ∈ [−1, 1], t ∈ [0, π]. No allocation.
    float primitive(float c, float t) const;
    /// The far primitive W(|c|, t) = ∫_π^t w_F(√(1 − c²) cos τ) dτ, t ∈ [0, π]
    /// (w_F the far kernel; large only near (c, t) = (0, 0), the peak).
    float primitiveFar(float c, float t) const;
    float farValue(int ic, int it) const {
        return mNodes[2 * (std::size_t(ic) * mTNodes.size() + std::size_t(it)) + 1];
    }
    /// J and W at once (one cell lookup): primitive(c, t) and primitiveFar(c, t).
    void primitives(float c, float t, float& near, float& far) const;
    /// W(|c|, 0), linear in c (= primitiveFar(c, 0)).
    float primitiveFarAtZero(float c) const;
    /// J_{|g|}(|c|, π), linear in c.
    float primitiveAtPi(float c) const;
    /// J_{|g|}(|c|, t) for any t ∈ [−π, 2π] (oddness and J(t) = 2J(π) − J(2π − t)).
    float primitiveExtended(float c, float t) const;
    /// The node grid (for tests and error bounds): row nodes in z = tan(δ/2)
    /// (c = sin δ = 2z/(1 + z²)) and t nodes.
    std::span<const double> cNodes() const { return mCNodes; }
    std::span<const double> tNodes() const { return mTNodes; }
    /// Table value at node (ic, it).
    float value(int ic, int it) const {
        return mNodes[2 * (std::size_t(ic) * mTNodes.size() + std::size_t(it))];
    }
    /// The cell [cNodes[ic], cNodes[ic+1]] × [tNodes[it], tNodes[it+1]] that a
    /// lookup at (c, t) interpolates in.
    void cell(float c, float t, int& ic, int& it) const;

    struct Axis {
        float offset = 0;       // the coordinate is value + offset
        std::uint32_t base = 0; // bit pattern of offset
        int shift = 0;          // nodes step by 1 << shift in the bit pattern
        int count = 0;          // nodes
        float scale = 0;        // 2^-shift
    };
    /// Raw access for the lane kernels (format/src/kernels/lobe_kernels.h):
    /// the row (z) and column (t) axes; the nodes, row-major, J and W of a
    /// node side by side (node (ic, it) at 2·(ic·tNodes().size() + it)); the
    /// columns J(c_i, π) and W(c_i, 0). Valid for the table's lifetime.
    const Axis& rowAxis() const { return mCAxis; }
    const Axis& columnAxis() const { return mTAxis; }
    const float* nodeData() const { return mNodes.data(); }
    const float* atPiData() const { return mAtPi.data(); }
    const float* farAtZeroData() const { return mFarAtZero.data(); }

  private:
    double mG;
    double mSingularity;
    Axis mCAxis, mTAxis;
    std::vector<double> mCNodes, mTNodes;
    std::vector<float> mNodes;     // row-major [c][t][J, W]: a lookup reads both from the same lines
    std::vector<float> mAtPi;      // J(c_i, π)
    std::vector<float> mFarAtZero; // W(c_i, 0)
};

/// The cap table of one g: the cap-averaged phase P̄_{|g|}(α, γ) = I_cap/Ω
/// against the cap half-angle α ∈ [0, π/2] and u = γ − α, γ ∈ [0, π] the angle
/// between v and the cap's axis. At g = 0.9 82 × 211 nodes, built in 5 ms.
/// Immutable.
class HgCapTable {
  public:
    /// Builds the table; throws haze::Error unless |g| ≤ kMaxTableG.
    explicit HgCapTable(double g);
    /// The process-wide table of g (thread-safe, built on first use, never freed).
    static const HgCapTable& get(double g);
    double g() const { return mG; }
    float viewSign() const { return mG < 0 ? -1.0f : 1.0f; }
    double singularityDistance() const { return mSingularity; }
    /// Bilinear P̄_{|g|}(α, γ) (sr⁻¹); for g < 0 pass γ' = π − γ (done by sphereLobe).
    float average(float alpha, float gamma) const;
    std::span<const double> alphaNodes() const { return mANodes; }
    std::span<const double> uNodes() const { return mUNodes; }
    float value(int ia, int iu) const { return mValues[std::size_t(ia) * mUNodes.size() + std::size_t(iu)]; }
    /// The cell a lookup at (α, γ) interpolates in (u = γ − α).
    void cell(float alpha, float gamma, int& ia, int& iu) const;
    /// Raw access for the lane kernels (format/src/kernels/lobe_kernels.h):
    /// the α axis, the u ≥ 0 axis and the mirrored u < 0 axis (looked up at
    /// −u), the column of u = 0 and the row-major values (alphaNodes().size()
    /// rows of uNodes().size()). Valid for the table's lifetime.
    const HgEdgeTable::Axis& alphaAxis() const { return mAAxis; }
    const HgEdgeTable::Axis& uPositiveAxis() const { return mUPos; }
    const HgEdgeTable::Axis& uNegativeAxis() const { return mUNeg; }
    int uZeroColumn() const { return mUZero; }
    const float* valueData() const { return mValues.data(); }

  private:
    double mG;
    double mSingularity;
    HgEdgeTable::Axis mAAxis, mUPos, mUNeg;
    std::vector<double> mANodes, mUNodes; // u nodes ascending (negative half mirrored)
    std::vector<float> mValues;           // row-major [alpha][u]
    int mUZero = 0;                       // index of u = 0 in mUNodes
};

/// The cap-averaged phase by adaptive quadrature of the edge form on the cap's
/// boundary circle: the reference for HgCapTable. Any |g| < 1, α ∈ [0, π], γ ∈ [0, π].
double hgCapAverageExact(double g, double alpha, double gamma);

/// A convex planar light polygon in world space, prepared once (edge and fan
/// vectors precomputed so that the per-point kernels stay well conditioned for
/// small and distant lights). V is Vec3 (double) or Vec3f (float).
template <class V> struct LightPolygonT {
    using Scalar = decltype(V::x);
    std::array<V, kMaxLightVertices> vertices{}; // counter-clockwise seen from the front
    std::array<V, kMaxLightVertices> edges{};    // vertices[i+1] − vertices[i] (cyclic)
    std::array<V, kMaxLightVertices> fan{};      // (P_{i} − P_0) × (P_{i+1} − P_0), i = 1..count−2
    int count = 0;
    V normal{};                // unit front normal
    Scalar offset = 0;         // normal·P for P in the plane
    V centroid{};              // area centroid
    Scalar boundingRadius = 0; // max |P_i − centroid|
    Scalar area = 0;
    bool twoSided = false;
};
using LightPolygon = LightPolygonT<Vec3>;
using LightPolygonF = LightPolygonT<Vec3f>;

/// Validates and prepares a light polygon: 3..kMaxLightVertices vertices,
/// planar (every vertex within 1e-6 of the polygon's size from its plane),
/// strictly convex, counter-clockwise about the front normal, no repeated
/// vertex. Throws haze::Error naming `context` and what is wrong.
LightPolygon makeLightPolygon(std::span<const Vec3> vertices, bool twoSided, std::string_view context);
/// The float copy, for the per-point kernels.
LightPolygonF toFloat(const LightPolygon& polygon);

/// A lobe integral and the solid angle it was taken over.
template <class S> struct LobeT {
    S integral = 0;   // I = ∫ p_g(ω·v) dω (dimensionless)
    S solidAngle = 0; // Ω (sr)
};
using Lobe = LobeT<double>;
using LobeF = LobeT<float>;

/// The weights (summing to 1) of the hybrid lobe's three evaluations.
template <class T> struct LobeRegimeT { T guard = 0, cubature = 0, table = 0; };
using LobeRegime = LobeRegimeT<double>;
/// The weights for a light of angular radius ρ whose centroid is at angle θ
/// from the peak direction (both as chords, 2 sin(angle/2)).
LobeRegime lobeRegime(double g, double angularRadius, double angleFromPeak);

/// The hybrid's three evaluations of one lobe and their weights (the result is
/// Σ weight·part), all computed whatever the weights: for tests and diagnostics.
template <class T> struct LobePartsT {
    LobeRegimeT<T> weights;
    T guard = 0, cubature = 0, table = 0;
    T solidAngle = 0;
};
using LobeParts = LobePartsT<double>;

/// Solid angle of a light polygon seen from x (Van Oosterom–Strackee over a
/// fan). 0 from behind a one-sided light or from its plane.
double solidAngle(const LightPolygon& light, const Vec3& x);
float solidAngle(const LightPolygonF& light, const Vec3f& x);

/// The lobe I = ∫_P p_g(ω·v) dω of a light polygon seen from x, v the unit
/// view direction. 0 from behind a one-sided light.
/// Exact: the reference (quadrature of the edge primitive; valid down to
/// angular radii ~1e-5, below which double cancellation between edges
/// dominates). Table forms: the hybrid (guard, cubature, edge table).
Lobe polygonLobeExact(const LightPolygon& light, const Vec3& x, const Vec3& v, double g);
Lobe polygonLobe(const LightPolygon& light, const Vec3& x, const Vec3& v, const HgEdgeTable& table);
LobeParts polygonLobeParts(const LightPolygon& light, const Vec3& x, const Vec3& v, const HgEdgeTable& table);
LobeF polygonLobe(const LightPolygonF& light, const Vec3f& x, const Vec3f& v, const HgEdgeTable& table);

/// The lobe of a sphere light (centre, radius) seen from x; from inside the
/// sphere I = 1, Ω = 4π. Exact: quadrature (reference); table: HgCapTable,
/// and the guard for caps with α/R below kGuardRatio.
Lobe sphereLobeExact(const Vec3& center, double radius, const Vec3& x, const Vec3& v, double g);
Lobe sphereLobe(const Vec3& center, double radius, const Vec3& x, const Vec3& v, const HgCapTable& table);
LobeF sphereLobe(const Vec3f& center, float radius, const Vec3f& x, const Vec3f& v, const HgCapTable& table);

/// Lambert's irradiance E = ∫_P max(0, ω·n) dω (sr; multiply by the light's
/// radiance) of a light polygon at a surface point x with unit normal n: the
/// polygon is clipped to the upper hemisphere first. 0 from behind a one-sided light.
double polygonIrradiance(const LightPolygon& light, const Vec3& x, const Vec3& n);
float polygonIrradiance(const LightPolygonF& light, const Vec3f& x, const Vec3f& n);

/// A convex spherical polygon: unit directions, positively oriented (see the
/// file comment), at most kMaxSphericalVertices. What clipping works on.
template <class V> struct SphericalPolygonT {
    std::array<V, kMaxSphericalVertices> dirs; // only dirs[0, count) are meaningful (not zeroed for Vec3f)
    int count = 0;
    SphericalPolygonT() {}
    SphericalPolygonT(const SphericalPolygonT& o) : count(o.count) {
        std::copy_n(o.dirs.begin(), o.count, dirs.begin());
    }
    SphericalPolygonT& operator=(const SphericalPolygonT& o) {
        count = o.count;
        std::copy_n(o.dirs.begin(), o.count, dirs.begin());
        return *this;
    }
};
using SphericalPolygon = SphericalPolygonT<Vec3>;
using SphericalPolygonF = SphericalPolygonT<Vec3f>;

/// The light polygon's directions from x, positively oriented; empty (count 0)
/// from behind a one-sided light or from its plane.
SphericalPolygon sphericalPolygon(const LightPolygon& light, const Vec3& x);
SphericalPolygonF sphericalPolygon(const LightPolygonF& light, const Vec3f& x);

/// Solid angle, lobe (the hybrid, as polygonLobe) and Lambert irradiance of a
/// spherical polygon.
double solidAngle(const SphericalPolygon& polygon);
float solidAngle(const SphericalPolygonF& polygon);
Lobe sphericalPolygonLobeExact(const SphericalPolygon& polygon, const Vec3& v, double g);
Lobe sphericalPolygonLobe(const SphericalPolygon& polygon, const Vec3& v, const HgEdgeTable& table);
LobeF sphericalPolygonLobe(const SphericalPolygonF& polygon, const Vec3f& v, const HgEdgeTable& table);
LobeParts sphericalPolygonLobeParts(const SphericalPolygon& polygon, const Vec3& v, const HgEdgeTable& table);
double sphericalPolygonIrradiance(const SphericalPolygon& polygon, const Vec3& n);
float sphericalPolygonIrradiance(const SphericalPolygonF& polygon, const Vec3f& n);

/// Clips a spherical polygon to the half-space {ω : m·ω ≥ 0} (a plane through
/// the origin; m need not be unit) — one Sutherland–Hodgman step. The result
/// may be empty. Intersection points are renormalised.
SphericalPolygon clipToHalfSpace(const SphericalPolygon& polygon, const Vec3& m);
SphericalPolygonF clipToHalfSpace(const SphericalPolygonF& polygon, const Vec3f& m);

/// The polynomial atan2 of the float kernels (exposed for its test).
float fastAtan2(float y, float x);

} // namespace haze::lobe
