#pragma once
/// \file proxy_fit.h
/// Proxies fitted to a mesh at bake time (format/SPEC.md §6.9): the shape of
/// an emitter (light proxy) and the convex pieces of an occluder. Both are in
/// the object frame of the mesh as baked (after repair).

#include <vector>

#include "haze/format/proxy.h"
#include "haze/scene/scene.h"

namespace haze::scene {

/// The shape of an object's emitting triangles (materials with emission),
/// tried in this order:
/// - planar (every emitting vertex within 1e-4 of the emitter's size from the
///   area-weighted plane, normals consistent): its convex hull when the
///   emitter fills it (emitting area ≥ 99.9% of the hull's), split into ≤ 8
///   polygons of ≤ 8 vertices (a fan from one vertex; hull vertices that carry
///   the least area are dropped while more pieces would be needed); otherwise
///   its triangles merged greedily into convex polygons, when at most 8 result;
/// - a sphere (one-sided, outward, covering the whole sphere about its
///   centroid, every vertex and face centre within 2% of the radius of equal
///   area);
/// - a convex polyhedron of ≤ 8 planar faces (one-sided, outward, every
///   emitting vertex on the inner side of every face's plane), each face the
///   convex hull it fills: seen from outside, their solid angles cannot
///   overlap.
/// Two-sided emitters get a proxy only when planar. Anything else gets
/// Shape::None with a one-line reason. Deterministic (no randomness, stable
/// orders). An object without emitting triangles gets None too.
LightProxy fitLightProxy(const Object& object, const std::vector<Material>& materials);

/// Largest accepted occluder fit error, (volume of the pieces' union − the
/// object's volume) / the object's volume (proxy.h). For a proxy that is the
/// object dilated evenly, 5% of volume is 1.6% of its size and 3.3% of its
/// silhouette's area: small beside the band-limited OOF it stands in for,
/// where a larger proxy would cast visibly wrong umbras.
constexpr double kMaxOccluderFitError = 0.05;

/// Meshes above this many triangles get no occluder proxy (the fit's hulls
/// and cuts grow with the mesh; a studio asset of 10⁶ triangles would spend
/// minutes here for a shape its OOF already holds).
constexpr std::size_t kMaxOccluderProxyTriangles = 20000;
/// Decomposition (cutting at concave edges) is tried up to this many triangles.
constexpr std::size_t kMaxDecompositionTriangles = 1000;

/// The convex pieces that stand for a closed mesh as an occluder (SPEC §6.9),
/// each containing its part of the mesh (conservative), in the mesh's object
/// frame. Rules, first that fits:
/// - one piece for the whole mesh: a sphere (about the volume centroid,
///   radius to the farthest vertex) or an oriented box (aligned with a face
///   of the convex hull, its other axes from the least-area rectangle of the
///   hull projected on that face), whichever has the smaller error, if that
///   error is ≤ kMaxOccluderFitError; else the convex hull when its error is
///   within it, its own planes when it has ≤ kMaxHullPlanes, otherwise the
///   best box cut greedily by the hull planes that remove the most volume;
/// - a decomposition: each connected component (triangles sharing
///   vertices) fitted as above; a component that fits no piece is cut by the
///   plane of a face at a concave edge (the cut whose two sides' hulls are
///   the smallest) and each side fitted again, until every piece fits; at
///   most kMaxOccluderProxyPieces pieces.
/// Otherwise Method::None with a one-line reason: not closed (an edge used
/// unevenly by the two windings), no enclosed volume, more than 8 pieces,
/// a piece that fits nothing, or more triangles than the limits above. Volumes are signed tetrahedron sums.
/// Deterministic (no randomness, stable orders).
OccluderProxy fitOccluderProxy(const Object& object);

} // namespace haze::scene
