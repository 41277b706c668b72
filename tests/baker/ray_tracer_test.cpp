// RayTracer (Embree): analytic hits on a quad, facing, limits, batched ≡
// single, ids, errors, and a throughput probe (disabled by default).

#include <chrono>
#include <cmath>
#include <limits>
#include <random>
#include <thread>

#include "haze/scene/ray_tracer.h"
#include "scene_test_util.h"

using namespace haze;
using namespace haze::scene;
using namespace haze::scene::test;

namespace {

const std::vector<Vec3> kQuad = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
const std::vector<Triangle> kQuadCcw = {{0, 1, 2}, {0, 2, 3}}; // front faces +z
const std::vector<Triangle> kQuadCw = {{0, 2, 1}, {0, 3, 2}};  // front faces −z

Ray ray(Vec3 o, Vec3 d, float tNear = 0, float tFar = 1e30f) {
    Ray r;
    r.origin[0] = float(o.x), r.origin[1] = float(o.y), r.origin[2] = float(o.z);
    r.direction[0] = float(d.x), r.direction[1] = float(d.y), r.direction[2] = float(d.z);
    r.tNear = tNear;
    r.tFar = tFar;
    return r;
}

/// A closed UV sphere of radius r around c: (2·stacks·slices) triangles, CCW outward.
void sphere(Vec3 c, double r, int stacks, int slices, std::vector<Vec3>& p, std::vector<Triangle>& t) {
    const double pi = 3.14159265358979323846;
    p.clear(), t.clear();
    for (int i = 0; i <= stacks; ++i)
        for (int j = 0; j < slices; ++j) {
            const double th = pi * i / stacks, ph = 2 * pi * j / slices;
            p.push_back(c + Vec3{std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)} * r);
        }
    auto at = [&](int i, int j) { return std::uint32_t(i * slices + (j % slices)); };
    for (int i = 0; i < stacks; ++i)
        for (int j = 0; j < slices; ++j) {
            t.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
            t.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
        }
}

std::vector<Ray> randomRays(std::size_t n, std::uint32_t seed, float extent) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-extent, extent), dir(-1, 1), len(0.5f, 3.0f);
    std::vector<Ray> rays(n);
    for (Ray& r : rays) {
        for (int k = 0; k < 3; ++k) r.origin[k] = pos(rng), r.direction[k] = dir(rng);
        r.tNear = 0;
        r.tFar = len(rng) * extent;
    }
    return rays;
}

} // namespace

TEST(RayTracer, QuadHitAtKnownDistanceWithBarycentrics) {
    RayTracer rt;
    rt.addMesh(3, kQuad, kQuadCcw);
    rt.commit();
    // (0.75, 0.25) lies in triangle 0 = v0 + u(v1−v0) + v(v2−v0) with u = 0.5, v = 0.25.
    Hit h = rt.intersect(ray({0.75, 0.25, 2}, {0, 0, -1}));
    ASSERT_TRUE(h.hit());
    EXPECT_FLOAT_EQ(h.t, 2);
    EXPECT_EQ(h.geometryId, 3u);
    EXPECT_EQ(h.primitiveId, 0u);
    EXPECT_NEAR(h.u, 0.5, 1e-6);
    EXPECT_NEAR(h.v, 0.25, 1e-6);
    EXPECT_TRUE(h.frontFacing); // from +z onto the CCW side
    // t is in units of |direction|.
    h = rt.intersect(ray({0.25, 0.75, 2}, {0, 0, -4}));
    EXPECT_FLOAT_EQ(h.t, 0.5);
    EXPECT_EQ(h.primitiveId, 1u);
    // From below: back face.
    h = rt.intersect(ray({0.75, 0.25, -3}, {0, 0, 1}));
    EXPECT_FLOAT_EQ(h.t, 3);
    EXPECT_FALSE(h.frontFacing);
}

TEST(RayTracer, FrontFacingFollowsOurWinding) {
    RayTracer rt;
    rt.addMesh(0, kQuad, kQuadCw);
    rt.commit();
    EXPECT_FALSE(rt.intersect(ray({0.5, 0.3, 1}, {0, 0, -1})).frontFacing);
    EXPECT_TRUE(rt.intersect(ray({0.5, 0.3, -1}, {0, 0, 1})).frontFacing);
}

TEST(RayTracer, Miss) {
    RayTracer rt;
    rt.addMesh(0, kQuad, kQuadCcw);
    rt.commit();
    const Hit h = rt.intersect(ray({2, 2, 1}, {0, 0, -1}));
    EXPECT_FALSE(h.hit());
    EXPECT_TRUE(std::isinf(h.t));
    EXPECT_EQ(h.primitiveId, Hit::kInvalidId);
    EXPECT_FALSE(rt.occluded(ray({2, 2, 1}, {0, 0, -1})));
}

