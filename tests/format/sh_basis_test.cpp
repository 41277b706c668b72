// Tests for sh_basis.cpp: the basis convention, quadrature and projection.
#include <gtest/gtest.h>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/sh.h"
#include "sh_test_util.h"

namespace haze::sh {
namespace {

using test::fejerRule;

constexpr double kPi = std::numbers::pi;

std::vector<Vec3> testDirections(int randomCount, unsigned seed) {
    std::vector<Vec3> dirs = {{0, 0, 1},  {0, 0, -1}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0},
                              {0, -1, 0}, normalize(Vec3(1, 2, 3)), normalize(Vec3(-0.3, 0.8, -0.5))};
    std::mt19937 rng(seed);
    std::normal_distribution<double> normal;
    for (int n = 0; n < randomCount; ++n) dirs.push_back(normalize(Vec3(normal(rng), normal(rng), normal(rng))));
    return dirs;
}

// Gram matrix G_ij = Σ_n w_n y_i(ω_n) y_j(ω_n).
std::vector<double> gramMatrix(int order, const QuadratureRule& rule) {
    const int count = coefficientCount(order);
    std::vector<double> gram(static_cast<size_t>(count * count), 0.0);
    std::vector<double> y(static_cast<size_t>(count));
    for (size_t n = 0; n < rule.directions.size(); ++n) {
        evaluateBasis(order, rule.directions[n], y.data());
        for (int i = 0; i < count; ++i)
            for (int j = 0; j < count; ++j)
                gram[static_cast<size_t>(i * count + j)] += rule.weights[n] * y[static_cast<size_t>(i)] * y[static_cast<size_t>(j)];
    }
    return gram;
}

TEST(ShBasis, MatchesDesignTestVectors) {
    // format/SPEC.md §3, written out as constants (8 significant digits, so
    // |error| ≤ 5e-9 · |polynomial| ≤ 1e-8).
    for (const Vec3& d : testDirections(20, 1)) {
        const double x = d.x, y = d.y, z = d.z;
        const double expected[9] = {0.28209479,
                                    -0.48860251 * y,
                                    0.48860251 * z,
                                    -0.48860251 * x,
                                    1.09254843 * x * y,
                                    -1.09254843 * y * z,
                                    0.31539157 * (3 * z * z - 1),
                                    -1.09254843 * x * z,
                                    0.54627422 * (x * x - y * y)};
        double actual[9];
        evaluateBasis(3, d, actual);
        for (int i = 0; i < 9; ++i)
            EXPECT_NEAR(actual[i], expected[i], 1e-6)
                << "y" << i << " at (" << x << ", " << y << ", " << z << ") evaluated: " << actual[i]
                << ", test vector: " << expected[i];
    }
}

TEST(ShBasis, LowerOrderIsPrefixOfHigherOrder) {
    for (const Vec3& d : testDirections(5, 2)) {
        double full[64];
        evaluateBasis(kMaxOrder, d, full);
        for (int order = 1; order < kMaxOrder; ++order) {
            double part[64];
            evaluateBasis(order, d, part);
            for (int i = 0; i < coefficientCount(order); ++i) EXPECT_EQ(part[i], full[i]) << "order " << order;
        }
    }
}

TEST(ShBasis, Order8MatchesStdSphLegendre) {
    // Independent formula with trigonometry: y_lm = √2 Y_l^|m|(θ) cos(mφ)
    // (m > 0), √2 Y_l^|m|(θ) sin(|m|φ) (m < 0), Y_l^0(θ) (m = 0), where
    // std::sph_legendre includes the Condon–Shortley phase (−1)^m.
    for (const Vec3& d : testDirections(50, 3)) {
        const double theta = std::acos(std::clamp(d.z, -1.0, 1.0));
        const double phi = std::atan2(d.y, d.x);
        double actual[64];
        evaluateBasis(kMaxOrder, d, actual);
        for (int l = 0; l < kMaxOrder; ++l)
            for (int m = -l; m <= l; ++m) {
                const double legendre =
                    std::sph_legendre(static_cast<unsigned>(l), static_cast<unsigned>(std::abs(m)), theta);
                const double expected = m == 0  ? legendre
                                        : m > 0 ? std::sqrt(2.0) * legendre * std::cos(m * phi)
                                                : std::sqrt(2.0) * legendre * std::sin(-m * phi);
                EXPECT_NEAR(actual[index(l, m)], expected, 1e-12)
                    << "l " << l << " m " << m << " recurrence: " << actual[index(l, m)]
                    << ", sph_legendre: " << expected;
            }
    }
}

TEST(ShBasis, FloatMatchesDouble) {
    // Both paths run the same recurrences; the float one rounds at every
    // step. Each y_lm takes ≤ l + 1 recurrence steps in z and ≤ m steps of
    // the (x + iy)^m recurrence, each a few roundings with mild cancellation:
    // a bound of 4 (2L) ε_float |y|_max, |y_lm| ≤ √((2l+1)/4π) ≤ 1.1 by the
    // addition theorem, is ≈ 8e-6 at L = 8 and ≈ 3e-6 at L = 3.
    for (int order = 1; order <= kMaxOrder; ++order) {
        const double tolerance = 4 * (2 * order) * FLT_EPSILON * 1.1;
        double worst = 0;
        for (const Vec3& d : testDirections(200, 4)) {
            const float xf = static_cast<float>(d.x), yf = static_cast<float>(d.y), zf = static_cast<float>(d.z);
            float single[64];
            double reference[64];
            evaluateBasis(order, xf, yf, zf, single);
            evaluateBasis(order, double(xf), double(yf), double(zf), reference);
            for (int i = 0; i < coefficientCount(order); ++i) {
                worst = std::max(worst, std::abs(double(single[i]) - reference[i]));
                EXPECT_NEAR(single[i], reference[i], tolerance)
                    << "order " << order << " y" << i << " float: " << single[i] << ", double: " << reference[i];
            }
        }
        // The target for the float path (~1e-6), checked as measured.
        EXPECT_LT(worst, 2e-6) << "order " << order;
    }
}

TEST(ShBasis, BatchMatchesScalarFloat) {
    // Same recurrence, same operation order: equal to the scalar float path
    // up to rounding differences of contraction (none without FMA), checked
    // at a few float ulps of |y| ≤ 1.1. 208 vectors cross the batch's internal
    // 64-vector chunks; the stride leaves a gap that must stay untouched.
    const std::vector<Vec3> dirs = testDirections(200, 9);
    const std::size_t count = dirs.size(), stride = count + 3;
    std::vector<float> x(count), y(count), z(count);
    for (std::size_t b = 0; b < count; ++b)
        x[b] = static_cast<float>(dirs[b].x), y[b] = static_cast<float>(dirs[b].y), z[b] = static_cast<float>(dirs[b].z);
    for (int order = 1; order <= kMaxOrder; ++order) {
        std::vector<float> batch(std::size_t(coefficientCount(order)) * stride, -7.0f);
        evaluateBasisBatch(order, count, x.data(), y.data(), z.data(), batch.data(), stride);
        for (std::size_t b = 0; b < count; ++b) {
            float single[64];
            evaluateBasis(order, x[b], y[b], z[b], single);
            for (int i = 0; i < coefficientCount(order); ++i)
                EXPECT_NEAR(batch[std::size_t(i) * stride + b], single[i], 4 * FLT_EPSILON * 1.1)
                    << "order " << order << " vector " << b << " y" << i;
        }
        for (int i = 0; i < coefficientCount(order); ++i)
            for (std::size_t b = count; b < stride; ++b) EXPECT_EQ(batch[std::size_t(i) * stride + b], -7.0f);
    }
    float none[1];
    EXPECT_THROW(evaluateBasisBatch(0, 0, none, none, none, none, 0), Error);
}

TEST(ShBasis, GaussLegendreIntegratesMonomialsExactly) {
    // With nPhi = 1 the rule's weights are 2π w_j at nodes z = t_j, so it
    // integrates t^k to 2π · 2/(k+1) (k even) or 0 (k odd) for k ≤ 2n − 1,
    // and misses t^{2n} by exactly the textbook remainder.
    for (int n = 1; n <= 24; ++n) {
        const QuadratureRule rule = gaussLegendreRule(n, 1);
        ASSERT_EQ(rule.directions.size(), static_cast<size_t>(n));
        for (int k = 0; k <= 2 * n; ++k) {
            double q = 0;
            for (size_t j = 0; j < rule.weights.size(); ++j) q += rule.weights[j] * std::pow(rule.directions[j].z, k);
            const double exact = k % 2 == 0 ? 2 * kPi * 2.0 / (k + 1) : 0.0;
            if (k < 2 * n) {
                EXPECT_NEAR(q, exact, 1e-13) << "n " << n << " k " << k << " quadrature: " << q << ", exact: " << exact;
            } else {
                // The GL remainder for t^{2n} is known exactly (A&S 25.4.29):
                // R = 2^{2n+1} (n!)⁴ / ((2n+1) ((2n)!)²), times 2π here.
                double remainder = std::pow(2.0, 2 * n + 1) / (2 * n + 1);
                for (int m = 1; m <= n; ++m) remainder *= std::pow(double(m) / (m + n), 2); // (n!/(2n)!·n!)²
                remainder *= 2 * kPi;
                EXPECT_NEAR(exact - q, remainder, 1e-10 * remainder + 1e-14)
                    << "n " << n << " quadrature error: " << exact - q << ", A&S 25.4.29: " << remainder;
            }
        }
    }
}

TEST(ShBasis, GaussLegendreRuleShape) {
    const QuadratureRule rule = gaussLegendreRule(7, 13);
    ASSERT_EQ(rule.directions.size(), 91u);
    ASSERT_EQ(rule.weights.size(), 91u);
    double total = 0;
    for (size_t n = 0; n < rule.directions.size(); ++n) {
        EXPECT_NEAR(length(rule.directions[n]), 1.0, 1e-15);
        EXPECT_GT(rule.weights[n], 0.0);
        total += rule.weights[n];
    }
    EXPECT_NEAR(total, 4 * kPi, 1e-13);
    EXPECT_THROW(gaussLegendreRule(0, 4), Error);
    EXPECT_THROW(gaussLegendreRule(4, 0), Error);
}

TEST(ShBasis, OrthonormalUnderGaussLegendre) {
    // y_i y_j has degree ≤ 14 at L = 8; (nTheta, nPhi) = (8, 15) is the
    // smallest exact rule (2·8 − 1 = 15 ≥ 14, 15 − 1 = 14), so the only error
    // is rounding.
    const int order = kMaxOrder, count = coefficientCount(order);
    const std::vector<double> gram = gramMatrix(order, gaussLegendreRule(8, 15));
    for (int i = 0; i < count; ++i)
        for (int j = 0; j < count; ++j) {
            const double q = gram[static_cast<size_t>(i * count + j)];
            EXPECT_NEAR(q, i == j ? 1.0 : 0.0, 1e-10) << "i " << i << " j " << j << " quadrature: " << q;
        }
}

TEST(ShBasis, OrthonormalUnderIndependentFejerRule) {
    // Fejér's first rule with nTheta = 40 (exact to degree 39) × 17 azimuths
    // (exact to degree 16) covers degree 14: rounding error only. Checks the
    // basis and, together with the test above, the GL rule.
    const int order = kMaxOrder, count = coefficientCount(order);
    const std::vector<double> fejer = gramMatrix(order, fejerRule(40, 17));
    const std::vector<double> gauss = gramMatrix(order, gaussLegendreRule(8, 15));
    for (int i = 0; i < count; ++i)
        for (int j = 0; j < count; ++j) {
            const size_t ij = static_cast<size_t>(i * count + j);
            EXPECT_NEAR(fejer[ij], i == j ? 1.0 : 0.0, 1e-10) << "i " << i << " j " << j << " Fejér: " << fejer[ij];
            EXPECT_NEAR(fejer[ij], gauss[ij], 1e-12)
                << "i " << i << " j " << j << " Fejér: " << fejer[ij] << ", Gauss–Legendre: " << gauss[ij];
        }
}

TEST(ShBasis, OrthonormalUnderFineMidpointRule) {
    // Plain midpoint lat-long rule, weights sin θ_j Δθ Δφ, n = 4096 polar
    // cells × 16 azimuths (exact in φ for degree ≤ 15). After the exact φ sum
    // the polar integrand is g(θ) = G(cos θ) sin θ with G(t) = ∫ y_i y_j dφ, and
    // Euler–Maclaurin for the midpoint rule gives
    //     error = −(h²/24)(g'(π) − g'(0)) + O(h⁴),  g'(0) = G(1), g'(π) = −G(−1),
    // G(±1) = 2π y_i y_j(±z). The O(h⁴) term is ≤ 7h⁴/5760 |Δg'''| ≲ 1e-11
    // (|g'''| ≤ ~2·10⁴ for l ≤ 7, h = π/4096), so the tolerance is the
    // leading term plus 1e-10.
    const int order = kMaxOrder, count = coefficientCount(order);
    const int nTheta = 4096, nPhi = 16;
    const double h = kPi / nTheta;
    QuadratureRule rule;
    for (int j = 0; j < nTheta; ++j) {
        const double theta = (j + 0.5) * h;
        for (int k = 0; k < nPhi; ++k) {
            const double phi = (k + 0.5) * 2 * kPi / nPhi;
            rule.directions.emplace_back(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                                         std::cos(theta));
            rule.weights.push_back(std::sin(theta) * h * 2 * kPi / nPhi);
        }
    }
    const std::vector<double> gram = gramMatrix(order, rule);
    double north[64], south[64];
    evaluateBasis(order, Vec3(0, 0, 1), north);
    evaluateBasis(order, Vec3(0, 0, -1), south);
    for (int i = 0; i < count; ++i)
        for (int j = 0; j < count; ++j) {
            const double q = gram[static_cast<size_t>(i * count + j)];
            const double bound =
                h * h / 24 * 2 * kPi * (std::abs(north[i] * north[j]) + std::abs(south[i] * south[j])) + 1e-10;
            EXPECT_NEAR(q, i == j ? 1.0 : 0.0, bound) << "i " << i << " j " << j << " midpoint: " << q;
        }
}

TEST(ShBasis, ReconstructIsDotWithBasis) {
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> uniform(-1, 1);
    std::vector<double> f(64);
    for (double& v : f) v = uniform(rng);
    for (const Vec3& d : testDirections(10, 6)) {
        double y[64];
        evaluateBasis(kMaxOrder, d, y);
        double expected = 0;
        for (int i = 0; i < 64; ++i) expected += f[static_cast<size_t>(i)] * y[i];
        EXPECT_NEAR(reconstruct(kMaxOrder, f.data(), d), expected, 1e-14);
    }
}

TEST(ShBasis, ProjectSamplesRecoversBandLimitedFunctionAndAccumulates) {
    // f·y_i has degree ≤ 2(L−1) = 10 at L = 6: a GL rule (6, 11) is exact.
    const int order = 6, count = coefficientCount(order);
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> uniform(-1, 1);
    std::vector<double> f(static_cast<size_t>(count));
    for (double& v : f) v = uniform(rng);
    const QuadratureRule rule = gaussLegendreRule(6, 11);
    std::vector<double> values;
    for (const Vec3& d : rule.directions) values.push_back(reconstruct(order, f.data(), d));

    // Two halves accumulated into one output equal the whole.
    std::vector<double> out(static_cast<size_t>(count), 0.0);
    const size_t half = rule.directions.size() / 2;
    const std::span<const Vec3> dirs(rule.directions);
    const std::span<const double> weights(rule.weights), vals(values);
    projectSamples(order, dirs.first(half), weights.first(half), vals.first(half), out.data());
    projectSamples(order, dirs.subspan(half), weights.subspan(half), vals.subspan(half), out.data());
    const std::vector<double> viaTemplate = project(order, rule, [&](const Vec3& d) { return reconstruct(order, f.data(), d); });
    for (int i = 0; i < count; ++i) {
        EXPECT_NEAR(out[static_cast<size_t>(i)], f[static_cast<size_t>(i)], 1e-12) << "i " << i;
        EXPECT_NEAR(viaTemplate[static_cast<size_t>(i)], f[static_cast<size_t>(i)], 1e-12) << "i " << i;
    }

    std::vector<double> shortWeights(rule.weights.begin(), rule.weights.end() - 1);
    try {
        projectSamples(order, rule.directions, shortWeights, values, out.data());
        FAIL() << "expected haze::Error";
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "sh::projectSamples: 66 directions, 65 weights and 66 values (must be equal)");
    }
}

