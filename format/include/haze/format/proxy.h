#pragma once
/// \file proxy.h
/// Proxies: the shape of a light or of an occluder, stored beside its field
/// (format/SPEC.md §6.9, format 1.1 / 2.1) so that a renderer can integrate
/// the phase function exactly over the light (light_integral.h) and clip the
/// light by convex occluders (occluder_clip.h) where the band-limited fields
/// cannot resolve them. Coordinates are in the object frame (the mesh's own
/// coordinates); haze:world_from_object (or the pose now) places them.

#include <optional>
#include <string>
#include <vector>

#include "haze/format/math.h"

namespace haze {

/// The shape of an emitter, or why it has none.
struct LightProxy {
    enum class Shape {
        None,     ///< no proxy fits; `reason` says why (renderers use the plain SH path)
        Polygons, ///< convex planar polygons whose solid angles cannot overlap
        Sphere,   ///< a sphere emitting outward
    };
    Shape shape = Shape::None;
    /// Polygons: each convex and planar, 3..8 vertices, counter-clockwise
    /// seen from its emitting front (metres, object frame).
    std::vector<std::vector<Vec3>> polygons;
    bool twoSided = false; ///< polygons emit from both sides
    Vec3 centre;           ///< Sphere
    double radius = 0;     ///< Sphere (metres)
    /// How far the emitter is from the proxy: for polygons 1 − (emitting
    /// area / proxy area) plus the largest distance of an emitting vertex
    /// from its polygon's plane over the polygon's size; for a sphere the
    /// largest |distance of a vertex or face centre − radius| / radius.
    double fitError = 0;
    std::string reason; ///< None: one line naming what does not fit
};

/// The convex pieces that stand for an occluder, or why there are none.
struct OccluderProxy {
    /// A box: centre + Σ axis_i · s_i · halfExtents_i, |s_i| ≤ 1; the axes
    /// are orthonormal and right-handed.
    struct Box {
        Vec3 centre;
        Vec3 axes[3];
        Vec3 halfExtents;
    };
    struct Sphere {
        Vec3 centre;
        double radius = 0;
    };
    /// A convex polytope: {p : n_i·p ≤ d_i for every plane}, unit normals.
    struct Hull {
        std::vector<Vec3> normals;
        std::vector<double> offsets;
    };
    enum class Method {
        None,          ///< no proxy: `reason` says why (the OOF alone stands for the object)
        Box,           ///< one oriented box
        Sphere,        ///< one sphere
        Hull,          ///< one convex hull of a few planes
        Decomposition, ///< several convex pieces
    };
    Method method = Method::None;
    std::vector<Box> boxes;
    std::vector<Sphere> spheres;
    std::vector<Hull> hulls;
    /// How far the pieces are from the object: (volume of the pieces'
    /// union − the object's volume) / the object's volume, an upper bound
    /// when pieces overlap; 0 for an exact fit.
    double fitError = 0;
    std::string reason; ///< None: one line naming what does not fit
};

/// Most polygons of a light proxy and convex pieces of an occluder proxy.
constexpr int kMaxLightProxyPolygons = 8;
constexpr int kMaxOccluderProxyPieces = 8;
/// Most planes of one hull piece.
constexpr int kMaxHullPlanes = 16;

/// The metadata values (SPEC §6.9): compact JSON, numbers in shortest
/// round-trip form, so that equal proxies give equal bytes.
std::string encodeLightProxy(const LightProxy& proxy);
std::string encodeOccluderProxy(const OccluderProxy& proxy);
/// Parse and check the metadata values; throw haze::Error naming `context`
/// (e.g. "x.srf.vdb: metadata haze:light_proxy") and what is wrong.
LightProxy decodeLightProxy(const std::string& text, const std::string& context);
OccluderProxy decodeOccluderProxy(const std::string& text, const std::string& context);
/// What is wrong with a proxy (the rules of SPEC §6.9), or empty.
std::string checkLightProxy(const LightProxy& proxy);
std::string checkOccluderProxy(const OccluderProxy& proxy);
/// One line for reports: "polygons (1 polygon, 4 vertices, one-sided), fit error 0",
/// "sphere (r = 0.4 m), fit error 0.002", "none: <reason>".
std::string describe(const LightProxy& proxy);
std::string describe(const OccluderProxy& proxy);

} // namespace haze
