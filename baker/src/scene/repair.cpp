// Mesh repair with CGAL Polygon Mesh Processing (one of the two CGAL
// translation units; the other is mesh_import.cpp).
//
// The work happens on an indexed triangle soup whose faces carry their
// original index (provenance), so per-triangle materials follow their faces
// through every step. CGAL is used where it is better than a few lines of
// ours: exact collinearity, soup orientation (Guéziec et al. 2001), volume
// orientation of closed meshes, and self-intersection tests.

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpedantic"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/orientation.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Surface_mesh.h>
#pragma GCC diagnostic pop

#include <algorithm>
#include <map>
#include <numeric>
#include <optional>

#include "haze/format/error.h"
#include "haze/scene/repair.h"

namespace haze::scene {
namespace {

namespace PMP = CGAL::Polygon_mesh_processing;
using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Mesh = CGAL::Surface_mesh<Point>;
using Polygon = std::vector<std::size_t>;

/// Records which original point each point duplicated by
/// orient_polygon_soup() copies (CGAL copies the visitor, hence the pointer).
struct DuplicationVisitor : PMP::Default_orientation_visitor {
    std::vector<std::size_t>* canonical = nullptr;
    void duplicated_vertex(std::size_t original, std::size_t copy) {
        if (canonical->size() <= copy) canonical->resize(copy + 1);
        (*canonical)[copy] = (*canonical)[original];
    }
};

using Edge = std::pair<std::size_t, std::size_t>;
Edge undirected(std::size_t a, std::size_t b) { return a < b ? Edge{a, b} : Edge{b, a}; }

std::map<Edge, int> edgeFaceCounts(const std::vector<Polygon>& polygons) {
    std::map<Edge, int> counts;
    for (const Polygon& p : polygons)
        for (std::size_t k = 0; k < 3; ++k) ++counts[undirected(p[k], p[(k + 1) % 3])];
    return counts;
}

struct UnionFind {
    std::vector<std::size_t> parent;
    explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), std::size_t(0)); }
    std::size_t find(std::size_t x) {
        while (parent[x] != x) x = parent[x] = parent[parent[x]];
        return x;
    }
    void unite(std::size_t a, std::size_t b) {
        a = find(a), b = find(b);
        if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
};

/// 0: same cyclic order, 1: reversed, −1: different vertices.
int compareCyclic(const std::array<std::size_t, 3>& a, const std::array<std::size_t, 3>& b) {
    for (int r = 0; r < 3; ++r) {
        if (a[0] == b[r] && a[1] == b[(r + 1) % 3] && a[2] == b[(r + 2) % 3]) return 0;
        if (a[0] == b[r] && a[1] == b[(r + 2) % 3] && a[2] == b[(r + 1) % 3]) return 1;
    }
    return -1;
}

double signedVolume(const std::vector<Point>& pts, const std::vector<Polygon>& polys, const std::vector<std::size_t>& faces) {
    double v = 0;
    for (std::size_t f : faces) {
        const Point& a = pts[polys[f][0]];
        const Point& b = pts[polys[f][1]];
        const Point& c = pts[polys[f][2]];
        v += CGAL::to_double(CGAL::scalar_product(a - CGAL::ORIGIN, CGAL::cross_product(b - CGAL::ORIGIN, c - CGAL::ORIGIN)));
    }
    return v / 6;
}

/// A halfedge mesh of the soup's referenced points only (isolated vertices
/// crash CGAL's volume orientation); `pointOf` maps mesh vertex → point.
struct BuiltMesh {
    Mesh mesh;
    std::vector<std::size_t> pointOf;
};

std::optional<BuiltMesh> buildMesh(const std::vector<Point>& points, const std::vector<Polygon>& polygons) {
    if (!PMP::is_polygon_soup_a_polygon_mesh(polygons)) return std::nullopt;
    BuiltMesh out;
    std::vector<std::size_t> compact(points.size(), std::size_t(-1));
    std::vector<Point> used;
    std::vector<Polygon> local = polygons;
    for (Polygon& p : local)
        for (std::size_t& i : p) {
            if (compact[i] == std::size_t(-1)) {
                compact[i] = used.size();
                used.push_back(points[i]);
                out.pointOf.push_back(i);
            }
            i = compact[i];
        }
    PMP::polygon_soup_to_polygon_mesh(used, local, out.mesh);
    if (out.mesh.number_of_faces() != polygons.size() || out.mesh.number_of_vertices() != used.size())
        return std::nullopt;
    return out;
}

/// The triangle soup through the repair steps: points (merged, and
/// extended by orientation at singular vertices), the surviving faces, the
/// input triangle each came from and its corners as they were input.
struct Soup {
    std::vector<Point> points;
    std::vector<Polygon> polygons;
    std::vector<std::size_t> origin;                    // surviving face → input triangle
    std::vector<std::array<std::size_t, 3>> inputOrder; // its merged corners in input order
    std::vector<std::size_t> canonical;                 // point → the merged point it copies

