#pragma once
/// \file occluder_clip.h
/// Exact shadows of convex occluder proxies on a light polygon, seen from a
/// point: the light polygon clipped by each occluder's silhouette, the blocked
/// pieces' lobe or irradiance integrals subtracted with inclusion–exclusion,
/// giving the shadow ratio R = I_visible/I of the airlight and the shadowed
/// irradiance of a surface (exact umbras and penumbras). Pure math, no I/O.
///
/// ## Silhouettes (planes through x)
/// Seen from a point x outside a convex body, the directions whose rays hit it
/// form a convex spherical region, its silhouette.
/// - **Convex polytope** (an oriented box is one; a hull of up to
///   kMaxPolytopePlanes planes): the silhouette is the intersection of the
///   half-spaces through x bounded by its silhouette edges (edges between a
///   face that faces x and one that does not), so the light polygon is clipped
///   by one plane per silhouette edge (Sutherland–Hodgman on the sphere). Exact.
/// - **Sphere**: the silhouette is the cap of half-angle α = asin(R/d) about
///   the centre's direction. When the cap lies inside the (clipped) light
///   polygon, the blocked integral is the cap's own, exact (HgCapTable, or
///   π sin²α (a·n) for the irradiance of a cap above the horizon). Otherwise
///   the cap is replaced by a regular 32-gon whose vertices sit at the radius
///   that gives each of its 32 sectors the cap sector's solid angle (so it has
///   the cap's solid angle); its boundary lies within −0.16% … +0.33% of α of
///   the circle, which bounds the error: the blocked integral is off by at most
///   the lobe (or cosine) over a band of width 0.0033·α along the part of the
///   circle inside the light, and by much less where the band's two signs cancel.
///
/// ## Depth: the light's plane
/// Only the part of an occluder on x's side of the light's plane can block a
/// ray from x to the light (the segment never crosses the plane). Preparing an
/// occluder for one side of a light (prepareOccluders) clips a polytope by that
/// half-space (exact). A sphere that straddles the plane becomes, per point,
/// two convex pieces: with the two points where the sphere's tangent circle
/// seen from x meets the plane, and Π the plane through x and those points,
/// the blocked set is (cap ∩ Π⁺) ∪ (silhouette of the disc sphere ∩ plane)
/// ∩ Π⁻ (Π⁺ the side of the tangent points on x's side): a ray entering the
/// ball before the plane enters it through the near cap or through the disc.
/// The disc's silhouette is taken as the 32-gon with the disc's area (the
/// same accuracy as above).
///
/// ## Inclusion–exclusion
/// The visible measure of Q under silhouettes S₁..S_n is
/// V(Q; S₁..S_n) = m(Q) − Σ_i V(Q ∩ S_i; S₁..S_{i−1}) (each point of the
/// blocked set counted once, by its first silhouette), recursed to depth
/// `maxDepth`: depth 1 subtracts every piece (overlaps counted twice), depth 2
/// adds back the pairwise overlaps (exact for two occluders), depth 3 the
/// triple ones (exact for three). Pieces that come out empty end the recursion.
///
/// ## Cone test
/// Each occluder's bounding sphere and the light's bounding sphere give two
/// cones from x; when their axes are further apart than the sum of their
/// half-angles the occluder cannot shadow the light from x and costs a few
/// multiplications.
///
/// Float forms for per-point use: no allocation (fixed-size polygons), no
/// virtual calls. Thread-safe.

#include <array>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "haze/format/light_integral.h"
#include "haze/format/math.h"

