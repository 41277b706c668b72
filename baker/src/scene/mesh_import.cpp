// Single-mesh import (OBJ, PLY, OFF, STL) through CGAL's polygon-soup readers.
// One of the two CGAL translation units (the other is repair.cpp).

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpedantic"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#include <CGAL/IO/polygon_soup_io.h>
#include <CGAL/Simple_cartesian.h>
#pragma GCC diagnostic pop

#include <cmath>
#include <filesystem>
#include <limits>
#include <sstream>

#include "haze/format/error.h"
#include "import_internal.h"

namespace haze::scene::detail {

Scene loadMeshFile(const std::string& path, const LoadOptions& options) {
    requireReadable(path);
    using Point = CGAL::Simple_cartesian<double>::Point_3;
    std::vector<Point> points;
    std::vector<std::vector<std::size_t>> polygons;
    bool ok = false;
    try {
        // verbose stays off: CGAL would print its reasons to std::cerr, and a
        // library must not print. The message below names the file instead.
        ok = CGAL::IO::read_polygon_soup(path, points, polygons, CGAL::parameters::verbose(false));
    } catch (const std::exception& e) {
        throw Error(path + ": cannot read mesh (" + e.what() + ")");
    }
    if (!ok) throw Error(path + ": cannot read mesh (malformed file, or a format CGAL's reader does not accept)");

    const std::string stem = std::filesystem::path(path).stem().string();
    Object obj;
    obj.name = sanitizeName(stem);
    if (obj.name.empty()) obj.name = "mesh";
    obj.meshName = stem;
    if (points.size() > std::numeric_limits<std::uint32_t>::max()) throw Error(path + ": too many vertices");
    obj.positions.reserve(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
        const Point& p = points[i];
        if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.z())) {
            std::ostringstream s;
            s << path << ": vertex " << i << " position is not finite (" << p.x() << ", " << p.y() << ", " << p.z()
              << ")";
            throw Error(s.str());
        }
        obj.positions.push_back({p.x(), p.y(), p.z()});
    }
    std::size_t skipped = 0;
    for (std::size_t f = 0; f < polygons.size(); ++f) {
        const auto& poly = polygons[f];
        for (std::size_t i : poly)
            if (i >= points.size())
                throw Error(path + ": face " + std::to_string(f) + ": index " + std::to_string(i) + " out of range (" +
                            std::to_string(points.size()) + " vertices)");
        if (poly.size() < 3) {
            ++skipped;
            continue;
        }
        // Fan triangulation keeps the polygon's winding; exact for convex
        // polygons, which is what these formats nearly always hold.
        for (std::size_t k = 1; k + 1 < poly.size(); ++k)
            obj.triangles.push_back({std::uint32_t(poly[0]), std::uint32_t(poly[k]), std::uint32_t(poly[k + 1])});
    }
    if (skipped)
        warn(options, path + ": " + std::to_string(skipped) + " face(s) with fewer than 3 vertices skipped");
    if (obj.triangles.empty()) throw Error(path + ": no triangles (empty mesh)");
    obj.triangleMaterials.assign(obj.triangles.size(), 0);

    Scene scene;
    scene.sourcePath = path;
    Material m;
    m.name = "default";
    scene.materials.push_back(m);
    scene.objects.push_back(std::move(obj));
    return scene;
}

} // namespace haze::scene::detail