    bool flippedAgainstInput(std::size_t f) const {
        const std::array<std::size_t, 3> now{canonical[polygons[f][0]], canonical[polygons[f][1]],
                                             canonical[polygons[f][2]]};
        return compareCyclic(now, inputOrder[f]) == 1;
    }
    void reverse(std::size_t f) { std::swap(polygons[f][1], polygons[f][2]); }
};

void checkIndices(const Object& object, const std::string& where) {
    const std::size_t nIn = object.positions.size();
    if (object.triangleMaterials.size() != object.triangles.size())
        throw Error(where + ": " + std::to_string(object.triangleMaterials.size()) + " triangle materials for " +
                    std::to_string(object.triangles.size()) + " triangles");
    for (std::size_t t = 0; t < object.triangles.size(); ++t)
        for (std::uint32_t i : object.triangles[t])
            if (i >= nIn)
                throw Error(where + ": triangle " + std::to_string(t) + ": index " + std::to_string(i) +
                            " out of range (" + std::to_string(nIn) + " vertices)");
}

// 1. Merge vertices with exactly equal positions (first occurrence wins,
//    order kept). 2–3. Drop degenerate faces (repeated index or exactly
//    collinear corners, an exact predicate) and faces with the vertex set of
//    an earlier face.
Soup cleanSoup(const Object& object, RepairReport& report, const std::string& where) {
    Soup soup;
    const std::size_t nIn = object.positions.size();
    std::vector<std::size_t> remap(nIn);
    std::map<std::array<double, 3>, std::size_t> seen;
    for (std::size_t i = 0; i < nIn; ++i) {
        const Vec3& p = object.positions[i];
        // +0.0 avoids −0 and 0 being told apart by the map's ordering.
        const std::array<double, 3> key{p.x + 0.0, p.y + 0.0, p.z + 0.0};
        auto [it, inserted] = seen.emplace(key, soup.points.size());
        if (inserted) soup.points.emplace_back(p.x, p.y, p.z);
        remap[i] = it->second;
    }
    report.mergedVertices = std::int64_t(nIn - soup.points.size());

    std::map<std::array<std::size_t, 3>, std::size_t> faceSets;
    const std::vector<Point>& points = soup.points;
    for (std::size_t t = 0; t < object.triangles.size(); ++t) {
        const std::array<std::size_t, 3> v{remap[object.triangles[t][0]], remap[object.triangles[t][1]],
                                           remap[object.triangles[t][2]]};
        if (v[0] == v[1] || v[1] == v[2] || v[0] == v[2] || CGAL::collinear(points[v[0]], points[v[1]], points[v[2]])) {
            ++report.removedDegenerateFaces;
            continue;
        }
        std::array<std::size_t, 3> key = v;
        std::sort(key.begin(), key.end());
        if (!faceSets.emplace(key, t).second) {
            ++report.removedDuplicateFaces;
            continue;
        }
        soup.polygons.push_back({v[0], v[1], v[2]});
        soup.origin.push_back(t);
        soup.inputOrder.push_back(v);
    }
    if (soup.polygons.empty()) throw Error(where + ": no triangles left after removing degenerate and duplicate faces");
    return soup;
}

// 4. Topology of the cleaned soup, before orientation may split vertices.
void countTopology(const Soup& soup, RepairReport& report) {
    const auto counts = edgeFaceCounts(soup.polygons);
    UnionFind loops(soup.points.size());
    std::vector<bool> onBoundary(soup.points.size(), false);
    for (const auto& [e, n] : counts) {
        if (n > 2) ++report.nonManifoldEdges;
        if (n == 1) {
            ++report.boundaryEdges;
            loops.unite(e.first, e.second);
            onBoundary[e.first] = onBoundary[e.second] = true;
        }
    }
    // Holes are counted as connected components of the boundary-edge
    // graph: exact for manifold borders; two holes touching at a vertex count once.
    for (std::size_t v = 0; v < soup.points.size(); ++v)
        if (onBoundary[v] && loops.find(v) == v) ++report.holes;
}

// 5. Consistent orientation. CGAL keeps the polygon order and may append
//    copies of points at singular (non-manifold) vertices.
void orientConsistently(Soup& soup, const std::string& where) {
    soup.canonical.resize(soup.points.size());
    std::iota(soup.canonical.begin(), soup.canonical.end(), std::size_t(0));
    DuplicationVisitor visitor;
    visitor.canonical = &soup.canonical;
    PMP::orient_polygon_soup(soup.points, soup.polygons, CGAL::parameters::visitor(visitor));
    soup.canonical.resize(soup.points.size());
    if (soup.polygons.size() != soup.origin.size())
        throw Error(where + ": internal error: orient_polygon_soup changed the number of faces");
}