namespace haze::lobe {

/// A half-space normal·p ≤ offset (world units).
struct Plane {
    Vec3 normal;
    double offset = 0;
};

/// Limits of a convex polytope (a proxy's hull of up to 12 planes, plus the
/// light's plane and margin).
constexpr int kMaxPolytopePlanes = 16;
constexpr int kMaxPolytopeVertices = 2 * kMaxPolytopePlanes - 4;
constexpr int kMaxPolytopeEdges = 3 * kMaxPolytopePlanes - 6;
/// Vertices of the polygons standing for circular silhouettes.
constexpr int kCircleVertices = 32;
/// Deepest inclusion–exclusion supported (each level adds up to 32 vertices).
constexpr int kMaxClipDepth = 3;

/// A bounded convex polytope: its faces' planes, vertices and edges.
template <class V> struct ConvexPolytopeT {
    using Scalar = decltype(V::x);
    struct Edge {
        std::uint8_t v0, v1, f0, f1; // end points and the two faces
    };
    int planeCount = 0, vertexCount = 0, edgeCount = 0;
    std::array<V, kMaxPolytopePlanes> normals{}; // unit, outward
    std::array<Scalar, kMaxPolytopePlanes> offsets{};
    std::array<V, kMaxPolytopeVertices> vertices{};
    std::array<Edge, kMaxPolytopeEdges> edges{};
    V interior{};           // the vertices' mean (strictly inside)
    Scalar boundRadius = 0; // max distance from `interior` to a vertex
};
using ConvexPolytope = ConvexPolytopeT<Vec3>;
using ConvexPolytopeF = ConvexPolytopeT<Vec3f>;

/// Builds the polytope ∩_i {normal_i·p ≤ offset_i}; redundant planes are
/// dropped. Throws haze::Error naming `context` if it is empty, unbounded,
/// degenerate or has more than kMaxPolytopePlanes faces.
ConvexPolytope makeConvexPolytope(std::span<const Plane> planes, std::string_view context);
/// An oriented box: centre, rotation whose columns are the box's axes
/// (orthonormal), half extents > 0. Throws as makeConvexPolytope.
ConvexPolytope makeBox(const Vec3& center, const Mat3& worldFromBox, const Vec3& halfExtents,
                       std::string_view context);
ConvexPolytopeF toFloat(const ConvexPolytope& polytope);

/// A sphere occluder.
struct OccluderSphere {
    Vec3 center;
    double radius = 0;
};

/// One occluder as it can shadow one light from one side of the light's plane.
template <class V> struct OccluderT {
    using Scalar = decltype(V::x);
    enum class Kind : std::uint8_t { kPolytope, kSphere, kStraddlingSphere };
    Kind kind = Kind::kPolytope;
    ConvexPolytopeT<V> polytope{}; // kPolytope: already clipped to the light's side
    V center{};                    // sphere centre, or the polytope's bounding centre
    Scalar radius = 0;             // sphere radius, or the polytope's bounding radius
    V planeNormal{};               // kStraddlingSphere: the light's plane, normal toward the side
    Scalar planeOffset = 0;
};
using Occluder = OccluderT<Vec3>;
using OccluderF = OccluderT<Vec3f>;

/// The occluders of one light, per side of its plane (front: the emitting
/// side; back: used only for two-sided lights). Built once per light and
/// occluder pose; occluders that cannot shadow a side are left out.
template <class V> struct LightOccludersT { std::vector<OccluderT<V>> front, back; };
using LightOccluders = LightOccludersT<Vec3>;
using LightOccludersF = LightOccludersT<Vec3f>;

/// Prepares the occluders for `light`. Throws haze::Error (naming `context`)
/// for a sphere of non-positive radius, or for more than 16 silhouettes on one
/// side (a sphere straddling the light's plane counts twice).
LightOccluders prepareOccluders(const LightPolygon& light, std::span<const ConvexPolytope> polytopes,
                                std::span<const OccluderSphere> spheres, std::string_view context);
LightOccludersF toFloat(const LightOccluders& occluders);

/// The unoccluded and the visible measure of a light from x (lobe or
/// irradiance); R = visible/unoccluded (take 1 where unoccluded is 0).
template <class S> struct ShadowedT {
    S unoccluded = 0, visible = 0;
    S ratio() const { return unoccluded > 0 ? visible / unoccluded : S(1); }
};
using Shadowed = ShadowedT<double>;
using ShadowedF = ShadowedT<float>;

/// The lobe ∫ p_g(ω·v) dω over the light polygon (spherical form, the hybrid
/// of sphericalPolygonLobe) and over its part visible from x past the
/// occluders of x's side. maxDepth ∈ [1, kMaxClipDepth] (2: exact for two
/// overlapping occluders). From inside an occluder everything is blocked.
/// capTable (may be null): the cap table of the same g, for the exact blocked
/// lobe of a sphere whose cap lies inside the light (else its 32-gon).
Shadowed visibleLobe(const LightPolygon& light, const LightOccluders& occluders, const Vec3& x, const Vec3& v,
                     const HgEdgeTable& table, const HgCapTable* capTable, int maxDepth = 2);
ShadowedF visibleLobe(const LightPolygonF& light, const LightOccludersF& occluders, const Vec3f& x,
                      const Vec3f& v, const HgEdgeTable& table, const HgCapTable* capTable, int maxDepth = 2);
/// Lambert's irradiance ∫ max(0, ω·n) dω of the light and of its visible part
/// at a surface point x with unit normal n.
Shadowed visibleIrradiance(const LightPolygon& light, const LightOccluders& occluders, const Vec3& x,
                           const Vec3& n, int maxDepth = 2);
ShadowedF visibleIrradiance(const LightPolygonF& light, const LightOccludersF& occluders, const Vec3f& x,
                            const Vec3f& n, int maxDepth = 2);

/// The cone test alone: false when the occluder's bounding cone from x misses
/// the light's (then it cannot shadow it).
bool coneOverlap(const LightPolygon& light, const Occluder& occluder, const Vec3& x);
bool coneOverlap(const LightPolygonF& light, const OccluderF& occluder, const Vec3f& x);

/// The part of the spherical polygon q (directions from x) that `occluder`
/// blocks, as up to two disjoint convex pieces (two for a straddling sphere);
/// returns their number. For tests and diagnostics; the exact-cap shortcut is
/// not applied here (a cap inside q comes back as its 32-gon).
int blockedPieces(const SphericalPolygon& q, const Occluder& occluder, const Vec3& x,
                  std::array<SphericalPolygon, 2>& pieces);

} // namespace haze::lobe
