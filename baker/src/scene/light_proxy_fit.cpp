// Light proxies fitted to an emitter mesh (proxy_fit.h).
#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <string>

#include "convex_hull.h"
#include "haze/format/light_integral.h"
#include "haze/format/text.h"
#include "haze/scene/proxy_fit.h"

namespace haze::scene {
namespace {

constexpr double kPlanarTolerance = 1e-4;  // of the emitter's size
constexpr double kFillTolerance = 1e-3;    // 1 − emitting area / hull area
constexpr double kSphereTolerance = 0.02;  // radial deviation / radius
constexpr double kPi = 3.14159265358979323846;

struct Emitter {
    std::vector<std::array<Vec3, 3>> triangles; // object frame, CCW front
    std::vector<Vec3> normals;                  // unit
    std::vector<double> areas;
    double area = 0, size = 0;                  // total area, bounding-box diagonal
    bool twoSided = false, mixedSides = false;
};

Emitter collect(const Object& object, const std::vector<Material>& materials) {
    Emitter e;
    Vec3 lo(1e300, 1e300, 1e300), hi(-1e300, -1e300, -1e300);
    int oneSided = 0, twoSided = 0;
    for (std::size_t t = 0; t < object.triangles.size(); ++t) {
        const Material& m = materials[object.triangleMaterials[t]];
        if (!m.isEmissive()) continue;
        const Triangle& tri = object.triangles[t];
        const std::array<Vec3, 3> p = {object.positions[tri[0]], object.positions[tri[1]], object.positions[tri[2]]};
        const Vec3 c = cross(p[1] - p[0], p[2] - p[0]);
        const double twiceArea = length(c);
        if (!(twiceArea > 0)) continue;
        e.triangles.push_back(p);
        e.normals.push_back(c / twiceArea);
        e.areas.push_back(0.5 * twiceArea);
        e.area += 0.5 * twiceArea;
        (m.doubleSided ? twoSided : oneSided) += 1;
        for (const Vec3& v : p)
            for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], v[a]), hi[a] = std::max(hi[a], v[a]);
    }
    e.size = e.triangles.empty() ? 0 : length(hi - lo);
    e.twoSided = twoSided > 0 && oneSided == 0;
    e.mixedSides = twoSided > 0 && oneSided > 0;
    return e;
}

double polygonArea2d(const std::vector<std::array<double, 2>>& p) {
    double a = 0;
    for (std::size_t i = 0; i < p.size(); ++i) {
        const auto& u = p[i];
        const auto& v = p[(i + 1) % p.size()];
        a += u[0] * v[1] - u[1] * v[0];
    }
    return 0.5 * a;
}

