// Occluder proxies fitted to a closed mesh (proxy_fit.h): spheres, oriented
// boxes and hulls of a few planes, whole or per convex part.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <deque>
#include <map>
#include <numeric>
#include <string>
#include <utility>

#include "convex_hull.h"
#include "haze/format/text.h"
#include "haze/scene/proxy_fit.h"

namespace haze::scene {
namespace {

using Tri = std::array<Vec3, 3>;
using Box = OccluderProxy::Box;
using Method = OccluderProxy::Method;

constexpr double kPi = 3.14159265358979323846;
constexpr std::size_t kMaxBoxOrientations = 64; // hull faces tried as a box axis, largest first
constexpr std::size_t kMaxCutCandidates = 32;   // planes at concave edges tried per cut, largest first
constexpr double kPlaneTolerance = 1e-9;        // of the part's size: hull triangles in one plane, points on a plane

double polygonArea(const std::vector<Vec3>& p) {
    Vec3 s;
    for (std::size_t i = 1; i + 1 < p.size(); ++i) s += cross(p[i] - p[0], p[i + 1] - p[0]);
    return 0.5 * length(s);
}

// An orthonormal basis (u, w) of the plane with normal n, u × w = n.
void planeBasis(const Vec3& n, Vec3& u, Vec3& w) {
    const Vec3 helper = std::abs(n.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    u = normalize(cross(helper, n));
    w = cross(n, u);
}

// The 2-D convex hull's points, counter-clockwise.
std::vector<std::array<double, 2>> convexHull2d(const std::vector<std::array<double, 2>>& points) {
    std::vector<std::array<double, 2>> hull;
    for (std::size_t i : detail::convexHull2d(points)) hull.push_back(points[i]);
    return hull;
}

double diagonal(const std::vector<Vec3>& points) {
    Vec3 lo(1e300, 1e300, 1e300), hi(-1e300, -1e300, -1e300);
    for (const Vec3& p : points)
        for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
    return points.empty() ? 0 : length(hi - lo);
}

// ---- Convex polytopes as face polygons, for the volume of a set of planes ----

struct Face {
    Vec3 normal; // outward, unit
    double offset = 0;
    std::vector<Vec3> polygon;
};
using Polytope = std::vector<Face>;

Polytope boxPolytope(const Box& b) {
    Polytope p;
    for (int i = 0; i < 3; ++i)
        for (double s : {1.0, -1.0}) {
            const int j = (i + 1) % 3, k = (i + 2) % 3;
            const Vec3 n = b.axes[i] * s;
            const Vec3 c = b.centre + n * b.halfExtents[i];
            const Vec3 ej = b.axes[j] * b.halfExtents[j], ek = b.axes[k] * b.halfExtents[k];
            p.push_back({n, dot(n, b.centre) + b.halfExtents[i], {c - ej - ek, c + ej - ek, c + ej + ek, c - ej + ek}});
        }
    return p;
}

// The polytope cut by {x : n·x ≤ d}; points within `eps` of the plane count
// as on it. Unchanged when no vertex lies beyond the plane.
Polytope clipPolytope(const Polytope& poly, const Vec3& n, double d, double eps, bool& changed) {
    changed = false;
    for (const Face& f : poly)
        for (const Vec3& v : f.polygon)
            if (dot(n, v) - d > eps) changed = true;
    if (!changed) return poly;
    Polytope out;
    std::vector<Vec3> onPlane;
    for (const Face& f : poly) {
        std::vector<Vec3> kept;
        const std::size_t m = f.polygon.size();
        for (std::size_t i = 0; i < m; ++i) {
            const Vec3& p = f.polygon[i];
            const Vec3& q = f.polygon[(i + 1) % m];
            const double sp = dot(n, p) - d, sq = dot(n, q) - d;
            if (sp <= eps) {
                kept.push_back(p);
                if (sp >= -eps) onPlane.push_back(p);
            }
            if ((sp < -eps && sq > eps) || (sp > eps && sq < -eps)) {
                const Vec3 x = p + (q - p) * (sp / (sp - sq));
                kept.push_back(x);
                onPlane.push_back(x);
            }
        }
        if (kept.size() >= 3 && polygonArea(kept) > eps * eps) out.push_back({f.normal, f.offset, std::move(kept)});
    }
    Vec3 u, w;
    planeBasis(n, u, w);
    std::vector<std::array<double, 2>> flat;
    for (const Vec3& p : onPlane) flat.push_back({dot(p, u), dot(p, w)});
    const std::vector<std::array<double, 2>> cap = convexHull2d(flat);
    if (cap.size() >= 3) {
        std::vector<Vec3> polygon;
        for (const auto& q : cap) polygon.push_back(u * q[0] + w * q[1] + n * d);
        out.push_back({n, d, std::move(polygon)});
    }
    return out;
}

double polytopeVolume(const Polytope& poly) {
    if (poly.empty()) return 0;
    const Vec3 ref = poly.front().polygon.front();
    double v = 0;
    for (const Face& f : poly) v += (f.offset - dot(f.normal, ref)) * polygonArea(f.polygon) / 3;
    return v;
}

// ---- Fitting one convex piece to a point set ----

struct Plane {
    Vec3 normal;
    double offset = 0, area = 0;
};

// The hull's triangles grouped by plane (first-seen order); each plane's
// offset is the largest n·v over the hull's vertices, so it bounds them all.
std::vector<Plane> hullPlanes(const detail::ConvexHull3& hull, double size) {
    std::vector<Plane> planes;
    std::vector<Vec3> sums;
    for (const Tri& t : hull.triangles) {
        const Vec3 c = cross(t[1] - t[0], t[2] - t[0]);
        const double twiceArea = length(c);
        if (!(twiceArea > 0)) continue;
        const Vec3 n = c / twiceArea;
        const double d = dot(n, t[0]);
        std::size_t g = 0;
        while (g < planes.size() &&
               !(dot(planes[g].normal, n) > 1 - 1e-12 && std::abs(planes[g].offset - d) <= kPlaneTolerance * size))
            ++g;
        if (g == planes.size()) planes.push_back({n, d, 0}), sums.push_back({});
        planes[g].area += 0.5 * twiceArea;
        sums[g] += c;
    }
    for (std::size_t g = 0; g < planes.size(); ++g) {
        planes[g].normal = normalize(sums[g]);
        double d = -1e300;
        for (const Vec3& v : hull.vertices) d = std::max(d, dot(planes[g].normal, v));
        planes[g].offset = d;
    }
    return planes;
}

double hullVolume(const detail::ConvexHull3& hull) {
    if (hull.triangles.empty()) return 0;
    const Vec3 ref = hull.vertices.front();
    double v = 0;
    for (const Tri& t : hull.triangles) v += dot(t[0] - ref, cross(t[1] - ref, t[2] - ref)) / 6;
    return v;
}

// The box with these axes (orthonormal, right-handed) that just holds the points.
Box boxOnAxes(const Vec3& a0, const Vec3& a1, const Vec3& a2, const std::vector<Vec3>& points) {
    Box b;
    b.axes[0] = a0, b.axes[1] = a1, b.axes[2] = a2;
    for (int i = 0; i < 3; ++i) {
        double lo = 1e300, hi = -1e300;
        for (const Vec3& p : points) lo = std::min(lo, dot(b.axes[i], p)), hi = std::max(hi, dot(b.axes[i], p));
        b.centre += b.axes[i] * (0.5 * (lo + hi));
        b.halfExtents[i] = 0.5 * (hi - lo);
    }
    return b;
}

double boxVolume(const Box& b) { return 8 * b.halfExtents.x * b.halfExtents.y * b.halfExtents.z; }

// The least-volume box among: the axis-aligned one, and for each of the
// largest hull faces, the box with that face's normal as an axis and the
// least-area rectangle of the hull projected on the face (its sides along a
// projected hull edge, which is where the least-area rectangle lies).
Box bestBox(const std::vector<Vec3>& vertices, const std::vector<Plane>& planes) {
    Box best = boxOnAxes({1, 0, 0}, {0, 1, 0}, {0, 0, 1}, vertices);
    double bestVolume = boxVolume(best);
    std::vector<std::size_t> order(planes.size());
    std::iota(order.begin(), order.end(), std::size_t(0));
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return planes[a].area > planes[b].area; });
    if (order.size() > kMaxBoxOrientations) order.resize(kMaxBoxOrientations);
    for (std::size_t index : order) {
        const Vec3 n = planes[index].normal;
        Vec3 u, w;
        planeBasis(n, u, w);
        std::vector<std::array<double, 2>> flat;
        for (const Vec3& v : vertices) flat.push_back({dot(v, u), dot(v, w)});
        const std::vector<std::array<double, 2>> hull = convexHull2d(flat);
        double bestArea = 1e300;
        Vec3 side;
        for (std::size_t i = 0; i < hull.size(); ++i) {
            const auto& p = hull[i];
            const auto& q = hull[(i + 1) % hull.size()];
            double ex = q[0] - p[0], ey = q[1] - p[1];
            const double l = std::hypot(ex, ey);
            if (!(l > 0)) continue;
            ex /= l, ey /= l;
            double lo0 = 1e300, hi0 = -1e300, lo1 = 1e300, hi1 = -1e300;
            for (const auto& h : hull) {
                const double s = h[0] * ex + h[1] * ey, t = -h[0] * ey + h[1] * ex;
                lo0 = std::min(lo0, s), hi0 = std::max(hi0, s), lo1 = std::min(lo1, t), hi1 = std::max(hi1, t);
            }
            const double area = (hi0 - lo0) * (hi1 - lo1);
            if (area < bestArea) bestArea = area, side = normalize(u * ex + w * ey);
        }
        if (bestArea == 1e300) continue;
        const Box b = boxOnAxes(n, side, cross(n, side), vertices);
        const double volume = boxVolume(b);
        if (volume < bestVolume * (1 - 1e-12)) best = b, bestVolume = volume;
    }
    return best;
}

struct PieceFit {
    Method method = Method::None;
    Box box;
    OccluderProxy::Sphere sphere;
    OccluderProxy::Hull hull;
    double volume = 0;   // of the piece
    std::string why;     // None: the errors of what was tried
};

// One convex piece holding `points` (the extreme points of a part of volume
// `volume` > 0 and volume centroid `centroid`).
PieceFit fitPiece(const std::vector<Vec3>& points, double volume, const Vec3& centroid) {
    PieceFit fit;
    const detail::ConvexHull3 hull = detail::convexHull3(points);
    if (hull.vertices.empty()) {
        fit.why = "its points span no volume";
        return fit;
    }
    const double size = diagonal(hull.vertices);
    const std::vector<Plane> planes = hullPlanes(hull, size);
    double radius = 0;
    for (const Vec3& v : hull.vertices) radius = std::max(radius, length(v - centroid));
    const double sphereVolume = 4.0 / 3.0 * kPi * radius * radius * radius;
    const Box box = bestBox(hull.vertices, planes);
    const double boxVol = boxVolume(box);
    const double sphereError = sphereVolume / volume - 1, boxError = boxVol / volume - 1;
    if (std::min(sphereError, boxError) <= kMaxOccluderFitError) {
        if (sphereError < boxError) {
            fit.method = Method::Sphere;
            fit.sphere = {centroid, radius};
            fit.volume = sphereVolume;
        } else {
            fit.method = Method::Box;
            fit.box = box;
            fit.volume = boxVol;
        }
        return fit;
    }
    // The hull: the box cut by the hull's planes, all of them when they are
    // few, else greedily the one that removes the most volume.
    const double eps = kPlaneTolerance * size;
    Polytope poly = boxPolytope(box);
    bool changed = false;
    if (planes.size() <= std::size_t(kMaxHullPlanes)) {
        for (const Plane& p : planes) poly = clipPolytope(poly, p.normal, p.offset, eps, changed);
    } else {
        double current = polytopeVolume(poly);
        while (poly.size() < std::size_t(kMaxHullPlanes)) {
            double bestVolume = current;
            std::size_t best = planes.size();
            for (std::size_t i = 0; i < planes.size(); ++i) {
                const Polytope cut = clipPolytope(poly, planes[i].normal, planes[i].offset, eps, changed);
                if (!changed || cut.size() > std::size_t(kMaxHullPlanes)) continue;
                const double v = polytopeVolume(cut);
                if (v < bestVolume) bestVolume = v, best = i;
            }
            if (best == planes.size() || !(bestVolume < current * (1 - 1e-12))) break;
            poly = clipPolytope(poly, planes[best].normal, planes[best].offset, eps, changed);
            current = bestVolume;
        }
    }
    const double hullVol = polytopeVolume(poly);
    const double hullError = hullVol / volume - 1;
    if (poly.size() >= 4 && poly.size() <= std::size_t(kMaxHullPlanes) && hullError <= kMaxOccluderFitError) {
        fit.method = Method::Hull;
        for (const Face& f : poly) fit.hull.normals.push_back(f.normal), fit.hull.offsets.push_back(f.offset);
        fit.volume = hullVol;
        return fit;
    }
    fit.why = "fit errors: sphere " + formatNumber(sphereError, 3) + ", box " + formatNumber(boxError, 3) + ", hull of " +
              std::to_string(std::min(planes.size(), std::size_t(kMaxHullPlanes))) + " planes " +
              formatNumber(hullError, 3);
    return fit;
}

// ---- Parts of a closed mesh cut by planes ----

// A closed surface as a sum of oriented triangles: the mesh's own triangles
// clipped by half-spaces, and fans closing each cut. The fans may overlap
// and reach outside the cut (signed, only their sum matters, as for volume).
struct Part {
    std::vector<Tri> surface; // pieces of the mesh's triangles: their vertices are the part's extreme points
    std::vector<Tri> caps;
    std::vector<std::pair<Vec3, double>> cuts; // the half-spaces n·x ≤ d that made it
};

void partVolume(const Part& part, double& volume, Vec3& centroid) {
    volume = 0;
    centroid = Vec3();
    if (part.surface.empty()) return;
    const Vec3 ref = part.surface.front()[0];
    for (const auto* list : {&part.surface, &part.caps})
        for (const Tri& t : *list) {
            const double v = dot(t[0] - ref, cross(t[1] - ref, t[2] - ref)) / 6;
            volume += v;
            centroid += (ref + t[0] + t[1] + t[2]) * (v / 4);
        }
    if (volume > 0) centroid = centroid / volume;
}

// The points whose hull holds the part: its surface's vertices, and where
// three cuts meet inside the mesh's box, that point (a corner the surface
// does not reach).
std::vector<Vec3> partPoints(const Part& part, const Vec3& lo, const Vec3& hi, double eps) {
    std::vector<Vec3> points;
    for (const Tri& t : part.surface) points.insert(points.end(), t.begin(), t.end());
    const std::size_t k = part.cuts.size();
    for (std::size_t a = 0; a < k; ++a)
        for (std::size_t b = a + 1; b < k; ++b)
            for (std::size_t c = b + 1; c < k; ++c) {
                const Vec3 &na = part.cuts[a].first, &nb = part.cuts[b].first, &nc = part.cuts[c].first;
                const double det = dot(na, cross(nb, nc));
                if (std::abs(det) < 1e-9) continue;
                const Vec3 x = (cross(nb, nc) * part.cuts[a].second + cross(nc, na) * part.cuts[b].second +
                                cross(na, nb) * part.cuts[c].second) /
                               det;
                bool inside = true;
                for (int i = 0; i < 3; ++i) inside = inside && x[i] >= lo[i] - eps && x[i] <= hi[i] + eps;
                for (const auto& cut : part.cuts) inside = inside && dot(cut.first, x) - cut.second <= eps;
                if (inside) points.push_back(x);
            }
    std::sort(points.begin(), points.end(), [](const Vec3& p, const Vec3& q) {
        return std::array<double, 3>{p.x, p.y, p.z} < std::array<double, 3>{q.x, q.y, q.z};
    });
    points.erase(std::unique(points.begin(), points.end()), points.end());
    return points;
}

bool lexLess(const Vec3& p, const Vec3& q) {
    return std::array<double, 3>{p.x, p.y, p.z} < std::array<double, 3>{q.x, q.y, q.z};
}

// The part on the side n·x ≤ d. Signs are exact (no tolerance) and the
// crossing point of an edge is computed from its endpoints in one fixed
// order, so the two sides of a cut and the two triangles of an edge agree
// bit for bit and each side stays a closed surface.
Part clipPart(const Part& part, const Vec3& n, double d) {
    Part out;
    out.cuts = part.cuts;
    out.cuts.push_back({n, d});
    std::vector<std::pair<Vec3, Vec3>> onPlane; // directed edges of kept pieces lying in the plane
    auto clipList = [&](const std::vector<Tri>& in, std::vector<Tri>& kept) {
        for (const Tri& t : in) {
            const double s[3] = {dot(n, t[0]) - d, dot(n, t[1]) - d, dot(n, t[2]) - d};
            if (s[0] == 0 && s[1] == 0 && s[2] == 0) {
                // In the plane: it bounds the side it faces away from.
                if (dot(cross(t[1] - t[0], t[2] - t[0]), n) > 0) {
                    kept.push_back(t);
                    for (int i = 0; i < 3; ++i) onPlane.push_back({t[i], t[(i + 1) % 3]});
                }
                continue;
            }
            std::vector<Vec3> poly;
            std::vector<char> flat;
            for (int i = 0; i < 3; ++i) {
                const int j = (i + 1) % 3;
                if (s[i] <= 0) poly.push_back(t[i]), flat.push_back(s[i] == 0);
                if ((s[i] < 0 && s[j] > 0) || (s[i] > 0 && s[j] < 0)) {
                    const bool forward = lexLess(t[i], t[j]);
                    const Vec3& a = forward ? t[i] : t[j];
                    const Vec3& b = forward ? t[j] : t[i];
                    const double sa = forward ? s[i] : s[j], sb = forward ? s[j] : s[i];
                    poly.push_back(a + (b - a) * (sa / (sa - sb)));
                    flat.push_back(1);
                }
            }
            if (poly.size() < 3) continue;
            for (std::size_t i = 1; i + 1 < poly.size(); ++i) kept.push_back({poly[0], poly[i], poly[i + 1]});
            for (std::size_t i = 0; i < poly.size(); ++i) {
                const std::size_t j = (i + 1) % poly.size();
                if (flat[i] && flat[j]) onPlane.push_back({poly[i], poly[j]});
            }
        }
    };
    clipList(part.surface, out.surface);
    clipList(part.caps, out.caps);
    if (out.surface.empty()) return out;
    const Vec3 c = out.surface.front()[0];
    const Vec3 apex = c - n * (dot(n, c) - d);
    for (const auto& [a, b] : onPlane) out.caps.push_back({apex, b, a});
    return out;
}

// Planes of faces at concave edges (where the neighbour across the edge
// rises above the face's plane): where a cut makes a part more convex.
// Largest total face area first, then first seen.
std::vector<Plane> concavePlanes(const Object& object, const std::vector<std::uint32_t>& triangles, double size) {
    std::map<std::pair<std::uint32_t, std::uint32_t>, std::vector<std::uint32_t>> byEdge; // directed edge → triangles
    for (std::uint32_t t : triangles)
        for (int i = 0; i < 3; ++i) byEdge[{object.triangles[t][i], object.triangles[t][(i + 1) % 3]}].push_back(t);
    std::vector<Plane> planes;
    auto add = [&](std::uint32_t t) {
        const auto& tri = object.triangles[t];
        const Vec3 a = object.positions[tri[0]], b = object.positions[tri[1]], c = object.positions[tri[2]];
        const Vec3 cr = cross(b - a, c - a);
        if (!(length(cr) > 0)) return;
        const Vec3 n = normalize(cr);
        const double d = dot(n, a);
        for (Plane& p : planes)
            if (dot(p.normal, n) > 1 - 1e-12 && std::abs(p.offset - d) <= kPlaneTolerance * size) {
                p.area += 0.5 * length(cr);
                return;
            }
        planes.push_back({n, d, 0.5 * length(cr)});
    };
    std::vector<char> added(object.triangles.size(), 0);
    for (std::uint32_t t : triangles) {
        const auto& tri = object.triangles[t];
        const Vec3 a = object.positions[tri[0]], b = object.positions[tri[1]], c = object.positions[tri[2]];
        const Vec3 n = cross(b - a, c - a);
        if (!(length(n) > 0)) continue;
        for (int i = 0; i < 3; ++i) {
            auto it = byEdge.find({tri[(i + 1) % 3], tri[i]});
            if (it == byEdge.end()) continue;
            for (std::uint32_t u : it->second) {
                const auto& other = object.triangles[u];
                for (std::uint32_t v : other) {
                    if (v == tri[0] || v == tri[1] || v == tri[2]) continue;
                    if (dot(normalize(n), object.positions[v] - a) > kPlaneTolerance * size) {
                        if (!added[t]) add(t), added[t] = 1;
                        if (!added[u]) add(u), added[u] = 1;
                    }
                }
            }
        }
    }
    std::stable_sort(planes.begin(), planes.end(), [](const Plane& a, const Plane& b) { return a.area > b.area; });
    if (planes.size() > kMaxCutCandidates) planes.resize(kMaxCutCandidates);
    return planes;
}

void addPiece(OccluderProxy& proxy, const PieceFit& fit) {
    if (fit.method == Method::Box) proxy.boxes.push_back(fit.box);
    if (fit.method == Method::Sphere) proxy.spheres.push_back(fit.sphere);
    if (fit.method == Method::Hull) proxy.hulls.push_back(fit.hull);
}

OccluderProxy none(const std::string& reason) {
    OccluderProxy p;
    p.reason = reason;
    return p;
}

} // namespace