TEST(RayTracer, OccludedHonoursTNearAndTFar) {
    RayTracer rt;
    rt.addMesh(0, kQuad, kQuadCcw);
    rt.commit();
    const Vec3 o{0.5, 0.4, 2}, d{0, 0, -1}; // the quad is at t = 2
    EXPECT_TRUE(rt.occluded(ray(o, d)));
    EXPECT_TRUE(rt.occluded(ray(o, d, 0, 2.5f)));
    EXPECT_FALSE(rt.occluded(ray(o, d, 0, 1.5f)));
    EXPECT_FALSE(rt.occluded(ray(o, d, 2.5f, 10)));
    EXPECT_FALSE(rt.intersect(ray(o, d, 0, 1.5f)).hit());
    EXPECT_FALSE(rt.intersect(ray(o, d, 2.5f, 10)).hit());
}

TEST(RayTracer, MultipleMeshesReportTheirIds) {
    RayTracer rt;
    std::vector<Vec3> lifted = kQuad;
    for (Vec3& p : lifted) p.z = 1;
    rt.addMesh(42, kQuad, kQuadCcw);
    rt.addMesh(7, lifted, kQuadCcw);
    rt.commit();
    EXPECT_EQ(rt.intersect(ray({0.5, 0.5, 3}, {0, 0, -1})).geometryId, 7u);
    EXPECT_EQ(rt.intersect(ray({0.5, 0.5, 0.5}, {0, 0, -1})).geometryId, 42u);
    EXPECT_EQ(rt.intersect(ray({0.5, 0.5, -1}, {0, 0, 1})).geometryId, 42u);
}

TEST(RayTracer, Errors) {
    RayTracer rt;
    rt.addMesh(1, kQuad, kQuadCcw);
    std::string msg = errorOf([&] { rt.addMesh(1, kQuad, kQuadCcw); });
    EXPECT_NE(msg.find("id already used"), std::string::npos) << msg;
    msg = errorOf([&] { rt.addMesh(2, kQuad, std::vector<Triangle>{{0, 1, 4}}); });
    EXPECT_NE(msg.find("index 4 out of range (4 vertices)"), std::string::npos) << msg;
    msg = errorOf([&] { (void)rt.intersect(ray({0, 0, 1}, {0, 0, -1})); });
    EXPECT_NE(msg.find("before commit()"), std::string::npos) << msg;
    rt.commit();
    EXPECT_TRUE(rt.intersect(ray({0.5, 0.5, 1}, {0, 0, -1})).hit());
}

TEST(RayTracer, BatchedEqualsSingleOn10kRandomRays) {
    RayTracer rt;
    std::vector<Vec3> p;
    std::vector<Triangle> t;
    for (std::uint32_t id = 0; id < 3; ++id) {
        sphere({id * 1.5 - 1.5, 0.3 * id, 0}, 0.8, 16, 24, p, t);
        rt.addMesh(10 + id, p, t);
    }
    rt.commit();
    const std::vector<Ray> rays = randomRays(10007, 1234, 3); // not a multiple of the packet width
    std::vector<Hit> hits(rays.size());
    std::vector<std::uint8_t> occ(rays.size());
    rt.intersect(rays, hits);
    rt.occluded(rays, occ);
    std::size_t nHit = 0, nFront = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const Hit s = rt.intersect(rays[i]);
        ASSERT_EQ(s.geometryId, hits[i].geometryId) << "ray " << i;
        ASSERT_EQ(s.primitiveId, hits[i].primitiveId) << "ray " << i;
        if (s.hit()) {
            EXPECT_NEAR(s.t, hits[i].t, 1e-6f * std::max(1.0f, s.t)) << "ray " << i;
            EXPECT_NEAR(s.u, hits[i].u, 1e-5f);
            EXPECT_NEAR(s.v, hits[i].v, 1e-5f);
            EXPECT_EQ(s.frontFacing, hits[i].frontFacing);
            ++nHit;
            nFront += s.frontFacing;
        } else {
            EXPECT_EQ(s.t, hits[i].t);
        }
        ASSERT_EQ(occ[i] != 0, rt.occluded(rays[i])) << "ray " << i;
        EXPECT_EQ(occ[i] != 0, s.hit()) << "ray " << i;
    }
    // A useful mix: hits and misses, front and back (origins inside spheres).
    EXPECT_GT(nHit, rays.size() / 10);
    EXPECT_LT(nHit, rays.size() * 9 / 10);
    EXPECT_GT(nFront, 0u);
    EXPECT_LT(nFront, nHit);
}

