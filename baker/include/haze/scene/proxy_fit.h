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

} // namespace haze::scene
