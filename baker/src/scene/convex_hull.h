#pragma once
// The 3-D convex hull of a point set (CGAL, exact predicates), for the
// occluder proxies (occluder_proxy_fit.cpp). Kept in its own file because
// CGAL's hull is a slow translation unit.

#include <array>
#include <vector>

#include "haze/format/math.h"

namespace haze::scene::detail {

/// The hull's vertices (a subset of the input, in CGAL's order, which
/// depends only on the input) and its triangles (outward, counter-clockwise);
/// both empty when the points span no volume (fewer than 4 or coplanar).
struct ConvexHull3 {
    std::vector<Vec3> vertices;
    std::vector<std::array<Vec3, 3>> triangles;
};

ConvexHull3 convexHull3(const std::vector<Vec3>& points);

} // namespace haze::scene::detail