// 6a. A closed mesh: CGAL's orient_to_bound_a_volume, which also handles
//     nested shells (a cavity's surface faces inward). False when the soup
//     is no closed polygon mesh or the mesh ↔ soup correspondence fails.
bool orientClosedMesh(Soup& soup) {
    auto built = buildMesh(soup.points, soup.polygons);
    if (!built || !CGAL::is_closed(built->mesh)) return false;
    Mesh& mesh = built->mesh;
    PMP::orient_to_bound_a_volume(mesh);
    std::vector<int> verdict(soup.polygons.size(), -1);
    std::size_t f = 0;
    for (Mesh::Face_index fi : mesh.faces()) {
        std::array<std::size_t, 3> vs{};
        std::size_t k = 0;
        for (Mesh::Vertex_index vi : CGAL::vertices_around_face(mesh.halfedge(fi), mesh))
            if (k < 3) vs[k++] = built->pointOf[std::size_t(vi)];
        if (k == 3 && f < soup.polygons.size())
            verdict[f] = compareCyclic(vs, {soup.polygons[f][0], soup.polygons[f][1], soup.polygons[f][2]});
        ++f;
    }
    // Only trust the mesh → soup correspondence (face i ↔ polygon i,
    // vertex i ↔ point i) when every face checks out.
    if (!std::all_of(verdict.begin(), verdict.end(), [](int v) { return v >= 0; })) return false;
    for (std::size_t i = 0; i < soup.polygons.size(); ++i)
        if (verdict[i] == 1) soup.reverse(i);
    return true;
}

// 6b. Otherwise per connected component: a closed one gets a positive signed
//     volume, an open one keeps the orientation that flips fewer of its input
//     faces (no "outside" is defined for it).
void orientComponents(Soup& soup, const std::map<Edge, int>& counts) {
    const std::vector<Polygon>& polygons = soup.polygons;
    UnionFind comps(polygons.size());
    std::map<Edge, std::size_t> firstFace;
    for (std::size_t f = 0; f < polygons.size(); ++f)
        for (std::size_t k = 0; k < 3; ++k) {
            auto [it, inserted] = firstFace.emplace(undirected(polygons[f][k], polygons[f][(k + 1) % 3]), f);
            if (!inserted) comps.unite(f, it->second);
        }
    std::map<std::size_t, std::vector<std::size_t>> members;
    for (std::size_t f = 0; f < polygons.size(); ++f) members[comps.find(f)].push_back(f);
    for (const auto& [root, faces] : members) {
        bool closed = true;
        std::size_t flipped = 0;
        for (std::size_t f : faces) {
            for (std::size_t k = 0; k < 3 && closed; ++k)
                closed = counts.at(undirected(polygons[f][k], polygons[f][(k + 1) % 3])) == 2;
            flipped += soup.flippedAgainstInput(f) ? 1 : 0;
        }
        const bool flipAll = closed ? signedVolume(soup.points, polygons, faces) < 0 : 2 * flipped > faces.size();
        if (flipAll)
            for (std::size_t f : faces) soup.reverse(f);
    }
}

// 7. Self-intersections need a halfedge mesh; a soup CGAL cannot turn into
//    one (left non-manifold after orientation) is reported as not tested.
void countSelfIntersections(const Soup& soup, RepairReport& report) {
    if (auto built = buildMesh(soup.points, soup.polygons)) {
        std::vector<std::pair<Mesh::Face_index, Mesh::Face_index>> pairs;
        PMP::self_intersections(built->mesh, std::back_inserter(pairs));
        report.selfIntersections = std::int64_t(pairs.size());
        report.selfIntersectionsTested = true;
    } else {
        report.notes = "self-intersections not tested: the oriented mesh is not a valid polygon mesh";
    }
}

// Write back: the (possibly extended) points, and each surviving face with
// the material of the input triangle it came from.
void writeBack(const Soup& soup, Object& object) {
    std::vector<std::uint32_t> materials(soup.polygons.size());
    object.triangles.resize(soup.polygons.size());
    for (std::size_t f = 0; f < soup.polygons.size(); ++f) {
        materials[f] = object.triangleMaterials[soup.origin[f]];
        object.triangles[f] = {std::uint32_t(soup.polygons[f][0]), std::uint32_t(soup.polygons[f][1]),
                               std::uint32_t(soup.polygons[f][2])};
    }
    object.triangleMaterials = std::move(materials);
    object.positions.resize(soup.points.size());
    for (std::size_t i = 0; i < soup.points.size(); ++i)
        object.positions[i] = {soup.points[i].x(), soup.points[i].y(), soup.points[i].z()};
}

} // namespace

RepairReport repairObject(Object& object, const std::string& context) {
    const std::string where = context + ": object \"" + object.name + "\"";
    checkIndices(object, where);
    RepairReport report;
    Soup soup = cleanSoup(object, report, where);
    countTopology(soup, report);
    orientConsistently(soup, where);
    const bool oriented = orientClosedMesh(soup);
    const auto counts = edgeFaceCounts(soup.polygons);
    if (!oriented) orientComponents(soup, counts);
    for (std::size_t f = 0; f < soup.polygons.size(); ++f)
        if (soup.flippedAgainstInput(f)) ++report.flippedFaces;
    report.orientationChanged = report.flippedFaces > 0;
    report.closed = std::all_of(counts.begin(), counts.end(), [](const auto& e) { return e.second == 2; });
    countSelfIntersections(soup, report);
    writeBack(soup, object);
    return report;
}

} // namespace haze::scene
