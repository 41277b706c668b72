// The reference renderer against independent quadrature: a spherical emitter
// in fog, no occluder (docs/method.md §5).

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "analytic_fields.h"
#include "haze/format/error.h"
#include "haze/view/render.h"
#include "render_internal.h"

namespace haze::view {
namespace {

using test::kPi;

constexpr double kRadius = 0.5;

scene::Scene emitterScene(const Vec3& emission, const scene::Camera& camera, double sigmaT, double sigmaS, double g,
                          double radius = kRadius) {
    scene::Scene s = test::baseScene(emission);
    s.objects.push_back(test::uvSphere("Lamp", radius, 64, 128, 1, test::translation({0, 0, 0})));
    s.cameras.push_back(camera);
    s.medium.sigmaT = sigmaT;
    s.medium.sigmaS = sigmaS;
    s.medium.g = g;
    return s;
}

// ∫ over the cap of the sphere (c, a) seen from x of e^(−σt·d)·HG(ω·v) dω by
// Gauss–Legendre in s (cos θ = cos α + (1 − cos α)·s²) times the midpoint
// rule in φ, with `n` and `4n` nodes (test::capIntegral is n = 32, 2n in φ;
// a lobe of g = 0.9 near a cap that fills half the sky needs more).
double capIntegralFine(const Vec3& x, const Vec3& c, double a, const Vec3& v, double sigmaT, double g, int n) {
    const Vec3 toC = c - x;
    const double r = length(toC);
    const Vec3 axis = toC / r;
    const Vec3 helper = std::abs(axis.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    const Vec3 e1 = normalize(cross(helper, axis)), e2 = cross(axis, e1);
    const double cosAlpha = std::sqrt(std::max(0.0, 1 - (a / r) * (a / r)));
    std::vector<double> s, w;
    test::gaussLegendre(n, 0, 1, s, w);
    const int nPhi = 4 * n;
    double sum = 0;
    for (std::size_t q = 0; q < s.size(); ++q) {
        const double t = cosAlpha + (1 - cosAlpha) * s[q] * s[q];
        const double jac = 2 * (1 - cosAlpha) * s[q];
        const double sinT = std::sqrt(std::max(0.0, 1 - t * t));
        const double att = std::exp(-sigmaT * test::nearSurfaceDistance(r, a, t));
        double ring = 0;
        for (int k = 0; k < nPhi; ++k) {
            const double phi = 2 * kPi * (k + 0.5) / nPhi;
            const Vec3 omega = axis * t + e1 * (sinT * std::cos(phi)) + e2 * (sinT * std::sin(phi));
            ring += test::hg(g, dot(omega, v));
        }
        sum += w[q] * jac * att * ring * (2 * kPi / nPhi);
    }
    return sum;
}

// The airlight of the ray o + t·v, t ∈ [0, tMax), with capIntegralFine at
// `n` nodes and `n` Gauss–Legendre nodes per t panel, panels refined near
// the closest approach tc (where a narrow lobe makes the integrand peak).
double airlightQuadratureFine(const Vec3& o, const Vec3& v, const Vec3& c, double a, double sigmaT, double sigmaS,
                              double g, double tMax, int n) {
    const double tc = std::max(0.0, dot(c - o, v));
    std::vector<double> edges = {0};
    for (double e : {tc - 2, tc - 1, tc - 0.5, tc - 0.25, tc, tc + 0.25, tc + 0.5, tc + 1, tc + 2, tc + 10, tc + 80})
        if (e > edges.back()) edges.push_back(e);
    double total = 0;
    std::vector<double> t, w;
    for (std::size_t p = 0; p + 1 < edges.size(); ++p) {
        const double lo = std::min(edges[p], tMax), hi = std::min(edges[p + 1], tMax);
        if (hi <= lo) continue;
        test::gaussLegendre(n, lo, hi, t, w);
        for (std::size_t q = 0; q < t.size(); ++q)
            total += w[q] * sigmaS * std::exp(-sigmaT * t[q]) * capIntegralFine(o + v * t[q], c, a, v, sigmaT, g, n);
    }
    return total;
}

// Airlight of the ray o + t·v, t ∈ [0, tMax), by Gauss–Legendre panels.
double airlightQuadrature(const Vec3& o, const Vec3& v, const Vec3& c, double a, double sigmaT, double sigmaS, double g,
                          double tMax) {
    const double tc = std::max(0.0, dot(c - o, v));
    std::vector<double> edges = {0, std::max(0.0, tc - 2), tc, tc + 2, tc + 10, tc + 80};
    double total = 0;
    std::vector<double> t, w;
    for (std::size_t p = 0; p + 1 < edges.size(); ++p) {
        const double lo = std::min(edges[p], tMax), hi = std::min(edges[p + 1], tMax);
        if (hi <= lo) continue;
        test::gaussLegendre(64, lo, hi, t, w);
        for (std::size_t q = 0; q < t.size(); ++q)
            total += w[q] * sigmaS * std::exp(-sigmaT * t[q]) * test::capIntegral(o + v * t[q], c, a, v, sigmaT, g);
    }
    return total;
}

// Distance to the true sphere along the ray (∞ if none).
double sphereHit(const Vec3& o, const Vec3& v, const Vec3& c, double a) {
    const double b = dot(c - o, v);
    const double disc = b * b - (dot(c - o, c - o) - a * a);
    return disc < 0 ? INFINITY : b - std::sqrt(disc);
}

struct Estimate {
    double mean = 0, standardError = 0;
};

// Mean and standard error of one pixel's channel over `seeds` independent renders.
std::vector<Estimate> estimatePixels(const scene::Scene& s, RenderSettings settings, int seeds,
                                     const std::vector<std::pair<int, int>>& pixels, const char* layer,
                                     unsigned strategies = detail::kStrategyDefault) {
    std::vector<std::vector<double>> values(pixels.size());
    for (int k = 0; k < seeds; ++k) {
        settings.seed = std::uint64_t(1000 + k);
        const Image image = detail::renderReference(s, settings, strategies);
        const Layer* l = image.find(layer);
        for (std::size_t p = 0; p < pixels.size(); ++p)
            values[p].push_back(
                l->pixels[(std::size_t(pixels[p].second) * image.width + std::size_t(pixels[p].first)) * 3]);
    }
    std::vector<Estimate> out;
    for (const std::vector<double>& v : values) {
        Estimate e;
        for (double x : v) e.mean += x;
        e.mean /= double(v.size());
        double var = 0;
        for (double x : v) var += (x - e.mean) * (x - e.mean);
        e.standardError = std::sqrt(var / double(v.size() - 1) / double(v.size()));
        out.push_back(e);
    }
    return out;
}

TEST(RenderReference, UvSphereIsOutwardFacing) {
    const scene::Object o = test::uvSphere("S", 1.0, 8, 16, 0, {});
    for (const scene::Triangle& t : o.triangles) {
        const Vec3 n = cross(o.positions[t[1]] - o.positions[t[0]], o.positions[t[2]] - o.positions[t[0]]);
        const Vec3 centroid = (o.positions[t[0]] + o.positions[t[1]] + o.positions[t[2]]) / 3.0;
        EXPECT_GT(dot(n, centroid), 0);
    }
}

// Spherical emitter in fog, seen from 4 m: the airlight of a ray that passes
// beside it and of one that ends on it, against nested Gauss–Legendre
// quadrature of docs/method.md §2. 8 seeds × 1024 spp per pixel.
TEST(RenderReference, MatchesQuadratureForSphericalEmitter) {
    const double sigmaT = 0.2, sigmaS = 0.16, g = 0.3;
    const Vec3 emission(2, 1, 0.5);
    const scene::Camera cam = test::lookAt("cam", {0, 0, 4}, {0, 0, 0}, 0.7);
    const scene::Scene s = emitterScene(emission, cam, sigmaT, sigmaS, g);
    RenderSettings settings;
    settings.method = RenderMethod::Reference;
    settings.width = settings.height = 15;
    settings.spp = 1024;
    settings.threads = 2;
    const std::vector<std::pair<int, int>> pixels = {{7, 2}, {7, 7}, {12, 9}, {4, 5}};
    const std::vector<Estimate> est = estimatePixels(s, settings, 8, pixels, "airlight");
    const PinholeCamera camera(cam, settings.width, settings.height);
    for (std::size_t p = 0; p < pixels.size(); ++p) {
        const Vec3 v = camera.pixelDirection(pixels[p].first, pixels[p].second);
        const double tMax = sphereHit(camera.origin(), v, {0, 0, 0}, kRadius);
        const double quad = emission.x * airlightQuadrature(camera.origin(), v, {0, 0, 0}, kRadius, sigmaT, sigmaS, g, tMax);
        const double rel = std::abs(est[p].mean - quad) / quad;
        std::printf("pixel (%d,%d)%s: reference %.6g ± %.2g (SE), quadrature %.6g, relative error %.3f%%\n",
                    pixels[p].first, pixels[p].second, std::isfinite(tMax) ? " (ends on the emitter)" : "",
                    est[p].mean, est[p].standardError, quad, 100 * rel);
        EXPECT_LT(rel, 0.01) << "reference " << est[p].mean << ", quadrature " << quad;
        // Unbiased up to the faceting of the 64×128 UV sphere (≈0.1% of its solid angle).
        EXPECT_LT(std::abs(est[p].mean - quad), 4 * est[p].standardError + 2e-3 * quad)
            << "reference " << est[p].mean << " ± " << est[p].standardError << ", quadrature " << quad;
    }
}

// The visible emitter: L_e·e^(−σt·t_hit) exactly.
TEST(RenderReference, VisibleEmitterIsAttenuated) {
    const double sigmaT = 0.2;
    const scene::Camera cam = test::lookAt("cam", {0, 0, 4}, {0, 0, 0}, 0.7);
    const scene::Scene s = emitterScene({2, 1, 0.5}, cam, sigmaT, 0.1, 0);
    RenderSettings settings;
    settings.method = RenderMethod::Reference;
    settings.width = settings.height = 15;
    settings.spp = 4;
    const Image image = renderReference(s, settings);
    const std::size_t centre = 7 * 15 + 7;
    const double t = image.find("depth")->pixels[centre];
    EXPECT_NEAR(t, 3.5, 2e-3);
    EXPECT_NEAR(image.find("surface")->pixels[centre * 3], 2 * std::exp(-sigmaT * t), 1e-5);
    EXPECT_NEAR(image.find("surface")->pixels[centre * 3 + 2], 0.5 * std::exp(-sigmaT * t), 1e-5);
    EXPECT_TRUE(std::isinf(image.find("depth")->pixels[0]));
    EXPECT_EQ(image.find("surface")->pixels[0], 0.f);
}

// Surface lighting in clear air: a floor point at height h below a sphere of
// radiance L_e gets E = π·L_e·(a/h)², so its radiance is albedo·L_e·(a/h)².
TEST(RenderReference, LambertianFloorUnderSphereMatchesClosedForm) {
    scene::Scene s = test::baseScene({3, 3, 3});
    const double h = 2.0;
    s.objects.push_back(test::uvSphere("Lamp", kRadius, 64, 128, 1, test::translation({0, h, 0})));
    s.objects.push_back(test::floorQuad("Floor", 0, 4, 0));
    s.cameras.push_back(test::lookAt("cam", {0, 1, 3}, {0, 0, 0}, 0.5));
    s.medium.sigmaT = 0;
    s.medium.sigmaS = 0;
    RenderSettings settings;
    settings.method = RenderMethod::Reference;
    settings.width = settings.height = 11;
    settings.spp = 4096;
    const Image image = renderReference(s, settings);
    const PinholeCamera camera(s.cameras[0], 11, 11);
    const std::size_t centre = 5 * 11 + 5;
    const double t = image.find("depth")->pixels[centre];
    const Vec3 x = camera.origin() + camera.pixelDirection(5, 5) * t;
    const double dist = length(Vec3(0, h, 0) - x);
    const double cosN = h / dist;                              // floor normal +Y to the centre
    const double expected = 0.8 * 3 * (kRadius / dist) * (kRadius / dist) * cosN; // albedo/π · π L_e sin²α cosθ
    const double got = image.find("surface")->pixels[centre * 3];
    std::printf("floor: reference %.6g, closed form %.6g\n", got, expected);
    EXPECT_NEAR(got, expected, 0.01 * expected);
    EXPECT_EQ(image.find("airlight")->pixels[centre * 3], 0.f); // σs = 0
}

// Error ∝ 1/√spp: the spread over seeds falls ≥ 3× from 64 to 1024 spp
// (4× for plain Monte Carlo; the stratified lattice may do better).
TEST(RenderReference, ConvergesWithSamples) {
    const scene::Camera cam = test::lookAt("cam", {0, 0, 4}, {0, 0, 0}, 0.7);
    const scene::Scene s = emitterScene({2, 1, 0.5}, cam, 0.2, 0.16, 0.3);
    RenderSettings settings;
    settings.method = RenderMethod::Reference;
    settings.width = settings.height = 15;
    const std::vector<std::pair<int, int>> pixels = {{7, 2}, {12, 9}};
    settings.spp = 64;
    const std::vector<Estimate> low = estimatePixels(s, settings, 16, pixels, "airlight");
    settings.spp = 1024;
    const std::vector<Estimate> high = estimatePixels(s, settings, 16, pixels, "airlight");
    for (std::size_t p = 0; p < pixels.size(); ++p) {
        std::printf("pixel (%d,%d): SE %.3g at 64 spp, %.3g at 1024 spp (ratio %.2f; 1/sqrt(spp) gives 4)\n",
                    pixels[p].first, pixels[p].second, low[p].standardError, high[p].standardError,
                    low[p].standardError / high[p].standardError);
        EXPECT_GT(low[p].standardError / high[p].standardError, 3.0);
        EXPECT_NEAR(low[p].mean, high[p].mean, 4 * low[p].standardError);
    }
}

// Strong forward (g = 0.9) and backward (g = −0.5) scattering from a small
// spherical emitter (r = 0.2 m) seen from 4 m, for the default strategies
// (A + C + D) and for A + B + C and A + B + D (each set is unbiased by itself:
// C's and D's densities next to B's), against
// quadrature at two resolutions (their difference bounds the quadrature's
// error, asserted below 1e-3). Tolerance: 4 standard errors from 8 seeds ×
// 512 spp plus the faceting of the UV sphere (2e-3, as above).
TEST(RenderReference, MatchesQuadratureAtStrongForwardAndBackwardScattering) {
    const double sigmaT = 0.2, sigmaS = 0.16, radius = 0.2;
    const Vec3 emission(2, 1, 0.5);
    const scene::Camera cam = test::lookAt("cam", {0, 0, 4}, {0, 0, 0}, 0.5);
    RenderSettings settings;
    settings.method = RenderMethod::Reference;
    settings.width = settings.height = 15;
    settings.spp = 512;
    settings.threads = 2;
    // Beside the lamp (two distances), and ending on it.
    const std::vector<std::pair<int, int>> pixels = {{7, 5}, {7, 3}, {10, 10}, {7, 7}};
    const PinholeCamera camera(cam, settings.width, settings.height);
    const struct {
        const char* name;
        unsigned set;
    } sets[] = {{"A+C+D (default)", detail::kStrategyDefault},
                {"A+B+C", detail::kStrategyArea | detail::kStrategyCone | detail::kStrategyPhase},
                {"A+B+D", detail::kStrategyArea | detail::kStrategyCone | detail::kStrategyPhaseCone}};
    for (const double g : {0.9, -0.5}) {
        const scene::Scene s = emitterScene(emission, cam, sigmaT, sigmaS, g, radius);
        std::vector<double> quad;
        for (const auto& px : pixels) {
            const Vec3 v = camera.pixelDirection(px.first, px.second);
            const double tMax = sphereHit(camera.origin(), v, {0, 0, 0}, radius);
            const auto quadrature = [&](int n) {
                return airlightQuadratureFine(camera.origin(), v, {0, 0, 0}, radius, sigmaT, sigmaS, g, tMax, n);
            };
            const double coarse = quadrature(32), fine = quadrature(64);
            EXPECT_LT(std::abs(fine - coarse), 1e-3 * fine)
                << "quadrature at g = " << g << ": " << coarse << " vs " << fine;
            quad.push_back(emission.x * fine);
        }
        for (const auto& set : sets) {
            const std::vector<Estimate> est = estimatePixels(s, settings, 8, pixels, "airlight", set.set);
            for (std::size_t p = 0; p < pixels.size(); ++p) {
                std::printf("g = %.1f, %s, pixel (%d,%d): reference %.6g ± %.2g (SE), quadrature %.6g (%.2f SE)\n", g,
                            set.name, pixels[p].first, pixels[p].second, est[p].mean, est[p].standardError, quad[p],
                            (est[p].mean - quad[p]) / est[p].standardError);
                EXPECT_LT(std::abs(est[p].mean - quad[p]), 4 * est[p].standardError + 2e-3 * quad[p])
                    << set.name << ", g = " << g << ": reference " << est[p].mean << " ± " << est[p].standardError
                    << ", quadrature " << quad[p];
            }
        }
    }
}

// With an occluder (a ball between the lamp and the rays, g = 0.9): the
// default strategies (A + C + D) agree with the two-strategy estimator A + B within 4
// combined standard errors (8 seeds × 512 spp each), in the shadow, at its
// edge and outside it.
TEST(RenderReference, AllStrategiesAgreeWithTwoStrategiesBehindAnOccluder) {
    const scene::Camera cam = test::lookAt("cam", {0, 0, 4}, {0, 0, 0}, 0.6);
    scene::Scene s = emitterScene({2, 1, 0.5}, cam, 0.2, 0.16, 0.9, 0.2);
    s.objects.push_back(test::uvSphere("Ball", 0.15, 32, 64, 0, test::translation({0.1, 0.05, 0.6})));
    RenderSettings settings;
    settings.method = RenderMethod::Reference;
    settings.width = settings.height = 15;
    settings.spp = 512;
    settings.threads = 2;
    const std::vector<std::pair<int, int>> pixels = {{7, 5}, {8, 6}, {6, 8}, {9, 7}, {7, 10}};
    const std::vector<Estimate> all = estimatePixels(s, settings, 8, pixels, "airlight");
    const std::vector<Estimate> two =
        estimatePixels(s, settings, 8, pixels, "airlight", detail::kStrategyArea | detail::kStrategyCone);
    for (std::size_t p = 0; p < pixels.size(); ++p) {
        const double se = std::hypot(all[p].standardError, two[p].standardError);
        std::printf("occluded, pixel (%d,%d): A+C+D %.6g ± %.2g, A+B %.6g ± %.2g (%.2f combined SE)\n", pixels[p].first,
                    pixels[p].second, all[p].mean, all[p].standardError, two[p].mean, two[p].standardError,
                    (all[p].mean - two[p].mean) / se);
        EXPECT_LT(std::abs(all[p].mean - two[p].mean), 4 * se)
            << "A+C+D " << all[p].mean << " ± " << all[p].standardError << ", A+B " << two[p].mean << " ± "
            << two[p].standardError;
    }
}

TEST(RenderReference, RefusesAStrategySetWithoutAOrB) {
    const scene::Scene s = emitterScene({2, 1, 0.5}, test::lookAt("cam", {0, 0, 4}, {0, 0, 0}, 0.7), 0.2, 0.16, 0.3);
    RenderSettings settings;
    settings.width = settings.height = 4;
    EXPECT_THROW(detail::renderReference(s, settings, detail::kStrategyPhase), Error);
    EXPECT_THROW(detail::renderReference(s, settings, 16), Error);
}

TEST(RenderReference, DeterministicPerSeedForAnyThreadCount) {
    const scene::Camera cam = test::lookAt("cam", {0, 0, 4}, {0, 0, 0}, 0.7);
    const scene::Scene s = emitterScene({2, 1, 0.5}, cam, 0.2, 0.16, 0.3);
    RenderSettings settings;
    settings.method = RenderMethod::Reference;
    settings.width = 16;
    settings.height = 12;
    settings.spp = 16;
    settings.seed = 7;
    settings.threads = 1;
    const Image a = renderReference(s, settings);
    settings.threads = 3;
    const Image b = renderReference(s, settings);
    settings.seed = 8;
    const Image c = renderReference(s, settings);
    EXPECT_EQ(a.find("combined")->pixels, b.find("combined")->pixels);
    EXPECT_NE(a.find("combined")->pixels, c.find("combined")->pixels);
}

} // namespace
} // namespace haze::view
