// Shadows of convex occluder proxies on light polygons (occluder_clip.h).
#include "haze/format/occluder_clip.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include "haze/format/error.h"

namespace haze::lobe {
namespace {

constexpr double kPi = std::numbers::pi;

template <class V> struct ScalarOf;
template <> struct ScalarOf<Vec3> { using type = double; };
template <> struct ScalarOf<Vec3f> { using type = float; };
template <class V> using Scalar = typename ScalarOf<V>::type;

/// Occluders of one side of a light that may shadow one point at once (a
/// straddling sphere counts twice); prepareOccluders refuses more.
constexpr int kMaxSilhouettes = 16;

std::string formatNumber(double v) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%.9g", v);
    return buffer;
}

// ---------------------------------------------------------------------------
// Polytopes from planes.

bool solve3(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& rhs, Vec3& out) {
    const double det = dot(a, cross(b, c));
    if (std::abs(det) < 1e-12)
        return false;
    // Cramer with the rows a, b, c.
    out = (cross(b, c) * rhs.x + cross(c, a) * rhs.y + cross(a, b) * rhs.z) / det;
    return true;
}

// Builds the polytope; returns an empty string on success, else what is wrong.
std::string buildPolytope(std::span<const Plane> input, ConvexPolytope& out) {
    const int n = int(input.size());
    if (n < 4)
        return "has " + std::to_string(n) + " planes (a bounded polytope needs at least 4)";
    if (n > 32)
        return "has " + std::to_string(n) + " planes (at most 32 accepted)";
    std::vector<Vec3> normals(input.size());
    std::vector<double> offsets(input.size());
    for (int i = 0; i < n; ++i) {
        const double len = length(input[std::size_t(i)].normal);
        if (!(len > 0) || !std::isfinite(len) || !std::isfinite(input[std::size_t(i)].offset))
            return "plane " + std::to_string(i) + " has a zero or non-finite normal";
        normals[std::size_t(i)] = input[std::size_t(i)].normal / len;
        offsets[std::size_t(i)] = input[std::size_t(i)].offset / len;
    }
    double scale = 0;
    for (double o : offsets)
        scale = std::max(scale, std::abs(o));
    const double tolerance = 1e-9 * std::max(1.0, scale);
    struct Vertex {
        Vec3 p;
        std::uint32_t planes;
    };
    std::vector<Vertex> vertices;
    for (int i = 0; i < n; ++i)
        for (int j = i + 1; j < n; ++j)
            for (int k = j + 1; k < n; ++k) {
                Vec3 p;
                if (!solve3(normals[std::size_t(i)], normals[std::size_t(j)], normals[std::size_t(k)],
                            Vec3(offsets[std::size_t(i)], offsets[std::size_t(j)], offsets[std::size_t(k)]),
                            p))
                    continue;
                bool inside = true;
                std::uint32_t on = 0;
                for (int l = 0; l < n && inside; ++l) {
                    const double d = dot(normals[std::size_t(l)], p) - offsets[std::size_t(l)];
                    if (d > tolerance)
                        inside = false;
                    if (std::abs(d) <= tolerance)
                        on |= std::uint32_t(1) << l;
                }
                if (!inside)
                    continue;
                bool merged = false;
                for (Vertex& v : vertices)
                    if (length(v.p - p) <= 10 * tolerance) {
                        v.planes |= on;
                        merged = true;
                        break;
                    }
                if (!merged)
                    vertices.push_back({p, on});
            }
    if (vertices.size() < 4)
        return "is empty or unbounded (" + std::to_string(vertices.size()) + " vertices)";
    // Faces: planes touched by at least 3 vertices; the others are redundant.
    std::vector<int> faceOf(std::size_t(n), -1);
    out = ConvexPolytope{};
    for (int i = 0; i < n; ++i) {
        int count = 0;
        for (const Vertex& v : vertices)
            count += (v.planes >> i) & 1;
        if (count < 3)
            continue;
        if (out.planeCount == kMaxPolytopePlanes)
            return "has more than " + std::to_string(kMaxPolytopePlanes) + " faces";
        faceOf[std::size_t(i)] = out.planeCount;
        out.normals[std::size_t(out.planeCount)] = normals[std::size_t(i)];
        out.offsets[std::size_t(out.planeCount)] = offsets[std::size_t(i)];
        ++out.planeCount;
    }
    if (int(vertices.size()) > kMaxPolytopeVertices)
        return "has " + std::to_string(vertices.size()) + " vertices (at most " +
               std::to_string(kMaxPolytopeVertices) + ")";
    std::vector<std::uint32_t> faceMask(vertices.size(), 0);
    for (std::size_t v = 0; v < vertices.size(); ++v) {
        out.vertices[v] = vertices[v].p;
        for (int i = 0; i < n; ++i)
            if (faceOf[std::size_t(i)] >= 0 && ((vertices[v].planes >> i) & 1))
                faceMask[v] |= std::uint32_t(1) << faceOf[std::size_t(i)];
    }
    out.vertexCount = int(vertices.size());
    // Edges: face pairs sharing at least two vertices (the two farthest apart).
    for (int f0 = 0; f0 < out.planeCount; ++f0)
        for (int f1 = f0 + 1; f1 < out.planeCount; ++f1) {
            const std::uint32_t both = (std::uint32_t(1) << f0) | (std::uint32_t(1) << f1);
            std::vector<int> shared;
            for (int v = 0; v < out.vertexCount; ++v)
                if ((faceMask[std::size_t(v)] & both) == both)
                    shared.push_back(v);
            if (shared.size() < 2)
                continue;
            int a = shared[0], b = shared[1];
            double best = -1;
            for (std::size_t s = 0; s < shared.size(); ++s)
                for (std::size_t t = s + 1; t < shared.size(); ++t) {
                    const double d =
                        length(out.vertices[std::size_t(shared[s])] - out.vertices[std::size_t(shared[t])]);
                    if (d > best)
                        best = d, a = shared[s], b = shared[t];
                }
            if (!(best > 10 * tolerance))
                continue;
            if (out.edgeCount == kMaxPolytopeEdges)
                return "has too many edges";
            out.edges[std::size_t(out.edgeCount++)] = {std::uint8_t(a), std::uint8_t(b), std::uint8_t(f0),
                                                       std::uint8_t(f1)};
        }
    // Euler's formula holds for a bounded convex polytope and fails when a face
    // is open (unbounded) or the structure degenerate.
    if (out.vertexCount - out.edgeCount + out.planeCount != 2)
        return "is unbounded or degenerate (V − E + F = " +
               std::to_string(out.vertexCount - out.edgeCount + out.planeCount) + ")";
    Vec3 mean;
    for (int v = 0; v < out.vertexCount; ++v)
        mean += out.vertices[std::size_t(v)];
    out.interior = mean / double(out.vertexCount);
    for (int v = 0; v < out.vertexCount; ++v)
        out.boundRadius = std::max(out.boundRadius, length(out.vertices[std::size_t(v)] - out.interior));
    for (int f = 0; f < out.planeCount; ++f)
        if (!(dot(out.normals[std::size_t(f)], out.interior) - out.offsets[std::size_t(f)] < -tolerance))
            return "is flat (no interior)";
    return {};
}

std::vector<Plane> planesOf(const ConvexPolytope& p) {
    std::vector<Plane> planes;
    for (int f = 0; f < p.planeCount; ++f)
        planes.push_back({p.normals[std::size_t(f)], p.offsets[std::size_t(f)]});
    return planes;
}

// ---------------------------------------------------------------------------
// Per-point silhouettes.

// The unit circle at the 32 polygon vertices' azimuths.
struct CircleTable {
    std::array<double, kCircleVertices> cosPsi{}, sinPsi{};
    CircleTable() {
        for (int k = 0; k < kCircleVertices; ++k) {
            cosPsi[std::size_t(k)] = std::cos(2 * kPi * k / kCircleVertices);
            sinPsi[std::size_t(k)] = std::sin(2 * kPi * k / kCircleVertices);
        }
    }
};
const CircleTable& circleTable() {
    static const CircleTable table;
    return table;
}

// A unit vector e1 ⊥ a (Duff et al. 2017, "Building an orthonormal basis, revisited").
template <class V> V perpendicular(const V& a) {
    using T = Scalar<V>;
    const T sign = std::copysign(T(1), a.z);
    const T k = -1 / (sign + a.z);
    return V(1 + sign * a.x * a.x * k, sign * a.x * a.y * k, -sign * a.x);
}

template <class V> struct Silhouette {
    using T = Scalar<V>;
    enum class Kind : std::uint8_t { kHalfSpaces, kCap, kPolygon };
    Kind kind = Kind::kHalfSpaces;
    int count = 0;
    std::array<V, kMaxPolytopeEdges> planes; // kHalfSpaces: m·ω ≥ 0 (not zeroed: per-point use)
    V axis;                                  // kCap
    T cosA = 0, sinA = 0;
    V center; // kCap: the sphere (for the exact cap integral)
    T radius = 0;
    SphericalPolygonT<V> polygon; // kPolygon
};

// The cap's 32-gon with the cap's solid angle: each sector's spherical
// triangle (apex angle Δψ, legs α') has the area E = (1 − cos α)Δψ of the cap
// sector when τ = tan²(α'/2) = tan(E/2)/(sin Δψ − tan(E/2) cos Δψ) (from
// tan(E/2) = τ sin Δψ/(1 + τ cos Δψ) for an isosceles spherical triangle).
template <class V> void capPolygon(const V& axis, Scalar<V> cosA, Scalar<V> sinA, SphericalPolygonT<V>& out) {
    using T = Scalar<V>;
    const CircleTable& circle = circleTable();
    const T dPsi = T(2 * kPi / kCircleVertices);
    const T e = sinA * sinA / (1 + cosA) * dPsi; // (1 − cos α)Δψ without cancellation
    const T te = std::tan(e / 2);
    const T tau = te / (std::sin(dPsi) - te * std::cos(dPsi));
    const T ca = (1 - tau) / (1 + tau), sa = 2 * std::sqrt(tau) / (1 + tau);
    const V e1 = perpendicular(axis);
    const V e2 = cross(axis, e1);
    for (int k = 0; k < kCircleVertices; ++k)
        out.dirs[std::size_t(k)] =
            axis * ca + (e1 * T(circle.cosPsi[std::size_t(k)]) + e2 * T(circle.sinPsi[std::size_t(k)])) * sa;
    out.count = kCircleVertices;
}

// The silhouette of a disc (centre, radius, unit normal) from x: the 32-gon
// with its vertices on the circle of radius r·√(2π/(32 sin(2π/32))), which
// has the disc's area, as directions from x, positively oriented.
template <class V>
void discPolygon(const V& center, Scalar<V> radius, const V& normal, const V& x, SphericalPolygonT<V>& out) {
    using T = Scalar<V>;
    const CircleTable& circle = circleTable();
    const T grow = T(std::sqrt(2 * kPi / (kCircleVertices * std::sin(2 * kPi / kCircleVertices))));
    const V f1 = perpendicular(normal);
    const V f2 = cross(normal, f1);
    for (int k = 0; k < kCircleVertices; ++k) {
        const V p = center +
                    (f1 * T(circle.cosPsi[std::size_t(k)]) + f2 * T(circle.sinPsi[std::size_t(k)])) *
                        (radius * grow) -
                    x;
        out.dirs[std::size_t(k)] = p / std::sqrt(dot(p, p));
    }
    out.count = kCircleVertices;
    // Counter-clockwise about the normal, so clockwise seen from outside the
    // unit sphere when x is on the normal's side: reverse then.
    if (dot(normal, x - center) > 0)
        std::reverse(out.dirs.begin(), out.dirs.begin() + kCircleVertices);
}

// Appends the silhouettes of one occluder from x; returns false when x is
// inside it (everything blocked).
template <class V> bool silhouettes(const OccluderT<V>& o, const V& x, Silhouette<V>* out, int& count) {
    using T = Scalar<V>;
    using Kind = typename OccluderT<V>::Kind;
    if (o.kind == Kind::kPolytope) {
        const ConvexPolytopeT<V>& p = o.polytope;
        std::uint32_t front = 0;
        for (int f = 0; f < p.planeCount; ++f)
            if (dot(p.normals[std::size_t(f)], x) - p.offsets[std::size_t(f)] > 0)
                front |= std::uint32_t(1) << f;
        if (front == 0)
            return false;
        Silhouette<V>& s = out[count++];
        s.kind = Silhouette<V>::Kind::kHalfSpaces;
        s.count = 0;
        const V toInterior = p.interior - x;
        for (int e = 0; e < p.edgeCount; ++e) {
            const auto& edge = p.edges[std::size_t(e)];
            if (((front >> edge.f0) & 1) == ((front >> edge.f1) & 1))
                continue;
            V m = cross(p.vertices[edge.v0] - x, p.vertices[edge.v1] - x);
            if (dot(m, toInterior) < 0)
                m = -m;
            s.planes[std::size_t(s.count++)] = m;
        }
        return true;
    }
    const V d = o.center - x;
    const T dd = dot(d, d);
    if (dd <= o.radius * o.radius)
        return false;
    const T dist = std::sqrt(dd);
    const V axis = d / dist;
    const T sinA = o.radius / dist;
    const T cosA = std::sqrt((dist - o.radius) * (dist + o.radius)) / dist;
    auto addCap = [&] {
        Silhouette<V>& s = out[count++];
        s.kind = Silhouette<V>::Kind::kCap;
        s.axis = axis;
        s.cosA = cosA;
        s.sinA = sinA;
        s.center = o.center;
        s.radius = o.radius;
    };
    if (o.kind == Kind::kSphere) {
        addCap();
        return true;
    }
    // Straddling sphere: where does the tangent circle (centre x + a d cos²α,
    // radius R cos α, plane ⊥ a) cross the light's plane n·p = offset?
    const V& n = o.planeNormal;
    const V u = perpendicular(axis);
    const V w = cross(axis, u);
    const V tc = x + axis * (dist * cosA * cosA);
    const T rt = o.radius * cosA;
    const T a = rt * dot(n, u), b = rt * dot(n, w), k = dot(n, tc) - o.planeOffset;
    const T amp = std::sqrt(a * a + b * b);
    const T sDist = dot(n, o.center) - o.planeOffset; // the disc: centre C − n·s, radius √(R² − s²)
    const V discCenter = o.center - n * sDist;
    const T discRadius = std::sqrt(std::max(T(0), (o.radius - sDist) * (o.radius + sDist)));
    if (k >= amp) { // the whole tangent circle on x's side: the cap
        addCap();
        return true;
    }
    if (k <= -amp) { // all of it beyond the plane: the disc's silhouette
        Silhouette<V>& s = out[count++];
        s.kind = Silhouette<V>::Kind::kPolygon;
        discPolygon(discCenter, discRadius, n, x, s.polygon);
        return true;
    }
    const T phi0 = std::atan2(b, a), half = std::acos(std::clamp(-k / amp, T(-1), T(1)));
    const V pPlus = tc + (u * std::cos(phi0 + half) + w * std::sin(phi0 + half)) * rt;
    const V pMinus = tc + (u * std::cos(phi0 - half) + w * std::sin(phi0 - half)) * rt;
    const V deepest = tc + (u * std::cos(phi0) + w * std::sin(phi0)) * rt; // farthest into x's side
    V m = cross(pPlus - x, pMinus - x);
    if (dot(m, deepest - x) < 0)
        m = -m;
    SphericalPolygonT<V> gon;
    capPolygon(axis, cosA, sinA, gon);
    gon = clipToHalfSpace(gon, m);
    if (gon.count > 0) {
        out[count].kind = Silhouette<V>::Kind::kPolygon;
        out[count++].polygon = gon;
    }
    discPolygon(discCenter, discRadius, n, x, gon);
    gon = clipToHalfSpace(gon, -m);
    if (gon.count > 0) {
        out[count].kind = Silhouette<V>::Kind::kPolygon;
        out[count++].polygon = gon;
    }
    return true;
}

// Clips `piece` in place by the planes m_0..m_{n−1} (m·ω ≥ 0).
template <class V, class PlaneAt>
void clipInPlace(SphericalPolygonT<V>& piece, int n, const PlaneAt& planeAt) {
    SphericalPolygonT<V> other;
    SphericalPolygonT<V>* a = &piece;
    SphericalPolygonT<V>* b = &other;
    for (int i = 0; i < n && a->count > 0; ++i) {
        *b = clipToHalfSpace(*a, planeAt(i));
        std::swap(a, b);
    }
    if (a != &piece)
        piece = *a;
}

// Clips `piece` in place by every edge plane of the convex polygon `q`.
template <class V> void clipByPolygon(SphericalPolygonT<V>& piece, const SphericalPolygonT<V>& q) {
    clipInPlace(piece, q.count, [&](int i) {
        return cross(q.dirs[std::size_t(i)], q.dirs[std::size_t(i + 1 == q.count ? 0 : i + 1)]);
    });
}

enum class Hit { kEmpty, kPiece, kWholeCap };

// q ∩ silhouette: a polygon piece, nothing, or (allowCap) "the whole cap",
// whose measure the caller takes exactly.
template <class V>
Hit intersect(const SphericalPolygonT<V>& q, const Silhouette<V>& s, bool allowCap,
              SphericalPolygonT<V>& piece) {
    using T = Scalar<V>;
    using Kind = typename Silhouette<V>::Kind;
    if (s.kind == Kind::kHalfSpaces) {
        piece = q;
        clipInPlace(piece, s.count, [&](int i) { return s.planes[std::size_t(i)]; });
        return piece.count > 0 ? Hit::kPiece : Hit::kEmpty;
    }
    if (s.kind == Kind::kPolygon) {
        if (s.polygon.count == 0)
            return Hit::kEmpty;
        piece = s.polygon;
        clipByPolygon(piece, q);
        return piece.count > 0 ? Hit::kPiece : Hit::kEmpty;
    }
    // A cap: inside q, disjoint from it, containing it, or crossing its boundary.
    bool inside = true;
    for (int i = 0; i < q.count; ++i) {
        const V m = cross(q.dirs[std::size_t(i)], q.dirs[std::size_t(i + 1 == q.count ? 0 : i + 1)]);
        const T mm = dot(m, m);
        if (!(mm > 0))
            continue;
        const T c = dot(m, s.axis) / std::sqrt(mm); // sine of the axis' elevation above the edge's circle
        if (c <= -s.sinA)
            return Hit::kEmpty;
        inside = inside && c >= s.sinA;
    }
    if (inside && allowCap)
        return Hit::kWholeCap;
    bool contains = true;
    for (int i = 0; i < q.count && contains; ++i)
        contains = dot(q.dirs[std::size_t(i)], s.axis) >= s.cosA;
    if (contains) {
        piece = q;
        return Hit::kPiece;
    }
    capPolygon(s.axis, s.cosA, s.sinA, piece);
    if (!inside)
        clipByPolygon(piece, q);
    return piece.count > 0 ? Hit::kPiece : Hit::kEmpty;
}

// V(q; S₀..S_{count−1}) to `depth` levels (see the header).
template <class V, class Measure>
Scalar<V> visibleMeasure(const SphericalPolygonT<V>& q, Scalar<V> mq, const Silhouette<V>* s, int count,
                         int depth, const Measure& measure) {
    Scalar<V> total = mq;
    SphericalPolygonT<V> piece;
    for (int i = 0; i < count; ++i) {
        // The exact cap needs no exclusion of earlier silhouettes: i = 0, or the last level.
        const Hit hit = intersect(q, s[i], i == 0 || depth == 1, piece);
        if (hit == Hit::kEmpty)
            continue;
        if (hit == Hit::kWholeCap) {
            SphericalPolygonT<V> gon;
            total -= measure.cap(s[i], gon);
            continue;
        }
        const Scalar<V> mp = measure(piece);
        total -= depth > 1 && i > 0 ? visibleMeasure(piece, mp, s, i, depth - 1, measure) : mp;
    }
    return total;
}

template <class V> struct LobeMeasure {
    using T = Scalar<V>;
    const V& x;
    const V& v;
    const HgEdgeTable& table;
    const HgCapTable* capTable;
    T operator()(const SphericalPolygonT<V>& q) const { return sphericalPolygonLobe(q, v, table).integral; }
    T cap(const Silhouette<V>& s, SphericalPolygonT<V>& gon) const {
        if (capTable)
            return sphereLobe(s.center, s.radius, x, v, *capTable).integral;
        capPolygon(s.axis, s.cosA, s.sinA, gon);
        return (*this)(gon);
    }
};

template <class V> struct CosineMeasure {
    using T = Scalar<V>;
    const V& n;
    T operator()(const SphericalPolygonT<V>& q) const { return sphericalPolygonIrradiance(q, n); }
    T cap(const Silhouette<V>& s, SphericalPolygonT<V>& gon) const {
        const T an = dot(s.axis, n);
        // The vector irradiance of a cap is π sin²α·a; valid whole above the horizon.
        if (an >= s.sinA)
            return T(kPi) * s.sinA * s.sinA * an;
        capPolygon(s.axis, s.cosA, s.sinA, gon);
        return (*this)(gon);
    }
};

template <class V> bool coneOverlapT(const LightPolygonT<V>& light, const OccluderT<V>& o, const V& x) {
    using T = Scalar<V>;
    const V dl = light.centroid - x, dc = o.center - x;
    const T ll = dot(dl, dl), cc = dot(dc, dc);
    const T rl = light.boundingRadius, rc = o.radius;
    if (ll <= rl * rl || cc <= rc * rc)
        return true;
    const T il = 1 / std::sqrt(ll), ic = 1 / std::sqrt(cc);
    const T sinL = rl * il, sinC = rc * ic;
    const T cosL = std::sqrt(1 - sinL * sinL), cosC = std::sqrt(1 - sinC * sinC);
    // Both half-angles are below π/2, so their sum is below π and cos is monotone.
    return dot(dl, dc) * il * ic >= cosL * cosC - sinL * sinC;
}

template <class V, class Measure>
ShadowedT<Scalar<V>> shadowed(const LightPolygonT<V>& light, const LightOccludersT<V>& occluders, const V& x,
                              int maxDepth, const Measure& measure) {
    using T = Scalar<V>;
    const SphericalPolygonT<V> q = sphericalPolygon(light, x);
    if (q.count == 0)
        return {};
    const T mq = measure(q);
    const bool front = dot(light.normal, x) - light.offset > 0;
    const std::vector<OccluderT<V>>& list = front ? occluders.front : occluders.back;
    Silhouette<V> s[kMaxSilhouettes];
    int count = 0;
    for (const OccluderT<V>& o : list) {
        if (!coneOverlapT(light, o, x))
            continue;
        if (!silhouettes(o, x, s, count))
            return {mq, 0};
    }
    if (count == 0)
        return {mq, mq};
    const int depth = std::clamp(maxDepth, 1, kMaxClipDepth);
    const T visible = visibleMeasure(q, mq, s, count, depth, measure);
    // Rounding (and the 32-gons' approximation) may leave the difference a hair outside [0, I].
    return {mq, std::clamp(visible, T(0), mq)};
}

template <class V> OccluderT<V> convert(const Occluder& o);

template <> OccluderT<Vec3f> convert<Vec3f>(const Occluder& o) {
    OccluderF out;
    out.kind = OccluderF::Kind(o.kind);
    out.polytope = toFloat(o.polytope);
    out.center = Vec3f(o.center);
    out.radius = float(o.radius);
    out.planeNormal = Vec3f(o.planeNormal);
    out.planeOffset = float(o.planeOffset);
    return out;
}

} // namespace