// An orthonormal basis (u, w) of the plane with normal n, u × w = n.
void planeBasis(const Vec3& n, Vec3& u, Vec3& w) {
    const Vec3 helper = std::abs(n.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    u = normalize(cross(helper, n));
    w = cross(n, u);
}

// Splits a convex polygon (CCW) into fan pieces of ≤ kMaxLightVertices vertices.
std::vector<std::vector<Vec3>> fanPieces(const std::vector<Vec3>& polygon) {
    std::vector<std::vector<Vec3>> pieces;
    const std::size_t n = polygon.size(), step = std::size_t(lobe::kMaxLightVertices) - 2;
    if (n <= std::size_t(lobe::kMaxLightVertices)) return {polygon};
    for (std::size_t first = 1; first + 1 < n; first += step) {
        std::vector<Vec3> piece = {polygon[0]};
        for (std::size_t i = first; i <= std::min(first + step, n - 1); ++i) piece.push_back(polygon[i]);
        pieces.push_back(piece);
    }
    return pieces;
}

std::size_t fanPieceCount(std::size_t vertices) {
    const std::size_t step = std::size_t(lobe::kMaxLightVertices) - 2;
    return vertices <= std::size_t(lobe::kMaxLightVertices) ? 1 : (vertices - 2 + step - 1) / step;
}

// The convex hull of `points` (in the plane n·p = d) as a polygon CCW about
// `front`, simplified until it splits into ≤ kMaxLightProxyPolygons pieces;
// `lostArea` gets the area the simplification removed.
std::vector<Vec3> planarHull(const std::vector<Vec3>& points, const Vec3& n, double d, const Vec3& front,
                             double& hullArea, double& lostArea) {
    Vec3 u, w;
    planeBasis(n, u, w);
    std::vector<std::array<double, 2>> flat;
    for (const Vec3& p : points) flat.push_back({dot(p, u), dot(p, w)});
    const std::vector<std::size_t> hullIndex = detail::convexHull2d(flat);
    std::vector<std::array<double, 2>> hull;
    for (std::size_t i : hullIndex) hull.push_back(flat[i]);
    hullArea = polygonArea2d(hull);
    lostArea = 0;
    // Drop the vertex whose triangle with its neighbours is smallest (the hull stays convex).
    while (hull.size() > 3 && fanPieceCount(hull.size()) > std::size_t(kMaxLightProxyPolygons)) {
        std::size_t best = 0;
        double bestArea = 1e300;
        for (std::size_t i = 0; i < hull.size(); ++i) {
            const auto& a = hull[(i + hull.size() - 1) % hull.size()];
            const auto& b = hull[i];
            const auto& c = hull[(i + 1) % hull.size()];
            const double area = 0.5 * std::abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]));
            if (area < bestArea) bestArea = area, best = i;
        }
        lostArea += bestArea;
        hull.erase(hull.begin() + std::ptrdiff_t(best));
    }
    std::vector<Vec3> polygon;
    for (const auto& q : hull) polygon.push_back(u * q[0] + w * q[1] + n * d);
    if (dot(n, front) < 0) std::reverse(polygon.begin(), polygon.end()); // CCW about the front
    return polygon;
}

// Whether the polygon (coplanar, CCW about n) is strictly convex.
bool convexPolygon(const std::vector<Vec3>& p, const Vec3& n) {
    for (std::size_t i = 0; i < p.size(); ++i) {
        const Vec3& a = p[i];
        const Vec3& b = p[(i + 1) % p.size()];
        const Vec3& c = p[(i + 2) % p.size()];
        if (!(dot(cross(b - a, c - b), n) > 0)) return false;
    }
    return true;
}

// Coplanar triangles merged greedily into convex polygons through shared
// edges (in a fixed order, so the result is deterministic); empty if more
// than kMaxLightProxyPolygons remain.
std::vector<std::vector<Vec3>> mergeTriangles(const Emitter& e, const Vec3& front) {
    std::vector<std::vector<Vec3>> polygons;
    for (const auto& t : e.triangles) {
        std::vector<Vec3> p(t.begin(), t.end());
        if (dot(cross(p[1] - p[0], p[2] - p[0]), front) < 0) std::reverse(p.begin(), p.end());
        polygons.push_back(p);
    }
    const double tolerance = 1e-9 * e.size;
    auto same = [&](const Vec3& a, const Vec3& b) { return length(a - b) <= tolerance; };
    for (bool merged = true; merged;) {
        merged = false;
        for (std::size_t i = 0; i < polygons.size() && !merged; ++i)
            for (std::size_t j = i + 1; j < polygons.size() && !merged; ++j) {
                const auto& a = polygons[i];
                const auto& b = polygons[j];
                // An edge a[k]→a[k+1] that b runs the other way, b[m]→b[m+1] = a[k+1]→a[k].
                for (std::size_t k = 0; k < a.size() && !merged; ++k)
                    for (std::size_t m = 0; m < b.size() && !merged; ++m) {
                        if (!same(a[k], b[(m + 1) % b.size()]) || !same(a[(k + 1) % a.size()], b[m])) continue;
                        std::vector<Vec3> u;
                        for (std::size_t q = 0; q <= k; ++q) u.push_back(a[q]);
                        for (std::size_t q = 2; q < b.size(); ++q) u.push_back(b[(m + q) % b.size()]);
                        for (std::size_t q = k + 1; q < a.size(); ++q) u.push_back(a[q]);
                        if (int(u.size()) > lobe::kMaxLightVertices || !convexPolygon(u, front)) continue;
                        polygons[i] = u;
                        polygons.erase(polygons.begin() + std::ptrdiff_t(j));
                        merged = true;
                    }
            }
    }
    if (int(polygons.size()) > kMaxLightProxyPolygons) return {};
    return polygons;
}

