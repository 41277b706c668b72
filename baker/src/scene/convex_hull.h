#pragma once
// Convex hulls for the proxy fits: 3-D (CGAL, exact predicates, for the
// occluder proxies; its own translation unit because CGAL's hull compiles
// slowly) and 2-D (light and occluder proxies).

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

/// The 2-D convex hull (Andrew's monotone chain), counter-clockwise,
/// collinear and repeated points dropped; indices into `points`
/// (convex_hull_2d.cpp).
std::vector<std::size_t> convexHull2d(const std::vector<std::array<double, 2>>& points);

} // namespace haze::scene::detail