ConvexPolytope makeConvexPolytope(std::span<const Plane> planes, std::string_view context) {
    ConvexPolytope out;
    const std::string problem = buildPolytope(planes, out);
    if (!problem.empty())
        throw Error(std::string(context) + ": convex occluder " + problem);
    return out;
}

ConvexPolytope makeBox(const Vec3& center, const Mat3& worldFromBox, const Vec3& halfExtents,
                       std::string_view context) {
    if (!(halfExtents.x > 0 && halfExtents.y > 0 && halfExtents.z > 0))
        throw Error(std::string(context) + ": box half extents " + formatNumber(halfExtents.x) + " " +
                    formatNumber(halfExtents.y) + " " + formatNumber(halfExtents.z) + " must be positive");
    std::vector<Plane> planes;
    for (int axis = 0; axis < 3; ++axis) {
        const Vec3 dir(worldFromBox.m[0][std::size_t(axis)], worldFromBox.m[1][std::size_t(axis)],
                       worldFromBox.m[2][std::size_t(axis)]);
        planes.push_back({dir, dot(dir, center) + halfExtents[axis]});
        planes.push_back({-dir, -dot(dir, center) + halfExtents[axis]});
    }
    return makeConvexPolytope(planes, context);
}

ConvexPolytopeF toFloat(const ConvexPolytope& p) {
    ConvexPolytopeF out;
    out.planeCount = p.planeCount;
    out.vertexCount = p.vertexCount;
    out.edgeCount = p.edgeCount;
    for (int i = 0; i < kMaxPolytopePlanes; ++i) {
        out.normals[std::size_t(i)] = Vec3f(p.normals[std::size_t(i)]);
        out.offsets[std::size_t(i)] = float(p.offsets[std::size_t(i)]);
    }
    for (int i = 0; i < kMaxPolytopeVertices; ++i)
        out.vertices[std::size_t(i)] = Vec3f(p.vertices[std::size_t(i)]);
    for (int i = 0; i < kMaxPolytopeEdges; ++i)
        out.edges[std::size_t(i)] = {p.edges[std::size_t(i)].v0, p.edges[std::size_t(i)].v1,
                                     p.edges[std::size_t(i)].f0, p.edges[std::size_t(i)].f1};
    out.interior = Vec3f(p.interior);
    out.boundRadius = float(p.boundRadius);
    return out;
}