// Planar emitters; std::nullopt with `why` set when the emitter is not planar.
std::optional<LightProxy> fitPlanar(const Emitter& e, std::string& why) {
    Vec3 sum;
    for (std::size_t t = 0; t < e.triangles.size(); ++t) sum += e.normals[t] * e.areas[t];
    if (!(length(sum) > 0.5 * e.area)) {
        why = "not planar (its triangles face many ways)";
        return std::nullopt;
    }
    const Vec3 n = normalize(sum);
    Vec3 centroid;
    for (std::size_t t = 0; t < e.triangles.size(); ++t)
        centroid += (e.triangles[t][0] + e.triangles[t][1] + e.triangles[t][2]) * (e.areas[t] / 3);
    centroid = centroid / e.area;
    const double d = dot(n, centroid);
    double offPlane = 0;
    bool consistent = true;
    std::vector<Vec3> points;
    for (std::size_t t = 0; t < e.triangles.size(); ++t) {
        for (const Vec3& v : e.triangles[t]) {
            offPlane = std::max(offPlane, std::abs(dot(n, v) - d));
            points.push_back(v);
        }
        consistent = consistent && dot(e.normals[t], n) > 0.99;
    }
    if (offPlane > kPlanarTolerance * e.size) {
        why = "not planar (vertices up to " + formatNumber(offPlane, 3) + " m from its plane)";
        return std::nullopt;
    }
    if (!consistent && !e.twoSided) {
        why = "planar, but its triangles face both ways (one-sided)";
        return std::nullopt;
    }
    LightProxy proxy;
    proxy.shape = LightProxy::Shape::Polygons;
    proxy.twoSided = e.twoSided;
    const double flatness = offPlane / e.size;
    double hullArea = 0, lostArea = 0;
    const std::vector<Vec3> hull = planarHull(points, n, d, n, hullArea, lostArea);
    const double unfilled = 1 - e.area / hullArea;
    if (unfilled <= kFillTolerance) {
        proxy.polygons = fanPieces(hull);
        proxy.fitError = std::max(0.0, unfilled) + lostArea / hullArea + flatness;
        return proxy;
    }
    proxy.polygons = mergeTriangles(e, n);
    if (proxy.polygons.empty()) {
        why = "planar but not convex (it fills " + formatNumber(100 * e.area / hullArea, 3) +
              "% of its hull) and needs more than " + std::to_string(kMaxLightProxyPolygons) + " convex pieces";
        return std::nullopt;
    }
    proxy.fitError = flatness;
    return proxy;
}

std::optional<LightProxy> fitSphere(const Emitter& e, std::string& why) {
    Vec3 c;
    for (std::size_t t = 0; t < e.triangles.size(); ++t)
        c += (e.triangles[t][0] + e.triangles[t][1] + e.triangles[t][2]) * (e.areas[t] / 3);
    c = c / e.area;
    const double radius = std::sqrt(e.area / (4 * kPi)); // of equal area
    double deviation = 0, solidAngle = 0;
    bool outward = true;
    for (std::size_t t = 0; t < e.triangles.size(); ++t) {
        const auto& p = e.triangles[t];
        for (const Vec3& v : p) deviation = std::max(deviation, std::abs(length(v - c) - radius));
        const Vec3 centre = (p[0] + p[1] + p[2]) / 3.0;
        deviation = std::max(deviation, std::abs(length(centre - c) - radius));
        outward = outward && dot(e.normals[t], centre - c) > 0;
        // Van Oosterom–Strackee: the triangle's signed solid angle about c.
        const Vec3 a = p[0] - c, b = p[1] - c, q = p[2] - c;
        const double la = length(a), lb = length(b), lq = length(q);
        solidAngle += 2 * std::atan2(dot(a, cross(b, q)), la * lb * lq + dot(a, b) * lq + dot(a, q) * lb + dot(b, q) * la);
    }
    if (e.twoSided || !outward || std::abs(solidAngle - 4 * kPi) > 0.01 * 4 * kPi ||
        deviation > kSphereTolerance * radius) {
        why = "not a sphere (radial deviation " + formatNumber(deviation / radius, 3) + " of the radius, covers " +
              formatNumber(solidAngle / (4 * kPi), 3) + " of the sphere" + (outward ? "" : ", faces not all outward") + ")";
        return std::nullopt;
    }
    LightProxy proxy;
    proxy.shape = LightProxy::Shape::Sphere;
    proxy.centre = c;
    proxy.radius = radius;
    proxy.fitError = deviation / radius;
    return proxy;
}

