// Spherical triangles (baker/src/bake/spherical_polygon.h): the analytic SH
// projection (Wang & Ramamoorthi 2018) against a closed form and against
// quadrature over the planar triangle written here, Arvo's area-preserving
// map, and the Gauss–Legendre rules.

#include "spherical_polygon.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <string>

#include "haze/format/error.h"

#include "haze/format/sh.h"

namespace haze::bake {
namespace {

constexpr int kOrder = sh::kMaxOrder;
constexpr int kCount = kOrder * kOrder;
using Coefficients = std::array<double, kCount>;

/// ∫ y(ω) over the triangle ABC seen from x, by composite Gauss–Legendre
/// over the planar triangle (p = A + s(B − A) + st(C − B), dA = 2·area·s ds dt,
/// dω = |n·(p − x)| / |p − x|³ dA) on panels × panels cells of 16 points a side.
Coefficients areaQuadrature(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& x, int panels) {
    const GaussRule01& g = gaussRule01(16);
    const Vec3 normal = cross(b - a, c - a);
    const double twiceArea = length(normal);
    const Vec3 unit = normal / twiceArea;
    Coefficients out{};
    std::array<double, kCount> y{};
    for (int ps = 0; ps < panels; ++ps)
        for (int i = 0; i < 16; ++i) {
            const double s = (ps + g.nodes[std::size_t(i)]) / panels, ws = g.weights[std::size_t(i)] / panels;
            for (int pt = 0; pt < panels; ++pt)
                for (int j = 0; j < 16; ++j) {
                    const double t = (pt + g.nodes[std::size_t(j)]) / panels,
                                 wt = g.weights[std::size_t(j)] / panels;
                    const Vec3 d = a + (b - a) * s + (c - b) * (s * t) - x;
                    const double r = length(d);
                    const double jacobian = std::abs(dot(unit, d)) / (r * r * r) * twiceArea * s;
                    sh::evaluateBasis(kOrder, d / r, y.data());
                    for (int k = 0; k < kCount; ++k)
                        out[std::size_t(k)] += ws * wt * jacobian * y[std::size_t(k)];
                }
        }
    return out;
}

/// Rounding of the analytic projection: the edge integrals are O(edge
/// length) and cancel to O(area), so its error is about ε = 1.1e-16 times
/// the perimeter, times the axis solve's conditioning (Frobenius condition
/// below 1e3 for every band).
double roundingBound(const Vec3& a, const Vec3& b, const Vec3& c) {
    const Vec3 v[3] = {a, b, c};
    double perimeter = 0;
    for (int j = 0; j < 3; ++j)
        perimeter += std::acos(std::clamp(dot(v[j], v[(j + 1) % 3]), -1.0, 1.0));
    return 1.1e-16 * 1e3 * perimeter;
}

struct Case {
    Vec3 a, b, c, x;
    const char* what;
};
const Case kCases[] = {
    {{-0.3, 2, -0.3}, {0.3, 2, -0.3}, {0.3, 2, 0.3}, {0.1, 1.0, 0.2}, "light seen from below"},
    {{-0.3, 2, -0.3}, {0.3, 2, -0.3}, {0.3, 2, 0.3}, {2, 0.5, -1}, "light seen obliquely"},
    {{-0.3, 2, -0.3}, {0.3, 2, -0.3}, {0.3, 2, 0.3}, {0.05, 1.9, 0.0}, "light from 10 cm"},
    {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0.1, -0.2, 0.05}, "large triangle"},
    {{5, 3, 4}, {5.01, 3, 4}, {5, 3.01, 4.005}, {0, 0, 0}, "tiny far triangle"},
};

TEST(SphericalPolygon, ProjectionMatchesAreaQuadrature) {
    for (const Case& k : kCases) {
        Coefficients exact{};
        sphericalTriangleProjection(kOrder, normalize(k.a - k.x), normalize(k.b - k.x), normalize(k.c - k.x),
                                    exact.data());
        // The reference at two resolutions: their difference bounds its own error.
        const Coefficients fine = areaQuadrature(k.a, k.b, k.c, k.x, 24),
                           coarse = areaQuadrature(k.a, k.b, k.c, k.x, 12);
        const double rounding =
            roundingBound(normalize(k.a - k.x), normalize(k.b - k.x), normalize(k.c - k.x));
        for (int i = 0; i < kCount; ++i) {
            const double referenceError = std::abs(fine[std::size_t(i)] - coarse[std::size_t(i)]);
            const double tolerance = 4 * referenceError + rounding;
            EXPECT_NEAR(exact[std::size_t(i)], fine[std::size_t(i)], tolerance)
                << k.what << " coefficient " << i << " analytic: " << exact[std::size_t(i)]
                << ", quadrature: " << fine[std::size_t(i)] << " (reference error " << referenceError << ")";
        }
    }
}

TEST(SphericalPolygon, BandOneIsTheIrradianceVector) {
    // ∫_T ω dω = ½ Σ_j Θ_j n_j (closed form), and y_1 = c·(−y, z, −x).
    const double c1 = std::sqrt(3 / (4 * M_PI));
    for (const Case& k : kCases) {
        const Vec3 v[3] = {normalize(k.a - k.x), normalize(k.b - k.x), normalize(k.c - k.x)};
        const double sign = dot(v[0], cross(v[1], v[2])) > 0 ? 1 : -1;
        Vec3 vector;
        for (int j = 0; j < 3; ++j) {
            const Vec3 n = cross(v[j], v[(j + 1) % 3]);
            const double s = length(n);
            vector += n / s * (std::atan2(s, dot(v[j], v[(j + 1) % 3])) * 0.5 * sign);
        }
        Coefficients exact{};
        sphericalTriangleProjection(2, v[0], v[1], v[2], exact.data());
        const double scale = roundingBound(v[0], v[1], v[2]);
        EXPECT_NEAR(exact[1], -c1 * vector.y, scale) << k.what;
        EXPECT_NEAR(exact[2], c1 * vector.z, scale) << k.what;
        EXPECT_NEAR(exact[3], -c1 * vector.x, scale) << k.what;
        EXPECT_NEAR(exact[0], sphericalTriangleArea(v[0], v[1], v[2]) / std::sqrt(4 * M_PI), scale) << k.what;
    }
}

TEST(SphericalPolygon, ArvoMapStaysInsideAndPreservesArea) {
    for (const Case& k : kCases) {
        const Vec3 v[3] = {normalize(k.a - k.x), normalize(k.b - k.x), normalize(k.c - k.x)};
        const SphericalTriangleMap map(v[0], v[1], v[2]);
        const double orientation = dot(v[0], cross(v[1], v[2])) > 0 ? 1 : -1;
        for (int i = 0; i <= 20; ++i)
            for (int j = 0; j <= 20; ++j) {
                const Vec3 p = map.point(map.edgePoint(i / 20.0), j / 20.0);
                EXPECT_NEAR(length(p), 1, 1e-12);
                for (int e = 0; e < 3; ++e)
                    EXPECT_GE(orientation * dot(p, cross(v[e], v[(e + 1) % 3])), -1e-12)
                        << k.what << " point (" << i << ", " << j << ") outside edge " << e;
            }
        // Gauss in (ξ1, η), ξ2 = η²: ∫ y over the triangle converges to the
        // exact projection (the map has constant Jacobian = area).
        Coefficients exact{};
        sphericalTriangleProjection(4, v[0], v[1], v[2], exact.data());
        const GaussRule01& rule = gaussRule01(16);
        Coefficients sum{};
        std::array<double, kCount> y{};
        for (int a = 0; a < 16; ++a) {
            const Vec3 edge = map.edgePoint(rule.nodes[std::size_t(a)]);
            for (int b = 0; b < 16; ++b) {
                const double eta = rule.nodes[std::size_t(b)];
                sh::evaluateBasis(4, map.point(edge, eta * eta), y.data());
                const double w =
                    rule.weights[std::size_t(a)] * rule.weights[std::size_t(b)] * 2 * eta * map.area();
                for (int c = 0; c < 16; ++c)
                    sum[std::size_t(c)] += w * y[std::size_t(c)];
            }
        }
        // 16 points resolve these smooth integrands to rounding except the
        // near-field case, whose map is steep near the horizon (the SRF
        // estimator subdivides such faces): 1e-4 of the area there.
        const double tolerance = (std::string(k.what) == "light from 10 cm" ? 1e-4 : 1e-11) * map.area() +
                                 2 * roundingBound(v[0], v[1], v[2]);
        for (int c = 0; c < 16; ++c)
            EXPECT_NEAR(sum[std::size_t(c)], exact[std::size_t(c)], tolerance)
                << k.what << " coefficient " << c << " Arvo/Gauss: " << sum[std::size_t(c)]
                << ", analytic: " << exact[std::size_t(c)];
    }
}

TEST(SphericalPolygon, GaussRulesIntegratePolynomialsExactly) {
    for (int n = 1; n <= kMaxGaussPoints; ++n) {
        const GaussRule01& rule = gaussRule01(n);
        for (int k = 0; k <= 2 * n - 1; ++k) {
            double sum = 0;
            for (int i = 0; i < n; ++i)
                sum += rule.weights[std::size_t(i)] * std::pow(rule.nodes[std::size_t(i)], k);
            EXPECT_NEAR(sum, 1.0 / (k + 1), 1e-14) << n << " points, x^" << k;
        }
    }
    EXPECT_THROW(gaussRule01(0), Error);
}

} // namespace
} // namespace haze::bake
