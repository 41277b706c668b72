// Tests for occluder_clip.cpp: convex polytopes from planes, silhouette
// clipping of light polygons against brute-force ray visibility, the
// inclusion–exclusion of overlapping occluders, the cone test, shadowed
// irradiance. Tolerances are derived beside each check; failures print both values.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <random>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/occluder_clip.h"

namespace haze::lobe {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kU = 0x1p-24;

Vec3 randomUnit(std::mt19937& rng) {
    std::normal_distribution<double> n;
    return normalize(Vec3(n(rng), n(rng), n(rng)));
}

Mat3 randomRotation(std::mt19937& rng) {
    const Vec3 a = randomUnit(rng);
    const Vec3 b = normalize(cross(a, randomUnit(rng)));
    const Vec3 c = cross(a, b);
    Mat3 r;
    for (int i = 0; i < 3; ++i) {
        r.m[std::size_t(i)][0] = a[i];
        r.m[std::size_t(i)][1] = b[i];
        r.m[std::size_t(i)][2] = c[i];
    }
    return r;
}

// A convex light polygon (3..8 vertices on an ellipse) at `center`, facing x = 0.
LightPolygon randomLight(std::mt19937& rng, const Vec3& center, double size, bool twoSided = false) {
    std::uniform_real_distribution<double> u(0, 1);
    for (;;) {
        const int n = 3 + int(u(rng) * 6);
        std::vector<double> angles;
        for (int i = 0; i < n; ++i)
            angles.push_back((i + 0.8 * u(rng)) * 2 * kPi / n);
        Vec3 normal = normalize(-normalize(center) + randomUnit(rng) * 0.4);
        const Vec3 e1 = normalize(cross(normal, std::abs(normal.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0)));
        const Vec3 e2 = cross(normal, e1);
        const double ax = size * (0.5 + u(rng)), ay = size * (0.5 + u(rng));
        std::vector<Vec3> v;
        for (double a : angles)
            v.push_back(center + e1 * (ax * std::cos(a)) + e2 * (ay * std::sin(a)));
        try {
            return makeLightPolygon(v, twoSided, "random light");
        } catch (const Error&) {
        }
    }
}

// ---------------------------------------------------------------------------
// Brute-force visibility: does the ray x + tω (0 < t < t_light) hit the occluder?

double lightDistance(const LightPolygon& light, const Vec3& x, const Vec3& w) {
    return (light.offset - dot(light.normal, x)) / dot(light.normal, w);
}

// Slab test against the planes n·p ≤ d + grow (grow > 0 enlarges it).
bool rayHitsPolytope(const ConvexPolytope& p, const Vec3& x, const Vec3& w, double tMax, double grow) {
    double t0 = 0, t1 = tMax;
    for (int f = 0; f < p.planeCount; ++f) {
        const double nw = dot(p.normals[std::size_t(f)], w);
        const double dist = p.offsets[std::size_t(f)] + grow - dot(p.normals[std::size_t(f)], x);
        if (std::abs(nw) < 1e-300) {
            if (dist < 0)
                return false;
            continue;
        }
        const double t = dist / nw;
        if (nw > 0)
            t1 = std::min(t1, t);
        else
            t0 = std::max(t0, t);
        if (t0 > t1)
            return false;
    }
    return true;
}

bool rayHitsSphere(const OccluderSphere& s, double radius, const Vec3& x, const Vec3& w, double tMax) {
    const Vec3 d = s.center - x;
    const double b = dot(d, w), c = dot(d, d) - radius * radius;
    const double disc = b * b - c;
    if (disc < 0)
        return false;
    const double t = b - std::sqrt(disc);
    return t < tMax && b + std::sqrt(disc) > 0;
}

bool insidePieces(const std::array<SphericalPolygon, 2>& pieces, int n, const Vec3& w) {
    for (int k = 0; k < n; ++k) {
        const SphericalPolygon& p = pieces[std::size_t(k)];
        bool in = true;
        for (int i = 0; i < p.count && in; ++i)
            in = dot(cross(p.dirs[std::size_t(i)], p.dirs[std::size_t((i + 1) % p.count)]), w) >= 0;
        if (in)
            return true;
    }
    return false;
}

// Directions to stratified points of the light polygon (fan triangles, √ map).
std::vector<Vec3> sampleLight(const LightPolygon& light, const Vec3& x, int perTriangle, std::mt19937& rng) {
    std::uniform_real_distribution<double> u(0, 1);
    std::vector<Vec3> out;
    for (int i = 1; i + 1 < light.count; ++i)
        for (int k = 0; k < perTriangle; ++k) {
            const double r1 = std::sqrt(u(rng)), r2 = u(rng);
            const Vec3 p = light.vertices[0] * (1 - r1) + light.vertices[std::size_t(i)] * (r1 * (1 - r2)) +
                           light.vertices[std::size_t(i + 1)] * (r1 * r2);
            out.push_back(normalize(p - x));
        }
    return out;
}

// ---------------------------------------------------------------------------

TEST(OccluderClip, BoxAndPolytopeStructure) {
    const ConvexPolytope box = makeBox(Vec3(1, 2, 3), Mat3::identity(), Vec3(0.5, 1, 2), "box");
    EXPECT_EQ(box.planeCount, 6);
    EXPECT_EQ(box.vertexCount, 8);
    EXPECT_EQ(box.edgeCount, 12);
    EXPECT_NEAR(length(box.interior - Vec3(1, 2, 3)), 0, 1e-12);
    EXPECT_NEAR(box.boundRadius, std::sqrt(0.25 + 1 + 4), 1e-12);
    // An octahedron cut by a redundant plane and a cutting one.
    std::vector<Plane> planes;
    for (int sx : {-1, 1})
        for (int sy : {-1, 1})
            for (int sz : {-1, 1})
                planes.push_back({Vec3(sx, sy, sz), 1.0});
    planes.push_back({Vec3(0, 0, 1), 5.0}); // redundant
    planes.push_back({Vec3(0, 0, 1), 0.5}); // cuts the top
    const ConvexPolytope cut = makeConvexPolytope(planes, "octahedron");
    EXPECT_EQ(cut.planeCount, 9);
    EXPECT_EQ(cut.vertexCount - cut.edgeCount + cut.planeCount, 2);
    EXPECT_EQ(cut.vertexCount, 9); // 5 of the octahedron below the cut + 4 on it
    auto message = [](std::vector<Plane> p) {
        try {
            makeConvexPolytope(p, "table.oof.vdb: haze:occluder_proxy");
        } catch (const Error& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    // Unbounded: a box missing its top.
    std::vector<Plane> open = {{Vec3(1, 0, 0), 1},
                               {Vec3(-1, 0, 0), 1},
                               {Vec3(0, 1, 0), 1},
                               {Vec3(0, -1, 0), 1},
                               {Vec3(0, 0, -1), 1}};
    EXPECT_NE(message(open).find("table.oof.vdb: haze:occluder_proxy: convex occluder is "),
              std::string::npos)
        << message(open);
    std::vector<Plane> empty = {{Vec3(1, 0, 0), -1}, {Vec3(-1, 0, 0), -1}, {Vec3(0, 1, 0), 1},
                                {Vec3(0, -1, 0), 1}, {Vec3(0, 0, 1), 1},   {Vec3(0, 0, -1), 1}};
    EXPECT_NE(message(empty).find("empty or unbounded"), std::string::npos) << message(empty);
    EXPECT_THROW(makeBox(Vec3(), Mat3::identity(), Vec3(1, 0, 1), "box"), Error);
}

// Random occluders between x = 0 and a light at distance ~2.
struct Scene {
    LightPolygon light;
    std::vector<ConvexPolytope> polytopes;
    std::vector<OccluderSphere> spheres;
};

ConvexPolytope randomPolytope(std::mt19937& rng, const Vec3& center, double radius) {
    // Tangent planes of a sphere at 6..12 directions (a random convex hull), plus a
    // bounding octahedron scaled out so it is always bounded.
    std::uniform_real_distribution<double> u(0, 1);
    std::vector<Plane> planes;
    const int n = 6 + int(u(rng) * 7);
    for (int i = 0; i < n; ++i) {
        const Vec3 d = randomUnit(rng);
        planes.push_back({d, dot(d, center) + radius * (0.8 + 0.2 * u(rng))});
    }
    for (int sx : {-1, 1})
        for (int sy : {-1, 1})
            for (int sz : {-1, 1}) {
                const Vec3 d = normalize(Vec3(sx, sy, sz));
                planes.push_back({d, dot(d, center) + 1.3 * radius});
            }
    for (;;) {
        try {
            return makeConvexPolytope(planes, "random polytope");
        } catch (const Error&) {
            planes.pop_back(); // too many faces: drop a bounding plane
        }
    }
}

TEST(OccluderClip, PiecesAgreeWithRayVisibility) {
    // For every occluder kind, each sampled direction of the light is blocked
    // by the pieces iff the ray hits the occluder before the light's plane —
    // except within the boundary band: for polytopes ±1e-9 (rounding), for
    // spheres the 32-gons' −0.16%…+0.33% of α (test: the ray against spheres
    // of radius R(1 ± 0.004), and discs accordingly).
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(0, 1);
    int checked[3] = {0, 0, 0}, blockedCount = 0;
    for (int k = 0; k < 120; ++k) {
        const Vec3 dir = randomUnit(rng);
        const LightPolygon light = randomLight(rng, dir * 2.0, 0.3 + 0.5 * u(rng));
        const Vec3 x;
        const SphericalPolygon q = sphericalPolygon(light, x);
        ASSERT_GE(q.count, 3);
        const int kind = k % 3;
        const Vec3 at =
            dir * (0.6 + 1.8 * u(rng)) + randomUnit(rng) * 0.3; // sometimes straddling the light's plane
        std::vector<ConvexPolytope> polytopes;
        std::vector<OccluderSphere> spheres;
        if (kind == 0)
            polytopes.push_back(makeBox(at, randomRotation(rng),
                                        Vec3(0.05 + 0.3 * u(rng), 0.05 + 0.3 * u(rng), 0.05 + 0.3 * u(rng)),
                                        "box"));
        if (kind == 1)
            polytopes.push_back(randomPolytope(rng, at, 0.1 + 0.3 * u(rng)));
        if (kind == 2)
            spheres.push_back({at, 0.05 + 0.35 * u(rng)});
        const LightOccluders prepared = prepareOccluders(light, polytopes, spheres, "scene");
        for (const Occluder& o : prepared.front) {
            std::array<SphericalPolygon, 2> pieces;
            const int n = blockedPieces(q, o, x, pieces);
            for (const Vec3& w : sampleLight(light, x, 150, rng)) {
                const double tLight = lightDistance(light, x, w);
                bool lo, hi;
                if (kind == 2) {
                    lo = rayHitsSphere(spheres[0], spheres[0].radius * 0.996, x, w, tLight);
                    hi = rayHitsSphere(spheres[0], spheres[0].radius * 1.004, x, w, tLight);
                } else {
                    lo = rayHitsPolytope(polytopes[0], x, w, tLight, -1e-9);
                    hi = rayHitsPolytope(polytopes[0], x, w, tLight, 1e-9);
                }
                if (lo != hi)
                    continue; // inside the boundary band
                ++checked[kind];
                blockedCount += lo;
                EXPECT_EQ(insidePieces(pieces, n, w), lo)
                    << "kind " << kind << " occluder kind " << int(o.kind) << " pieces " << n << " case " << k
                    << " dir " << w.x << " " << w.y << " " << w.z;
            }
        }
    }
    EXPECT_GT(checked[0], 5000);
    EXPECT_GT(checked[1], 5000);
    EXPECT_GT(checked[2], 5000);
    EXPECT_GT(blockedCount, 3000);
}

// ∫_Q f·visible dω on a grid: each fan triangle in N×N Duffy cells, each cell
// by its centre with 4 corner samples classifying it. Cells whose samples
// disagree hold the visibility boundary (or the proxies' approximation band:
// `visibleLo`, `visibleHi` are the visibilities with the occluders shrunk and
// grown by the band); their whole weight·max f bounds the error there. The
// smooth part's midpoint error is estimated by the same rule on the
// unoccluded light against the exact value (returned in `smoothError`).
struct GridResult {
    double value = 0, boundaryBound = 0;
};
GridResult gridIntegral(const SphericalPolygon& q, int n, const std::function<double(const Vec3&)>& f,
                        const std::function<bool(const Vec3&)>& visibleLo,
                        const std::function<bool(const Vec3&)>& visibleHi) {
    GridResult out;
    for (int i = 1; i + 1 < q.count; ++i) {
        const Vec3 &A = q.dirs[0], &B = q.dirs[std::size_t(i)], &C = q.dirs[std::size_t(i + 1)];
        auto point = [&](double uu, double ww) { return A + (B - A) * uu + (C - B) * (uu * ww); };
        for (int a = 0; a < n; ++a)
            for (int b = 0; b < n; ++b) {
                const double u0 = double(a) / n, u1 = double(a + 1) / n, w0 = double(b) / n,
                             w1 = double(b + 1) / n;
                const double um = (u0 + u1) / 2, wm = (w0 + w1) / 2;
                const Vec3 r = point(um, wm);
                const Vec3 ru = (B - A) + (C - B) * wm, rw = (C - B) * um;
                const double l = length(r);
                const double weight = std::abs(dot(r, cross(ru, rw))) / (l * l * l) * (u1 - u0) * (w1 - w0);
                const Vec3 w = r / l;
                const double fw = f(w);
                bool any = false, all = true;
                double fMax = std::abs(fw);
                for (const Vec3& c : {point(u0, w0), point(u1, w0), point(u0, w1), point(u1, w1), r}) {
                    const Vec3 cw = normalize(c);
                    for (bool vis : {visibleLo(cw), visibleHi(cw)}) {
                        any = any || vis;
                        all = all && vis;
                    }
                    fMax = std::max(fMax, std::abs(f(cw)));
                }
                if (visibleLo(w))
                    out.value += weight * fw;
                if (any && !all)
                    out.boundaryBound += weight * fMax * 1.5; // the cell's weight varies by < 50% across it
            }
    }
    return out;
}

TEST(OccluderClip, VisibleLobeAgainstGridQuadrature) {
    std::mt19937 rng(17);
    std::uniform_real_distribution<double> u(0, 1);
    const auto always = [](const Vec3&) { return true; };
    for (double g : {0.0, 0.6, 0.9}) {
        const HgEdgeTable& table = HgEdgeTable::get(g);
        const HgCapTable& caps = HgCapTable::get(g);
        for (int k = 0; k < 8; ++k) {
            const Vec3 dir = randomUnit(rng);
            const LightPolygon light = randomLight(rng, dir * 2.0, 0.4);
            const Vec3 x;
            const Vec3 v = normalize(dir + randomUnit(rng) * 0.15);
            std::vector<ConvexPolytope> boxes;
            std::vector<OccluderSphere> spheres;
            const Vec3 at = dir * (0.8 + 0.8 * u(rng)) + randomUnit(rng) * 0.15;
            if (k % 2 == 0)
                boxes.push_back(
                    makeBox(at, randomRotation(rng), Vec3(0.1, 0.15, 0.2) * (0.5 + u(rng)), "box"));
            else
                spheres.push_back({at, 0.1 + 0.15 * u(rng)});
            const LightOccluders prepared = prepareOccluders(light, boxes, spheres, "scene");
            const Shadowed s = visibleLobe(light, prepared, x, v, table, &caps);
            const SphericalPolygon q = sphericalPolygon(light, x);
            auto vis = [&](const Vec3& w, double grow) {
                const double t = lightDistance(light, x, w);
                if (!boxes.empty())
                    return !rayHitsPolytope(boxes[0], x, w, t, grow);
                return !rayHitsSphere(spheres[0], spheres[0].radius * (1 + grow), x, w, t);
            };
            const double band = boxes.empty() ? 0.004 : 1e-9;
            const auto phase = [&](const Vec3& w) { return hgPhase(g, dot(w, v)); };
            const int n = 100;
            const GridResult grid = gridIntegral(
                q, n, phase, [&](const Vec3& w) { return vis(w, -band); },
                [&](const Vec3& w) { return vis(w, band); });
            const GridResult open = gridIntegral(q, n, phase, always, always);
            const double exactOpen = polygonLobeExact(light, x, v, g).integral;
            // Unoccluded: the hybrid vs exact (light_integral_test bounds it) plus the grid's smooth error.
            const double smooth = 2 * std::abs(open.value - exactOpen);
            const double hybridError = std::abs(s.unoccluded - exactOpen);
            // The 32-gon band error is inside the grid's boundary cells (the band
            // classification); the hybrid's errors enter once for I and once per piece.
            EXPECT_NEAR(s.visible, grid.value,
                        grid.boundaryBound + smooth + 3 * hybridError + 1e-6 * exactOpen)
                << "g " << g << " case " << k << " visible " << s.visible << " grid " << grid.value
                << " unoccluded " << s.unoccluded;
        }
    }
}

TEST(OccluderClip, InclusionExclusionOfTwoBoxes) {
    // Two overlapping boxes in front of the light: depth 2 counts their
    // overlap once (against the grid), depth 1 twice (too dark by the overlap).
    const std::vector<Vec3> quad = {{-0.5, -0.5, 2}, {-0.5, 0.5, 2}, {0.5, 0.5, 2}, {0.5, -0.5, 2}};
    const LightPolygon light = makeLightPolygon(quad, false, "quad");
    ASSERT_LT(light.normal.z, 0);
    std::vector<ConvexPolytope> boxes = {
        makeBox(Vec3(-0.05, 0, 1), Mat3::identity(), Vec3(0.15, 0.1, 0.1), "a"),
        makeBox(Vec3(0.1, 0.05, 1.2), Mat3::identity(), Vec3(0.15, 0.1, 0.05), "b")};
    const LightOccluders prepared = prepareOccluders(light, boxes, {}, "scene");
    const HgEdgeTable& table = HgEdgeTable::get(0.6);
    const Vec3 x(0.02, -0.01, 0);
    const Vec3 v = normalize(Vec3(0.05, 0.02, 1));
    const Shadowed pair = visibleLobe(light, prepared, x, v, table, nullptr, 2);
    const Shadowed single = visibleLobe(light, prepared, x, v, table, nullptr, 1);
    const Shadowed triple = visibleLobe(light, prepared, x, v, table, nullptr, 3);
    const SphericalPolygon q = sphericalPolygon(light, x);
    auto vis = [&](const Vec3& w, double grow) {
        const double t = lightDistance(light, x, w);
        return !rayHitsPolytope(boxes[0], x, w, t, grow) && !rayHitsPolytope(boxes[1], x, w, t, grow);
    };
    const auto phase = [&](const Vec3& w) { return hgPhase(0.6, dot(w, v)); };
    const GridResult grid = gridIntegral(
        q, 200, phase, [&](const Vec3& w) { return vis(w, -1e-9); },
        [&](const Vec3& w) { return vis(w, 1e-9); });
    const GridResult open = gridIntegral(
        q, 200, phase, [](const Vec3&) { return true; }, [](const Vec3&) { return true; });
    const double exactOpen = polygonLobeExact(light, x, v, 0.6).integral;
    const double bound =
        grid.boundaryBound + 2 * std::abs(open.value - exactOpen) + 3 * std::abs(pair.unoccluded - exactOpen);
    EXPECT_NEAR(pair.visible, grid.value, bound) << "pairwise " << pair.visible << " grid " << grid.value;
    EXPECT_NEAR(triple.visible, pair.visible, 1e-12); // two occluders: no triple overlap
    // The boxes overlap as seen from x: depth 1 subtracts the overlap twice,
    // which is more than the error bound of the pairwise result.
    EXPECT_LT(single.visible, pair.visible - bound)
        << "single " << single.visible << " pair " << pair.visible;
    EXPECT_GT(pair.visible, 0);
    EXPECT_LT(pair.visible, pair.unoccluded);
}

TEST(OccluderClip, ConeTestIsConservative) {
    // Whenever the cone test rejects an occluder, it blocks nothing.
    std::mt19937 rng(23);
    std::uniform_real_distribution<double> u(0, 1);
    int rejected = 0;
    for (int k = 0; k < 400; ++k) {
        const Vec3 dir = randomUnit(rng);
        const LightPolygon light = randomLight(rng, dir * 2.0, 0.3);
        const Vec3 at = dir * (0.5 + u(rng)) + randomUnit(rng) * (0.2 + u(rng));
        std::vector<ConvexPolytope> boxes = {makeBox(at, randomRotation(rng), Vec3(0.1, 0.2, 0.05), "box")};
        std::vector<OccluderSphere> spheres = {{at + randomUnit(rng) * 0.3, 0.15}};
        const LightOccluders prepared = prepareOccluders(light, boxes, spheres, "scene");
        const SphericalPolygon q = sphericalPolygon(light, Vec3());
        for (const Occluder& o : prepared.front) {
            if (coneOverlap(light, o, Vec3()))
                continue;
            ++rejected;
            std::array<SphericalPolygon, 2> pieces;
            const int n = blockedPieces(q, o, Vec3(), pieces);
            double blocked = 0;
            for (int i = 0; i < n; ++i)
                blocked += solidAngle(pieces[std::size_t(i)]);
            EXPECT_LE(blocked, 1e-15) << "case " << k;
        }
    }
    EXPECT_GT(rejected, 100);
}

TEST(OccluderClip, UmbraAndPenumbraOnASurface) {
    // A square light above a box above a floor point: in the umbra the visible
    // irradiance is exactly 0 (the silhouette covers the whole light: the piece
    // is the light itself); in the penumbra it matches the grid quadrature of the
    // clamped cosine; far outside it is the unoccluded Lambert value.
    const std::vector<Vec3> quad = {{-0.25, -0.25, 2}, {-0.25, 0.25, 2}, {0.25, 0.25, 2}, {0.25, -0.25, 2}};
    const LightPolygon light = makeLightPolygon(quad, false, "ceiling light");
    const std::vector<ConvexPolytope> table = {
        makeBox(Vec3(0, 0, 1), Mat3::identity(), Vec3(0.5, 0.5, 0.02), "table top")};
    const LightOccluders prepared = prepareOccluders(light, table, {}, "scene");
    const Vec3 n(0, 0, 1);
    const Shadowed umbra = visibleIrradiance(light, prepared, Vec3(0.1, 0, 0), n);
    EXPECT_GT(umbra.unoccluded, 0);
    EXPECT_EQ(umbra.visible, 0);
    const Shadowed lit = visibleIrradiance(light, prepared, Vec3(3, 0, 0), n);
    EXPECT_EQ(lit.visible, lit.unoccluded);
    EXPECT_NEAR(lit.unoccluded, polygonIrradiance(light, Vec3(3, 0, 0), n), 1e-15);
    // Rays from (p, ·, 0) to the light cross the top at (p + l)/2, l ∈ [−0.25, 0.25]:
    // umbra for p < 0.75 (less the top's thickness), penumbra up to p = 1.25.
    for (double px : {0.85, 1.0, 1.15}) {
        const Vec3 x(px, 0.1, 0);
        const Shadowed pen = visibleIrradiance(light, prepared, x, n);
        const SphericalPolygon q = sphericalPolygon(light, x);
        auto vis = [&](const Vec3& w, double grow) {
            return !rayHitsPolytope(table[0], x, w, lightDistance(light, x, w), grow);
        };
        const auto cosine = [&](const Vec3& w) { return std::max(0.0, dot(w, n)); };
        const GridResult grid = gridIntegral(
            q, 200, cosine, [&](const Vec3& w) { return vis(w, -1e-9); },
            [&](const Vec3& w) { return vis(w, 1e-9); });
        const GridResult open = gridIntegral(
            q, 200, cosine, [](const Vec3&) { return true; }, [](const Vec3&) { return true; });
        const double bound = grid.boundaryBound + 2 * std::abs(open.value - pen.unoccluded);
        EXPECT_GT(pen.visible, 0);
        EXPECT_LT(pen.visible, pen.unoccluded);
        EXPECT_NEAR(pen.visible, grid.value, bound)
            << "x " << px << " clipped " << pen.visible << " grid " << grid.value;
    }
}

TEST(OccluderClip, EclipsingSphereExactCapAndItsPolygon) {
    // A sphere wholly inside the light's cone: with the cap table the blocked
    // lobe is the cap's (exact to the table); without it, the 32-gon, whose
    // boundary band (±0.33% of α) bounds the difference by the lobe's maximum
    // over the band: 2π sin α · 0.0033α · max p.
    const std::vector<Vec3> quad = {{-1, -1, 3}, {-1, 1, 3}, {1, 1, 3}, {1, -1, 3}};
    const LightPolygon light = makeLightPolygon(quad, false, "panel");
    const std::vector<OccluderSphere> spheres = {{Vec3(0.1, 0.05, 1.5), 0.2}};
    const LightOccluders prepared = prepareOccluders(light, {}, spheres, "scene");
    for (double g : {0.6, 0.9}) {
        const HgEdgeTable& table = HgEdgeTable::get(g);
        const HgCapTable& caps = HgCapTable::get(g);
        const Vec3 x;
        const Vec3 v = normalize(Vec3(0.1, 0.05, 1.5));
        const Shadowed exact = visibleLobe(light, prepared, x, v, table, &caps);
        const Shadowed gon = visibleLobe(light, prepared, x, v, table, nullptr);
        const Lobe cap = sphereLobeExact(spheres[0].center, spheres[0].radius, x, v, g);
        EXPECT_NEAR(exact.unoccluded - exact.visible, cap.integral, 3e-3 * cap.integral) << "g " << g;
        const double alpha = std::asin(0.2 / length(spheres[0].center));
        const double band = 2 * kPi * std::sin(alpha) * 0.0033 * alpha * hgPhase(g, 1.0);
        EXPECT_NEAR(gon.visible, exact.visible, band) << "g " << g;
        EXPECT_LT(exact.visible, exact.unoccluded);
    }
}

TEST(OccluderClip, FloatAgainstDouble) {
    // Same geometry in float: the clip planes move by ≲ 8u relative (a few
    // operations on vectors of length ≤ 3), which moves the silhouette's
    // boundary by ≤ 8u·3/0.5 rad and the blocked integral by ≤ that × the
    // boundary length (≤ 2π) × max p; plus 64u of each measure as in the
    // light integrals.
    std::mt19937 rng(29);
    std::uniform_real_distribution<double> u(0, 1);
    for (double g : {0.3, 0.9}) {
        const HgEdgeTable& table = HgEdgeTable::get(g);
        for (int k = 0; k < 40; ++k) {
            const Vec3 dir = randomUnit(rng);
            const LightPolygon light = randomLight(rng, dir * 2.0, 0.4);
            const std::vector<ConvexPolytope> boxes = {
                makeBox(dir * (1 + 0.5 * u(rng)) + randomUnit(rng) * 0.1, randomRotation(rng),
                        Vec3(0.1, 0.2, 0.1), "box")};
            const LightOccluders prepared = prepareOccluders(light, boxes, {}, "scene");
            const LightOccludersF preparedF = toFloat(prepared);
            const Vec3 v = normalize(dir + randomUnit(rng) * 0.2);
            const Shadowed d = visibleLobe(light, prepared, Vec3(), v, table, nullptr);
            const ShadowedF f = visibleLobe(toFloat(light), preparedF, Vec3f(), Vec3f(v), table, nullptr);
            const double bound = 64 * kU * (d.unoccluded + (d.unoccluded - d.visible)) +
                                 8 * kU * 3 / 0.5 * 2 * kPi * hgPhase(g, 1.0) * 0.1 + 1e-7 * d.unoccluded;
            EXPECT_NEAR(f.visible, d.visible, bound) << "g " << g << " case " << k;
            EXPECT_NEAR(f.unoccluded, d.unoccluded, 64 * kU * d.unoccluded + 1e-7 * d.unoccluded);
        }
    }
}

TEST(OccluderClip, PreparationBySide) {
    const std::vector<Vec3> quad = {{-1, -1, 2}, {-1, 1, 2}, {1, 1, 2}, {1, -1, 2}}; // front faces −z
    const LightPolygon one = makeLightPolygon(quad, false, "quad");
    const LightPolygon two = makeLightPolygon(quad, true, "quad");
    const std::vector<ConvexPolytope> boxes = {
        makeBox(Vec3(0, 0, 1), Mat3::identity(), Vec3(0.2, 0.2, 0.2), "front"),
        makeBox(Vec3(0, 0, 3), Mat3::identity(), Vec3(0.2, 0.2, 0.2), "behind"),
        makeBox(Vec3(0, 0, 2), Mat3::identity(), Vec3(0.2, 0.2, 0.5), "through")};
    const std::vector<OccluderSphere> spheres = {{Vec3(0, 0, 2.1), 0.3}, {Vec3(0, 0, 0.5), 0.3}};
    const LightOccluders a = prepareOccluders(one, boxes, spheres, "scene");
    EXPECT_EQ(a.front.size(), 4u); // front box, the part of "through" below z = 2, both spheres
    EXPECT_TRUE(a.back.empty());
    int straddling = 0;
    for (const Occluder& o : a.front)
        straddling += o.kind == Occluder::Kind::kStraddlingSphere;
    EXPECT_EQ(straddling, 1);
    const LightOccluders b = prepareOccluders(two, boxes, spheres, "scene");
    EXPECT_EQ(b.back.size(), 3u); // "behind", the upper part of "through", the straddling sphere
    EXPECT_THROW(prepareOccluders(one, {}, std::vector<OccluderSphere>{{Vec3(), 0.0}}, "scene"), Error);
}

} // namespace
} // namespace haze::lobe