LightOccluders prepareOccluders(const LightPolygon& light, std::span<const ConvexPolytope> polytopes,
                                std::span<const OccluderSphere> spheres, std::string_view context) {
    LightOccluders out;
    for (int side = 0; side < (light.twoSided ? 2 : 1); ++side) {
        // x's side of the light's plane: n·p ≥ offset.
        const Vec3 n = side == 0 ? light.normal : -light.normal;
        const double offset = side == 0 ? light.offset : -light.offset;
        std::vector<Occluder>& list = side == 0 ? out.front : out.back;
        int silhouettes = 0;
        for (std::size_t i = 0; i < polytopes.size(); ++i) {
            const ConvexPolytope& p = polytopes[i];
            bool anyIn = false, allIn = true;
            for (int v = 0; v < p.vertexCount; ++v) {
                const bool in = dot(n, p.vertices[std::size_t(v)]) - offset > 0;
                anyIn = anyIn || in;
                allIn = allIn && in;
            }
            if (!anyIn)
                continue; // wholly beyond the plane: never between x and the light
            Occluder o;
            o.kind = Occluder::Kind::kPolytope;
            if (allIn) {
                o.polytope = p;
            } else {
                std::vector<Plane> planes = planesOf(p);
                planes.push_back({-n, -offset});
                const std::string problem = buildPolytope(planes, o.polytope);
                if (!problem.empty())
                    continue; // only a sliver beyond rounding lies on this side
            }
            o.center = o.polytope.interior;
            o.radius = o.polytope.boundRadius;
            list.push_back(o);
            ++silhouettes;
        }
        for (std::size_t i = 0; i < spheres.size(); ++i) {
            const OccluderSphere& s = spheres[i];
            if (!(s.radius > 0) || !std::isfinite(s.radius))
                throw Error(std::string(context) + ": sphere occluder " + std::to_string(i) + " has radius " +
                            formatNumber(s.radius));
            const double d = dot(n, s.center) - offset;
            if (d <= -s.radius)
                continue;
            Occluder o;
            o.kind = d >= s.radius ? Occluder::Kind::kSphere : Occluder::Kind::kStraddlingSphere;
            o.center = s.center;
            o.radius = s.radius;
            o.planeNormal = n;
            o.planeOffset = offset;
            list.push_back(o);
            silhouettes += o.kind == Occluder::Kind::kSphere ? 1 : 2;
        }
        if (silhouettes > kMaxSilhouettes)
            throw Error(std::string(context) + ": " + std::to_string(silhouettes) +
                        " occluder silhouettes on one side of a light (at most " +
                        std::to_string(kMaxSilhouettes) + "; a straddling sphere counts twice)");
    }
    return out;
}

