// Light proxies fitted to emitter meshes (haze/scene/proxy_fit.h): the shape
// each kind of emitter gets, its fit error against the closed form, and the
// reason when none fits.

#include <gtest/gtest.h>

#include <cmath>

#include "haze/format/light_integral.h"
#include "bake_internal.h"
#include "haze/bake/parameters.h"
#include "haze/scene/proxy_fit.h"

namespace haze::scene {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Material 0: grey; 1: one-sided emitter; 2: two-sided emitter.
std::vector<Material> materials() {
    std::vector<Material> m(3);
    m[1].emission = m[2].emission = Vec3(4, 4, 4);
    m[2].doubleSided = true;
    return m;
}

void addQuad(Object& o, const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d, std::uint32_t material) {
    const std::uint32_t base = std::uint32_t(o.positions.size());
    o.positions.insert(o.positions.end(), {a, b, c, d});
    o.triangles.push_back({base, base + 1, base + 2});
    o.triangles.push_back({base, base + 2, base + 3});
    o.triangleMaterials.insert(o.triangleMaterials.end(), {material, material});
}

// A UV sphere of radius r, CCW seen from outside.
Object uvSphere(double r, int lat, int lon, std::uint32_t material) {
    Object o;
    for (int i = 0; i <= lat; ++i)
        for (int j = 0; j < lon; ++j) {
            const double th = kPi * i / lat, ph = 2 * kPi * j / lon;
            o.positions.push_back(Vec3(r * std::sin(th) * std::cos(ph), r * std::cos(th), r * std::sin(th) * std::sin(ph)));
        }
    auto at = [&](int i, int j) { return std::uint32_t(i * lon + (j % lon)); };
    for (int i = 0; i < lat; ++i)
        for (int j = 0; j < lon; ++j) {
            if (i > 0) o.triangles.push_back({at(i, j), at(i, j + 1), at(i + 1, j)});
            if (i + 1 < lat) o.triangles.push_back({at(i, j + 1), at(i + 1, j + 1), at(i + 1, j)});
        }
    o.triangleMaterials.assign(o.triangles.size(), material);
    // Orient outward (the construction above winds one way; flip if inward).
    for (Triangle& t : o.triangles) {
        const Vec3 a = o.positions[t[0]], b = o.positions[t[1]], c = o.positions[t[2]];
        if (dot(cross(b - a, c - a), a + b + c) < 0) std::swap(t[1], t[2]);
    }
    return o;
}

double polygonArea(const std::vector<Vec3>& p) {
    Vec3 s;
    for (std::size_t i = 1; i + 1 < p.size(); ++i) s += cross(p[i] - p[0], p[i + 1] - p[0]);
    return 0.5 * length(s);
}

TEST(LightProxyFit, AQuadIsItsOwnPolygonFacingItsFront) {
    Object o;
    addQuad(o, {-0.5, 2, -0.25}, {0.5, 2, -0.25}, {0.5, 2, 0.25}, {-0.5, 2, 0.25}, 1); // CCW seen from below (−Y)
    const LightProxy p = fitLightProxy(o, materials());
    ASSERT_EQ(p.shape, LightProxy::Shape::Polygons) << p.reason;
    ASSERT_EQ(p.polygons.size(), 1u);
    EXPECT_EQ(p.polygons[0].size(), 4u);
    EXPECT_FALSE(p.twoSided);
    EXPECT_NEAR(polygonArea(p.polygons[0]), 0.5, 1e-12);
    EXPECT_LE(p.fitError, 1e-12); // the quad is its hull
    // Its front faces down (−Y), like a ceiling light: the prepared polygon's normal says so.
    const lobe::LightPolygon prepared = lobe::makeLightPolygon(p.polygons[0], false, "test");
    EXPECT_LT(prepared.normal.y, -1 + 1e-12);
}

TEST(LightProxyFit, ADiskOfManySegmentsIsSplitIntoFanPieces) {
    Object o;
    const int segments = 64;
    o.positions.push_back({0, 0, 0});
    for (int k = 0; k < segments; ++k)
        o.positions.push_back({std::cos(2 * kPi * k / segments), 0, -std::sin(2 * kPi * k / segments)});
    for (int k = 0; k < segments; ++k)
        o.triangles.push_back({0, std::uint32_t(1 + k), std::uint32_t(1 + (k + 1) % segments)});
    o.triangleMaterials.assign(o.triangles.size(), 2);
    const LightProxy p = fitLightProxy(o, materials());
    ASSERT_EQ(p.shape, LightProxy::Shape::Polygons) << p.reason;
    EXPECT_TRUE(p.twoSided);
    EXPECT_LE(int(p.polygons.size()), kMaxLightProxyPolygons);
    double area = 0;
    for (const auto& polygon : p.polygons) {
        EXPECT_LE(int(polygon.size()), lobe::kMaxLightVertices);
        area += polygonArea(polygon);
    }
    // 64 segments need 11 fan pieces of 8 vertices; dropping the hull vertex
    // that carries the least area, 14 times down to 50 (8 pieces), takes 14
    // non-adjacent vertices of the regular 64-gon, each the triangle of it and
    // its neighbours: (1 − cos θ)·sin θ, θ = 2π/64, on the unit circle.
    const double theta = 2 * kPi / segments;
    const double disk = 0.5 * segments * std::sin(theta);
    const double lost = 14 * (1 - std::cos(theta)) * std::sin(theta);
    EXPECT_NEAR(area, disk - lost, 1e-12) << "pieces " << p.polygons.size();
    EXPECT_NEAR(p.fitError, lost / disk, 1e-9); // the emitter fills its hull exactly: only the dropped area counts
}

TEST(LightProxyFit, AnLShapedPanelIsMergedIntoConvexPieces) {
    Object o; // three unit squares in the plane y = 0, facing +Y
    addQuad(o, {0, 0, 0}, {0, 0, -1}, {1, 0, -1}, {1, 0, 0}, 1);
    addQuad(o, {1, 0, 0}, {1, 0, -1}, {2, 0, -1}, {2, 0, 0}, 1);
    addQuad(o, {0, 0, -1}, {0, 0, -2}, {1, 0, -2}, {1, 0, -1}, 1);
    const LightProxy p = fitLightProxy(o, materials());
    ASSERT_EQ(p.shape, LightProxy::Shape::Polygons) << p.reason;
    double area = 0;
    for (const auto& polygon : p.polygons) area += polygonArea(polygon);
    EXPECT_NEAR(area, 3, 1e-12); // exactly the emitter: the pieces tile it
    EXPECT_LE(p.polygons.size(), 3u);
    EXPECT_LE(p.fitError, 1e-12);
}

TEST(LightProxyFit, AUvSphereIsASphereOfEqualArea) {
    const Object o = uvSphere(0.4, 48, 96, 1);
    const LightProxy p = fitLightProxy(o, materials());
    ASSERT_EQ(p.shape, LightProxy::Shape::Sphere) << p.reason;
    EXPECT_NEAR(length(p.centre), 0, 1e-9);
    // A 48 × 96 UV sphere's area is within (π/48)²/… of 4πr²: its faces sit
    // at most r(1 − cos(π/96)) ≈ 5.4e-4 r inside the sphere.
    EXPECT_NEAR(p.radius, 0.4, 0.4 * 1e-3);
    EXPECT_LE(p.fitError, 1.5e-3);
}

TEST(LightProxyFit, ABoxLightIsItsSixFaces) {
    Object o; // a unit cube emitting outward
    const double h = 0.5;
    addQuad(o, {-h, h, -h}, {-h, h, h}, {h, h, h}, {h, h, -h}, 1);     // +Y
    addQuad(o, {-h, -h, -h}, {h, -h, -h}, {h, -h, h}, {-h, -h, h}, 1); // −Y
    addQuad(o, {h, -h, -h}, {h, h, -h}, {h, h, h}, {h, -h, h}, 1);     // +X
    addQuad(o, {-h, -h, -h}, {-h, -h, h}, {-h, h, h}, {-h, h, -h}, 1); // −X
    addQuad(o, {-h, -h, h}, {h, -h, h}, {h, h, h}, {-h, h, h}, 1);     // +Z
    addQuad(o, {-h, -h, -h}, {-h, h, -h}, {h, h, -h}, {h, -h, -h}, 1); // −Z
    const LightProxy p = fitLightProxy(o, materials());
    ASSERT_EQ(p.shape, LightProxy::Shape::Polygons) << p.reason;
    EXPECT_EQ(p.polygons.size(), 6u);
    for (const auto& polygon : p.polygons) {
        const lobe::LightPolygon prepared = lobe::makeLightPolygon(polygon, false, "face");
        EXPECT_NEAR(dot(prepared.normal, prepared.centroid), 0.5, 1e-12) << "each face faces outward";
    }
    // From outside, the faces' lobes add up to the cube's solid angle: at g = 0,
    // I = Ω/4π for the three faces seen from (2, 1.5, 1).
    const Vec3 x(2, 1.5, 1), v = normalize(Vec3(-1, -0.2, 0.3));
    double sum = 0;
    for (const auto& polygon : p.polygons)
        sum += lobe::polygonLobeExact(lobe::makeLightPolygon(polygon, false, "face"), x, v, 0.0).integral;
    double omega = 0;
    for (const auto& polygon : p.polygons) omega += lobe::solidAngle(lobe::makeLightPolygon(polygon, false, "face"), x);
    EXPECT_NEAR(sum, omega / (4 * kPi), 1e-12);
}

TEST(LightProxyFit, WhatFitsNoProxyIsSaidWhy) {
    Object folded; // two quads at 90° facing into the fold (a corner reflector): neither planar nor convex
    addQuad(folded, {0, 0, 0}, {1, 0, 0}, {1, 0, -1}, {0, 0, -1}, 1); // faces +Y
    addQuad(folded, {0, 0, 0}, {0, 0, -1}, {0, 1, -1}, {0, 1, 0}, 1); // faces +X
    const LightProxy p = fitLightProxy(folded, materials());
    EXPECT_EQ(p.shape, LightProxy::Shape::None);
    EXPECT_NE(p.reason.find("not planar"), std::string::npos) << p.reason;
    EXPECT_NE(p.reason.find("not convex"), std::string::npos) << p.reason;
    Object mixed;
    addQuad(mixed, {0, 0, 0}, {0, 0, -1}, {1, 0, -1}, {1, 0, 0}, 1);
    addQuad(mixed, {2, 0, 0}, {2, 0, -1}, {3, 0, -1}, {3, 0, 0}, 2);
    EXPECT_EQ(fitLightProxy(mixed, materials()).reason, "its emitting triangles mix one- and two-sided materials");
    Object dark;
    addQuad(dark, {0, 0, 0}, {0, 0, -1}, {1, 0, -1}, {1, 0, 0}, 0);
    EXPECT_EQ(fitLightProxy(dark, materials()).reason, "no emitting triangles");
    // A two-sided closed emitter cannot use its faces (they overlap from outside).
    const LightProxy ball = fitLightProxy(uvSphere(1, 8, 16, 2), materials());
    EXPECT_EQ(ball.shape, LightProxy::Shape::None);
    EXPECT_NE(ball.reason.find("two-sided and not planar"), std::string::npos) << ball.reason;
}

// A closed UV sphere: one vertex per pole, outward winding.
Object closedSphere(double r, int lat, int lon) {
    Object o;
    o.positions.push_back(Vec3(0, r, 0));
    for (int i = 1; i < lat; ++i)
        for (int j = 0; j < lon; ++j) {
            const double th = kPi * i / lat, ph = 2 * kPi * j / lon;
            o.positions.push_back(Vec3(r * std::sin(th) * std::cos(ph), r * std::cos(th), r * std::sin(th) * std::sin(ph)));
        }
    o.positions.push_back(Vec3(0, -r, 0));
    const std::uint32_t south = std::uint32_t(o.positions.size() - 1);
    auto at = [&](int i, int j) { return std::uint32_t(1 + (i - 1) * lon + (j % lon)); };
    for (int j = 0; j < lon; ++j) {
        o.triangles.push_back({0, at(1, j + 1), at(1, j)});
        o.triangles.push_back({south, at(lat - 1, j), at(lat - 1, j + 1)});
    }
    for (int i = 1; i + 1 < lat; ++i)
        for (int j = 0; j < lon; ++j) {
            o.triangles.push_back({at(i, j), at(i, j + 1), at(i + 1, j)});
            o.triangles.push_back({at(i, j + 1), at(i + 1, j + 1), at(i + 1, j)});
        }
    for (Triangle& t : o.triangles) {
        const Vec3 a = o.positions[t[0]], b = o.positions[t[1]], c = o.positions[t[2]];
        if (dot(cross(b - a, c - a), a + b + c) < 0) std::swap(t[1], t[2]);
    }
    o.triangleMaterials.assign(o.triangles.size(), 0);
    return o;
}

// The default r_min: an object that fills its bounding sphere (a closed UV
// sphere: faces within r(1 − cos(π/lat)) of it) gets its first shell just
// outside; a cube (surface 1/√3 of its radius from the centre) and an open
// quad keep 0.2 × R.
TEST(LayoutPlan, FirstShellOutsideAnObjectThatFillsItsBoundingSphere) {
    Scene scene;
    scene.sourcePath = "layout.gltf";
    scene.materials = materials();
    bake::BakeParameters parameters;
    auto rMinOf = [&](Object o) {
        o.name = std::string("obj");
        o.nodeName = o.name;
        const bake::detail::PreparedObject prepared = bake::detail::prepareObject(scene, o, parameters, {});
        const ShellLayout layout =
            bake::detail::planLayout(prepared, parameters, FieldKind::ObjectOcclusion, 0.0, "layout.gltf: obj");
        return layout.rMin / prepared.radius;
    };
    EXPECT_DOUBLE_EQ(rMinOf(closedSphere(0.4, 16, 32)), bake::detail::kRMinOutsideFilled);
    Object cube;
    const double h = 0.5;
    addQuad(cube, {-h, h, -h}, {-h, h, h}, {h, h, h}, {h, h, -h}, 0);
    addQuad(cube, {-h, -h, -h}, {h, -h, -h}, {h, -h, h}, {-h, -h, h}, 0);
    addQuad(cube, {h, -h, -h}, {h, h, -h}, {h, h, h}, {h, -h, h}, 0);
    addQuad(cube, {-h, -h, -h}, {-h, -h, h}, {-h, h, h}, {-h, h, -h}, 0);
    addQuad(cube, {-h, -h, h}, {h, -h, h}, {h, h, h}, {-h, h, h}, 0);
    addQuad(cube, {-h, -h, -h}, {-h, h, -h}, {h, h, -h}, {h, -h, -h}, 0);
    EXPECT_DOUBLE_EQ(rMinOf(cube), 0.2);
    Object quad;
    addQuad(quad, {-h, 0, -h}, {-h, 0, h}, {h, 0, h}, {h, 0, -h}, 0);
    EXPECT_DOUBLE_EQ(rMinOf(quad), 0.2);
    parameters.rMin = 0.05; // an explicit r_min wins
    EXPECT_NEAR(rMinOf(closedSphere(0.4, 16, 32)), 0.05 / 0.4, 1e-9); // the radius is 0.4 to rounding
}

} // namespace
} // namespace haze::scene