OccluderProxy fitOccluderProxy(const Object& object) {
    // Closed: every edge used as often in one direction as in the other.
    std::map<std::pair<std::uint32_t, std::uint32_t>, int> balance;
    for (const Triangle& t : object.triangles)
        for (int i = 0; i < 3; ++i) {
            const std::uint32_t a = t[i], b = t[(i + 1) % 3];
            if (a != b) balance[std::minmax(a, b)] += a < b ? 1 : -1;
        }
    const auto open = std::count_if(balance.begin(), balance.end(), [](const auto& e) { return e.second != 0; });
    if (open > 0) return none("not closed (" + std::to_string(open) + " open or inconsistently wound edges)");
    if (object.triangles.empty()) return none("no triangles");
    if (object.triangles.size() > kMaxOccluderProxyTriangles)
        return none(std::to_string(object.triangles.size()) + " triangles, more than " +
                    std::to_string(kMaxOccluderProxyTriangles) + ": no proxy fitted");

    // Connected components (triangles sharing vertices), in first-triangle order.
    std::vector<std::uint32_t> parent(object.positions.size());
    std::iota(parent.begin(), parent.end(), 0u);
    auto find = [&](std::uint32_t v) {
        while (parent[v] != v) v = parent[v] = parent[parent[v]];
        return v;
    };
    for (const Triangle& t : object.triangles)
        for (int i = 1; i < 3; ++i) {
            const std::uint32_t a = find(t[0]), b = find(t[i]);
            if (a != b) parent[std::max(a, b)] = std::min(a, b);
        }
    std::map<std::uint32_t, std::size_t> componentOf;
    std::vector<std::vector<std::uint32_t>> components;
    for (std::uint32_t t = 0; t < object.triangles.size(); ++t) {
        const auto [it, inserted] = componentOf.emplace(find(object.triangles[t][0]), components.size());
        if (inserted) components.emplace_back();
        components[it->second].push_back(t);
    }

    std::vector<Vec3> all;
    for (const Triangle& t : object.triangles)
        for (std::uint32_t v : t) all.push_back(object.positions[v]);
    const double size = diagonal(all);
    Vec3 lo(1e300, 1e300, 1e300), hi(-1e300, -1e300, -1e300);
    for (const Vec3& p : all)
        for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
    const double eps = kPlaneTolerance * size;

    std::vector<Part> parts(components.size());
    double volume = 0;
    Vec3 centroid;
    for (std::size_t c = 0; c < components.size(); ++c) {
        for (std::uint32_t t : components[c]) {
            const Triangle& tri = object.triangles[t];
            parts[c].surface.push_back({object.positions[tri[0]], object.positions[tri[1]], object.positions[tri[2]]});
        }
        double v = 0;
        Vec3 g;
        partVolume(parts[c], v, g);
        if (!(v > 1e-12 * size * size * size))
            return none("encloses no volume (component " + std::to_string(c + 1) + " of " +
                        std::to_string(components.size()) + " is flat or faces inward)");
        volume += v;
        centroid += g * v;
    }
    centroid = centroid / volume;

    OccluderProxy proxy;
    std::string wholeWhy;
    {
        std::sort(all.begin(), all.end(), lexLess);
        all.erase(std::unique(all.begin(), all.end()), all.end());
        const PieceFit whole = fitPiece(all, volume, centroid);
        if (whole.method != Method::None) {
            proxy.method = whole.method;
            addPiece(proxy, whole);
            proxy.fitError = std::max(0.0, whole.volume / volume - 1);
            return proxy;
        }
        wholeWhy = whole.why;
    }

    if (object.triangles.size() > kMaxDecompositionTriangles)
        return none("not near-convex (as one piece: " + wholeWhy + "); decomposition is tried up to " +
                    std::to_string(kMaxDecompositionTriangles) + " triangles, it has " +
                    std::to_string(object.triangles.size()));
    // Decomposition: components, cut at concave edges until every part fits a piece.
    const std::string tooMany = "not near-convex (as one piece: " + wholeWhy + ") and needs more than " +
                                std::to_string(kMaxOccluderProxyPieces) + " convex pieces";
    std::vector<PieceFit> pieces;
    std::deque<std::pair<Part, std::size_t>> queue; // part, its component
    for (std::size_t c = 0; c < parts.size(); ++c) queue.push_back({std::move(parts[c]), c});
    if (queue.size() > std::size_t(kMaxOccluderProxyPieces)) return none(tooMany);
    std::map<std::size_t, std::vector<Plane>> candidates;
    while (!queue.empty()) {
        auto [part, c] = std::move(queue.front());
        queue.pop_front();
        double v = 0;
        Vec3 g;
        partVolume(part, v, g);
        const PieceFit fit = fitPiece(partPoints(part, lo, hi, eps), v, g);
        if (fit.method != Method::None) {
            pieces.push_back(fit);
            continue;
        }
        if (pieces.size() + queue.size() + 2 > std::size_t(kMaxOccluderProxyPieces)) return none(tooMany);
        auto found = candidates.find(c);
        if (found == candidates.end()) found = candidates.emplace(c, concavePlanes(object, components[c], size)).first;
        double bestScore = 1e300;
        std::pair<Part, Part> best;
        for (const Plane& plane : found->second) {
            Part below = clipPart(part, plane.normal, plane.offset);
            Part above = clipPart(part, -plane.normal, -plane.offset);
            double vb = 0, va = 0;
            Vec3 gb, ga;
            partVolume(below, vb, gb);
            partVolume(above, va, ga);
            if (!(vb > 1e-6 * v) || !(va > 1e-6 * v)) continue; // the plane does not divide this part
            const double score = hullVolume(detail::convexHull3(partPoints(below, lo, hi, eps))) +
                                 hullVolume(detail::convexHull3(partPoints(above, lo, hi, eps)));
            if (score < bestScore) bestScore = score, best = {std::move(below), std::move(above)};
        }
        if (bestScore == 1e300)
            return none("a part of component " + std::to_string(c + 1) + " fits no piece (" + fit.why +
                        ") and has no concave edge to cut at");
        queue.push_front({std::move(best.second), c});
        queue.push_front({std::move(best.first), c});
    }
    double piecesVolume = 0;
    for (const PieceFit& p : pieces) piecesVolume += p.volume, addPiece(proxy, p);
    proxy.method = pieces.size() == 1 ? pieces.front().method : Method::Decomposition;
    proxy.fitError = std::max(0.0, piecesVolume / volume - 1);
    if (proxy.fitError > kMaxOccluderFitError)
        return none("its pieces' fit error " + formatNumber(proxy.fitError, 3) + " is above " +
                    formatNumber(kMaxOccluderFitError));
    if (const std::string problem = checkOccluderProxy(proxy); !problem.empty())
        return none("the fitted pieces break format/SPEC.md §6.9: " + problem);
    return proxy;
}

} // namespace haze::scene