TEST(RayTracer, SoaOccludedFromOneOriginEqualsSingleRays) {
    RayTracer rt;
    std::vector<Vec3> p;
    std::vector<Triangle> t;
    sphere({0, 0, 0}, 1, 16, 24, p, t);
    rt.addMesh(0, p, t);
    rt.commit();
    const float origin[3] = {0.2f, -2.5f, 0.1f}; // outside: the sphere covers part of the view
    constexpr std::size_t kCount = 1003;          // not a multiple of the packet width
    std::vector<float> x(kCount), y(kCount), z(kCount);
    for (std::size_t n = 0; n < kCount; ++n) { // a spiral over the whole sphere of directions
        const double cz = 1 - (n + 0.5) * 2 / kCount, sz = std::sqrt(1 - cz * cz), phi = n * 2.399963229728653;
        x[n] = float(sz * std::cos(phi)), y[n] = float(sz * std::sin(phi)), z[n] = float(cz);
    }
    for (const float tFar : {1e30f, 2.0f}) { // 2: short of the far side, the near side still hits
        std::vector<std::uint8_t> occ(kCount, 7);
        rt.occluded(origin, kCount, x.data(), y.data(), z.data(), tFar, occ.data());
        std::size_t nOccluded = 0;
        for (std::size_t n = 0; n < kCount; ++n) {
            Ray r;
            r.origin[0] = origin[0], r.origin[1] = origin[1], r.origin[2] = origin[2];
            r.direction[0] = x[n], r.direction[1] = y[n], r.direction[2] = z[n];
            r.tFar = tFar;
            ASSERT_LE(occ[n], 1) << "ray " << n;
            ASSERT_EQ(occ[n] != 0, rt.occluded(r)) << "ray " << n << " tFar " << tFar;
            nOccluded += occ[n];
        }
        EXPECT_GT(nOccluded, kCount / 50) << "tFar " << tFar;
        EXPECT_LT(nOccluded, kCount / 2) << "tFar " << tFar;
    }
}

TEST(RayTracer, ConcurrentQueries) {
    RayTracer rt;
    std::vector<Vec3> p;
    std::vector<Triangle> t;
    sphere({0, 0, 0}, 1, 12, 16, p, t);
    rt.addMesh(0, p, t);
    rt.commit();
    const std::vector<Ray> rays = randomRays(4000, 99, 2);
    std::vector<std::uint8_t> expected(rays.size()), a(rays.size()), b(rays.size());
    for (std::size_t i = 0; i < rays.size(); ++i) expected[i] = rt.occluded(rays[i]);
    std::thread t1([&] { rt.occluded(rays, a); });
    std::thread t2([&] { for (std::size_t i = 0; i < rays.size(); ++i) b[i] = rt.intersect(rays[i]).hit(); });
    t1.join();
    t2.join();
    EXPECT_EQ(a, expected);
    EXPECT_EQ(b, expected);
}

// Throughput on ~100k triangles and 1M incoherent rays, one thread. Run with
// --gtest_also_run_disabled_tests --gtest_filter='*Throughput*'.
TEST(RayTracer, DISABLED_Throughput) {
    RayTracer rt;
    std::vector<Vec3> p;
    std::vector<Triangle> t;
    std::uint32_t id = 0;
    for (int k = 0; k < 4; ++k) {
        sphere({k * 1.2 - 1.8, 0.2 * k, 0.1 * k}, 0.7, 90, 140, p, t); // 25,200 triangles each
        rt.addMesh(id++, p, t);
    }
    auto t0 = std::chrono::steady_clock::now();
    rt.commit();
    const double buildMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    const std::vector<Ray> rays = randomRays(1 << 20, 7, 3);
    std::vector<Hit> hits(rays.size());
    std::vector<std::uint8_t> occ(rays.size());
    auto rate = [&](auto&& f) {
        const auto s = std::chrono::steady_clock::now();
        f();
        return double(rays.size()) / std::chrono::duration<double>(std::chrono::steady_clock::now() - s).count();
    };
    for (int rep = 0; rep < 2; ++rep) {
        const double single = rate([&] { for (std::size_t i = 0; i < rays.size(); ++i) hits[i] = rt.intersect(rays[i]); });
        const double batched = rate([&] { rt.intersect(rays, hits); });
        const double occSingle = rate([&] { for (std::size_t i = 0; i < rays.size(); ++i) occ[i] = rt.occluded(rays[i]); });
        const double occBatched = rate([&] { rt.occluded(rays, occ); });
        std::cout << "  build " << buildMs << " ms; intersect single " << single / 1e6 << " M/s, batched "
                  << batched / 1e6 << " M/s; occluded single " << occSingle / 1e6 << " M/s, batched "
                  << occBatched / 1e6 << " M/s\n";
    }
}