LightOccludersF toFloat(const LightOccluders& occluders) {
    LightOccludersF out;
    for (const Occluder& o : occluders.front)
        out.front.push_back(convert<Vec3f>(o));
    for (const Occluder& o : occluders.back)
        out.back.push_back(convert<Vec3f>(o));
    return out;
}

Shadowed visibleLobe(const LightPolygon& light, const LightOccluders& occluders, const Vec3& x, const Vec3& v,
                     const HgEdgeTable& table, const HgCapTable* capTable, int maxDepth) {
    return shadowed(light, occluders, x, maxDepth, LobeMeasure<Vec3>{x, v, table, capTable});
}
ShadowedF visibleLobe(const LightPolygonF& light, const LightOccludersF& occluders, const Vec3f& x,
                      const Vec3f& v, const HgEdgeTable& table, const HgCapTable* capTable, int maxDepth) {
    return shadowed(light, occluders, x, maxDepth, LobeMeasure<Vec3f>{x, v, table, capTable});
}
Shadowed visibleIrradiance(const LightPolygon& light, const LightOccluders& occluders, const Vec3& x,
                           const Vec3& n, int maxDepth) {
    return shadowed(light, occluders, x, maxDepth, CosineMeasure<Vec3>{n});
}
ShadowedF visibleIrradiance(const LightPolygonF& light, const LightOccludersF& occluders, const Vec3f& x,
                            const Vec3f& n, int maxDepth) {
    return shadowed(light, occluders, x, maxDepth, CosineMeasure<Vec3f>{n});
}

bool coneOverlap(const LightPolygon& light, const Occluder& occluder, const Vec3& x) {
    return coneOverlapT(light, occluder, x);
}
bool coneOverlap(const LightPolygonF& light, const OccluderF& occluder, const Vec3f& x) {
    return coneOverlapT(light, occluder, x);
}

int blockedPieces(const SphericalPolygon& q, const Occluder& occluder, const Vec3& x,
                  std::array<SphericalPolygon, 2>& pieces) {
    Silhouette<Vec3> s[2];
    int count = 0;
    if (!silhouettes(occluder, x, s, count)) {
        pieces[0] = q;
        return q.count > 0 ? 1 : 0;
    }
    int n = 0;
    for (int i = 0; i < count; ++i)
        if (intersect(q, s[i], false, pieces[std::size_t(n)]) == Hit::kPiece)
            ++n;
    return n;
}

} // namespace haze::lobe
