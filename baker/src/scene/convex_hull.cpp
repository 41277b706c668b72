// The 3-D convex hull of a point set (convex_hull.h).
#include "convex_hull.h"

#include <CGAL/Exact_predicates_exact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/convex_hull_3.h>

namespace haze::scene::detail {

ConvexHull3 convexHull3(const std::vector<Vec3>& points) {
    using Kernel = CGAL::Exact_predicates_exact_constructions_kernel;
    using Point = Kernel::Point_3;
    ConvexHull3 hull;
    if (points.size() < 4) return hull;
    std::vector<Point> input;
    input.reserve(points.size());
    for (const Vec3& p : points) input.emplace_back(p.x, p.y, p.z);
    // Coplanar (or collinear) input spans no volume: CGAL would return a polygon.
    bool solid = false;
    for (std::size_t i = 2; i < input.size() && !solid; ++i)
        if (!CGAL::collinear(input[0], input[1], input[i]))
            for (std::size_t j = i + 1; j < input.size() && !solid; ++j)
                solid = !CGAL::coplanar(input[0], input[1], input[i], input[j]);
    if (!solid) return hull;
    CGAL::Surface_mesh<Point> mesh;
    CGAL::convex_hull_3(input.begin(), input.end(), mesh);
    auto toVec = [](const Point& p) { return Vec3(CGAL::to_double(p.x()), CGAL::to_double(p.y()), CGAL::to_double(p.z())); };
    for (auto v : mesh.vertices()) hull.vertices.push_back(toVec(mesh.point(v)));
    for (auto f : mesh.faces()) {
        std::array<Vec3, 3> t;
        int k = 0;
        for (auto v : CGAL::vertices_around_face(mesh.halfedge(f), mesh)) {
            if (k < 3) t[k] = toVec(mesh.point(v));
            ++k;
        }
        if (k == 3) hull.triangles.push_back(t);
    }
    return hull;
}

} // namespace haze::scene::detail
