// Tests for sh_zonal.cpp: zonal kernels (HG, cap, clamped cosine), Funk–Hecke.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/sh.h"

namespace haze::sh {
namespace {

constexpr double kPi = std::numbers::pi;

const std::vector<Vec3>& testAxes() {
    static const std::vector<Vec3> axes = {Vec3(0, 0, 1), normalize(Vec3(1, 2, 3)), normalize(Vec3(-1, 0.2, -0.4)),
                                           Vec3(1, 0, 0)};
    return axes;
}

// A product rule whose pole is `axis`: Gauss–Legendre in t = ω·axis on
// [lo, hi] (nT nodes) × nPhi uniform azimuths about the axis. For an
// integrand k(t)·p(ω) with p a polynomial of degree ≤ nPhi − 1, the azimuth
// sum is exact, leaving a 1-D GL quadrature of k(t)·P(t) on [lo, hi].
QuadratureRule alignedRule(const Vec3& axis, double lo, double hi, int nT, int nPhi) {
    const Vec3 helper = std::abs(axis.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    const Vec3 e1 = normalize(cross(axis, helper));
    const Vec3 e2 = cross(axis, e1);
    const QuadratureRule gl = gaussLegendreRule(nT, 1); // nodes z = s_j, weights 2π w_j
    QuadratureRule rule;
    for (size_t j = 0; j < gl.directions.size(); ++j) {
        const double t = lo + (hi - lo) * (gl.directions[j].z + 1) / 2;
        const double w = gl.weights[j] / (2 * kPi) * (hi - lo) / 2;
        const double s = std::sqrt(std::max(0.0, 1 - t * t));
        for (int k = 0; k < nPhi; ++k) {
            const double phi = (k + 0.5) * 2 * kPi / nPhi;
            rule.directions.push_back(e1 * (s * std::cos(phi)) + e2 * (s * std::sin(phi)) + axis * t);
            rule.weights.push_back(w * 2 * kPi / nPhi);
        }
    }
    return rule;
}

double henyeyGreenstein(double g, double mu) {
    return (1 - g * g) / (4 * kPi * std::pow(1 + g * g - 2 * g * mu, 1.5));
}

TEST(ShZonal, HenyeyGreensteinMatchesQuadrature) {
    // Projections onto the first L bands are exact regardless of the
    // truncation. Rule aligned with v: the φ sum is exact (y_i is a trig
    // polynomial of degree ≤ 7 in φ, 16 azimuths) and what remains is GL of
    // ρ(t)·P(t), analytic inside the Bernstein ellipse through the pole at
    // t* = (1+g²)/(2g) (1.0056 at g = 0.9, ellipse parameter 1.111). With
    // 400 nodes and ellipse 1.1, Trefethen (ATAP Thm 19.3) bounds the error
    // by (64/15) M 1.1^-800 / (1.1² − 1) < 1e-25 (M ≈ 400 on the ellipse),
    // so the tolerance is rounding: Σ|w ρ y| ≤ max|y| ≈ 1.1 over ~6400
    // terms, ≤ 6400 · 1.1 · 2.2e-16 ≈ 2e-12.
    const int order = kMaxOrder, count = coefficientCount(order);
    for (const double g : {0.0, 0.3, 0.6, 0.9}) {
        const ZonalKernel kernel = henyeyGreensteinKernel(order, g);
        ASSERT_EQ(kernel.lambda.size(), static_cast<size_t>(order));
        for (int l = 0; l < order; ++l) EXPECT_DOUBLE_EQ(kernel.lambda[static_cast<size_t>(l)], std::pow(g, l));
        for (const Vec3& v : testAxes()) {
            const std::vector<double> q =
                project(order, alignedRule(v, -1, 1, 400, 16), [&](const Vec3& w) { return henyeyGreenstein(g, dot(w, v)); });
            std::vector<double> c(static_cast<size_t>(count));
            kernelCoefficients(order, kernel, v, c.data());
            for (int i = 0; i < count; ++i)
                EXPECT_NEAR(q[static_cast<size_t>(i)], c[static_cast<size_t>(i)], 2e-12)
                    << "g " << g << " i " << i << " quadrature: " << q[static_cast<size_t>(i)]
                    << ", closed form: " << c[static_cast<size_t>(i)];
        }
    }
}

TEST(ShZonal, HenyeyGreensteinRejectsOutOfRangeG) {
    for (const double g : {1.0, -1.0, 1.5, std::nan("")}) EXPECT_THROW(henyeyGreensteinKernel(4, g), Error) << g;
    try {
        henyeyGreensteinKernel(4, 1.0);
        FAIL() << "expected haze::Error";
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "sh::henyeyGreensteinKernel: g = 1 out of range (-1, 1)");
    }
    EXPECT_NO_THROW(henyeyGreensteinKernel(4, -0.999));
}

TEST(ShZonal, CapMatchesAlignedQuadrature) {
    // The indicator is discontinuous at t = cos α, so integrate only the cap
    // [cos α, 1] with GL: the integrand there is a polynomial of degree ≤ 7
    // in t (after the exact azimuth sum), so 8 nodes are exact. The closed
    // form's rounding is ≤ a few ε · 2π (|P_l| ≤ 1): tolerance 1e-13.
    const int order = kMaxOrder, count = coefficientCount(order);
    for (const double alpha : {0.0, 1e-6, 1e-3, 0.2, 1.0, kPi / 2, 2.5, kPi - 1e-3, kPi}) {
        const double c = std::cos(alpha);
        const ZonalKernel kernel = capKernel(order, c);
        EXPECT_NEAR(kernel.lambda[0], 2 * kPi * (1 - c), 1e-15) << "solid angle, alpha " << alpha;
        for (const Vec3& a : testAxes()) {
            const std::vector<double> q = project(order, alignedRule(a, c, 1, 8, 16), [](const Vec3&) { return 1.0; });
            std::vector<double> k(static_cast<size_t>(count));
            kernelCoefficients(order, kernel, a, k.data());
            for (int i = 0; i < count; ++i)
                EXPECT_NEAR(q[static_cast<size_t>(i)], k[static_cast<size_t>(i)], 1e-13)
                    << "alpha " << alpha << " i " << i << " quadrature: " << q[static_cast<size_t>(i)]
                    << ", closed form: " << k[static_cast<size_t>(i)];
        }
    }
}

TEST(ShZonal, CapLimits) {
    // α = 0: the empty cap. α = π: the whole sphere, only λ_0 = 4π survives.
    const ZonalKernel empty = capKernel(kMaxOrder, 1.0);
    for (double v : empty.lambda) EXPECT_EQ(v, 0.0);
    const ZonalKernel whole = capKernel(kMaxOrder, -1.0);
    EXPECT_DOUBLE_EQ(whole.lambda[0], 4 * kPi);
    for (int l = 1; l < kMaxOrder; ++l) EXPECT_NEAR(whole.lambda[static_cast<size_t>(l)], 0.0, 1e-15) << "band " << l;
    // α → 0: λ_l / λ_0 is the mean of P_l over [c, 1], and |P_l'| ≤ l(l+1)/2
    // gives |λ_l/λ_0 − 1| ≤ l(l+1)(1 − c)/4; the closed form's cancellation
    // adds ≲ ε/(1 − c) ≈ 5e-10 at α = 1e-3.
    const double c = std::cos(1e-3);
    const ZonalKernel small = capKernel(kMaxOrder, c);
    for (int l = 1; l < kMaxOrder; ++l) {
        const double ratio = small.lambda[static_cast<size_t>(l)] / small.lambda[0];
        EXPECT_NEAR(ratio, 1.0, l * (l + 1) * (1 - c) / 4 + 1e-8) << "band " << l;
    }
    EXPECT_THROW(capKernel(4, 1.5), Error);
    EXPECT_THROW(capKernel(4, std::nan("")), Error);
}

TEST(ShZonal, ClampedCosineClosedForm) {
    const ZonalKernel k = clampedCosineKernel(kMaxOrder);
    ASSERT_EQ(k.lambda.size(), static_cast<size_t>(kMaxOrder));
    EXPECT_DOUBLE_EQ(k.lambda[0], kPi);
    EXPECT_DOUBLE_EQ(k.lambda[1], 2 * kPi / 3);
    EXPECT_DOUBLE_EQ(k.lambda[2], kPi / 4);
    EXPECT_EQ(k.lambda[3], 0.0);
    EXPECT_EQ(k.lambda[5], 0.0);
    EXPECT_EQ(k.lambda[7], 0.0);
    // Even l ≥ 2, the irradiance coefficients of Ramamoorthi & Hanrahan 2001:
    // λ_l = 2π (−1)^{l/2−1} / ((l+2)(l−1)) · l! / (2^l ((l/2)!)²).
    for (int l = 2; l < kMaxOrder; l += 2) {
        double factorial = 1, half = 1;
        for (int n = 2; n <= l; ++n) factorial *= n;
        for (int n = 2; n <= l / 2; ++n) half *= n;
        const double sign = (l / 2 - 1) % 2 == 0 ? 1 : -1;
        const double expected = 2 * kPi * sign / ((l + 2) * (l - 1)) * factorial / (std::pow(2.0, l) * half * half);
        EXPECT_DOUBLE_EQ(k.lambda[static_cast<size_t>(l)], expected) << "band " << l;
    }
    EXPECT_DOUBLE_EQ(k.lambda[4], -kPi / 24);
    EXPECT_DOUBLE_EQ(k.lambda[6], kPi / 64);
}

TEST(ShZonal, ClampedCosineMatchesAlignedQuadrature) {
    // max(0, t) is t on [0, 1] and 0 below: GL on [0, 1], t·P(t) of degree
    // ≤ 8 with 8 nodes is exact.
    const int order = kMaxOrder, count = coefficientCount(order);
    const ZonalKernel kernel = clampedCosineKernel(order);
    for (const Vec3& n : testAxes()) {
        const std::vector<double> q =
            project(order, alignedRule(n, 0, 1, 8, 16), [&](const Vec3& w) { return dot(w, n); });
        std::vector<double> c(static_cast<size_t>(count));
        kernelCoefficients(order, kernel, n, c.data());
        for (int i = 0; i < count; ++i)
            EXPECT_NEAR(q[static_cast<size_t>(i)], c[static_cast<size_t>(i)], 1e-13)
                << "i " << i << " quadrature: " << q[static_cast<size_t>(i)] << ", closed form: " << c[static_cast<size_t>(i)];
    }
}

TEST(ShZonal, ConvolveIsFunkHecke) {
    // ∫ k(ω·n) f(ω) dω = Σ λ_l f_lm y_lm(n) for band-limited f. Clamped
    // cosine: exact aligned rule split at t = 0. HG g = 0.6: dense aligned
    // rule as in HenyeyGreensteinMatchesQuadrature (f = O(8) in magnitude).
    const int order = kMaxOrder;
    std::mt19937 rng(41);
    std::uniform_real_distribution<double> uniform(-1, 1);
    std::vector<double> f(64);
    for (double& v : f) v = uniform(rng);
    for (const Vec3& n : testAxes()) {
        std::vector<double> g(64);
        const ZonalKernel cosine = clampedCosineKernel(order);
        convolve(order, cosine, f.data(), g.data());
        const QuadratureRule upper = alignedRule(n, 0, 1, 8, 16);
        double q = 0;
        for (size_t j = 0; j < upper.directions.size(); ++j)
            q += upper.weights[j] * dot(upper.directions[j], n) * reconstruct(order, f.data(), upper.directions[j]);
        const double c = reconstruct(order, g.data(), n);
        EXPECT_NEAR(q, c, 1e-12) << "clamped cosine quadrature: " << q << ", closed form: " << c;

        const ZonalKernel hg = henyeyGreensteinKernel(order, 0.6);
        std::vector<double> h = f;
        convolve(order, hg, h.data(), h.data()); // in place
        const QuadratureRule dense = alignedRule(n, -1, 1, 400, 16);
        double qh = 0;
        for (size_t j = 0; j < dense.directions.size(); ++j)
            qh += dense.weights[j] * henyeyGreenstein(0.6, dot(dense.directions[j], n)) *
                  reconstruct(order, f.data(), dense.directions[j]);
        const double ch = reconstruct(order, h.data(), n);
        EXPECT_NEAR(qh, ch, 1e-11) << "HG quadrature: " << qh << ", closed form: " << ch;
    }
}

TEST(ShZonal, KernelMustCoverTheOrder) {
    const ZonalKernel kernel = henyeyGreensteinKernel(3, 0.5);
    double out[64] = {};
    try {
        kernelCoefficients(4, kernel, Vec3(0, 0, 1), out);
        FAIL() << "expected haze::Error";
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "sh::kernelCoefficients: kernel has 3 bands, order 4 needs 4");
    }
    EXPECT_THROW(convolve(4, kernel, out, out), Error);
    EXPECT_THROW(capKernel(0, 0.5), Error);
    EXPECT_THROW(clampedCosineKernel(9), Error);
    // A longer kernel is fine for a lower order.
    EXPECT_NO_THROW(kernelCoefficients(2, kernel, Vec3(0, 0, 1), out));
}

} // namespace
} // namespace haze::sh