TEST(ShBasis, BandEnergy) {
    std::vector<double> f(16);
    for (int i = 0; i < 16; ++i) f[static_cast<size_t>(i)] = i + 1;
    const std::vector<double> e = bandEnergy(4, f.data());
    ASSERT_EQ(e.size(), 4u);
    EXPECT_EQ(e[0], 1.0);
    EXPECT_EQ(e[1], 4.0 + 9 + 16);
    EXPECT_EQ(e[2], 25.0 + 36 + 49 + 64 + 81);
    EXPECT_EQ(e[3], 100.0 + 121 + 144 + 169 + 196 + 225 + 256);
}

TEST(ShBasis, CheckOrderMessagesNameTheCaller) {
    EXPECT_NO_THROW(checkOrder(1, "x"));
    EXPECT_NO_THROW(checkOrder(kMaxOrder, "x"));
    try {
        checkOrder(9, "sh::product");
        FAIL() << "expected haze::Error";
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "sh::product: order 9 out of range 1..8");
    }
    try {
        double out[64];
        evaluateBasis(0, 0.0, 0.0, 1.0, out);
        FAIL() << "expected haze::Error";
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "sh::evaluateBasis: order 0 out of range 1..8");
    }
    EXPECT_THROW(bandEnergy(-1, nullptr), Error);
}

} // namespace
} // namespace haze::sh