std::optional<LightProxy> fitConvexPolyhedron(const Emitter& e, std::string& why) {
    if (e.twoSided) {
        why = "two-sided and not planar (its faces' solid angles overlap)";
        return std::nullopt;
    }
    // Faces: triangles grouped by plane, in first-seen order.
    struct Face {
        Vec3 normal;
        double offset = 0, area = 0;
        std::vector<Vec3> points;
    };
    std::vector<Face> faces;
    const double tolerance = kPlanarTolerance * e.size;
    for (std::size_t t = 0; t < e.triangles.size(); ++t) {
        const Vec3& n = e.normals[t];
        const double d = dot(n, e.triangles[t][0]);
        Face* face = nullptr;
        for (Face& f : faces)
            if (dot(f.normal, n) > 1 - 1e-6 && std::abs(f.offset - d) <= tolerance) face = &f;
        if (!face) {
            if (int(faces.size()) == kMaxLightProxyPolygons) {
                why = "more than " + std::to_string(kMaxLightProxyPolygons) + " planar faces";
                return std::nullopt;
            }
            faces.push_back({n, d, 0, {}});
            face = &faces.back();
        }
        face->area += e.areas[t];
        face->points.insert(face->points.end(), e.triangles[t].begin(), e.triangles[t].end());
    }
    for (const Face& f : faces)
        for (const Face& g : faces)
            for (const Vec3& v : g.points)
                if (dot(f.normal, v) > f.offset + tolerance) {
                    why = "not convex (a vertex lies outside a face's plane)";
                    return std::nullopt;
                }
    LightProxy proxy;
    proxy.shape = LightProxy::Shape::Polygons;
    double hullTotal = 0, lostTotal = 0;
    for (const Face& f : faces) {
        double hullArea = 0, lostArea = 0;
        const std::vector<Vec3> hull = planarHull(f.points, f.normal, f.offset, f.normal, hullArea, lostArea);
        if (1 - f.area / hullArea > kFillTolerance) {
            why = "a convex polyhedron whose faces do not fill their hulls";
            return std::nullopt;
        }
        for (std::vector<Vec3>& piece : fanPieces(hull)) proxy.polygons.push_back(std::move(piece));
        hullTotal += hullArea;
        lostTotal += lostArea;
    }
    if (int(proxy.polygons.size()) > kMaxLightProxyPolygons) {
        why = "a convex polyhedron that needs more than " + std::to_string(kMaxLightProxyPolygons) + " polygons";
        return std::nullopt;
    }
    proxy.fitError = std::max(0.0, 1 - e.area / hullTotal) + lostTotal / hullTotal;
    return proxy;
}

} // namespace

LightProxy fitLightProxy(const Object& object, const std::vector<Material>& materials) {
    const Emitter e = collect(object, materials);
    LightProxy none;
    if (e.triangles.empty()) {
        none.reason = "no emitting triangles";
        return none;
    }
    if (e.mixedSides) {
        none.reason = "its emitting triangles mix one- and two-sided materials";
        return none;
    }
    std::string planar, sphere, polyhedron;
    if (auto p = fitPlanar(e, planar)) return *p;
    if (auto p = fitSphere(e, sphere)) return *p;
    if (auto p = fitConvexPolyhedron(e, polyhedron)) return *p;
    none.reason = planar + "; " + sphere + "; " + polyhedron;
    return none;
}

} // namespace haze::scene
