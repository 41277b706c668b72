// Tests for sh_gaunt.cpp: the Gaunt tensor, product and triple product.
#include <gtest/gtest.h>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <numbers>
#include <random>
#include <thread>
#include <tuple>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/sh.h"
#include "sh_test_util.h"

namespace haze::sh {
namespace {

constexpr double kPi = std::numbers::pi;

using test::fejerRule;
using test::randomCoefficients;

TEST(ShGaunt, CountsMatchDesign) {
    // docs/method.md §6 for L = 3..6. L = 1: only Γ_000; L = 2: Γ_000 and the
    // three permutations of (0, j, j) for j = 1..3 (band-1 triples vanish by
    // parity).
    const std::pair<int, size_t> expected[] = {{1, 1}, {2, 10}, {3, 83}, {4, 353}, {5, 1158}, {6, 2907}};
    for (const auto& [order, count] : expected)
        EXPECT_EQ(gauntTensor(order).entries().size(), count) << "order " << order;
}

TEST(ShGaunt, EntriesSortedUniqueAndInRange) {
    for (int order = 1; order <= kMaxOrder; ++order) {
        const GauntTensor& g = gauntTensor(order);
        EXPECT_EQ(g.order(), order);
        const auto entries = g.entries();
        const int count = coefficientCount(order);
        for (size_t n = 0; n < entries.size(); ++n) {
            EXPECT_LT(entries[n].i, count);
            EXPECT_LT(entries[n].j, count);
            EXPECT_LT(entries[n].k, count);
            EXPECT_NE(entries[n].value, 0.0);
            if (n > 0) {
                const auto& a = entries[n - 1];
                const auto& b = entries[n];
                EXPECT_LT(std::tie(a.k, a.i, a.j), std::tie(b.k, b.i, b.j)) << "entry " << n;
            }
        }
    }
}

TEST(ShGaunt, EntriesMatchIndependentQuadrature) {
    // y_i y_j y_k has degree ≤ 3(L−1) = 21 at L = 8. Fejér with nTheta = 24
    // (exact to 23) × 23 azimuths (exact to 22) is exact: the only error is
    // rounding (~1e-16 per term). Every one of the N³ triples is compared, so
    // missing entries must integrate to zero too.
    for (const int order : {3, 6, kMaxOrder}) {
        const GauntTensor& g = gauntTensor(order);
        const int count = coefficientCount(order);
        const QuadratureRule rule = fejerRule(24, 23);
        std::vector<double> y(rule.directions.size() * static_cast<size_t>(count));
        for (size_t n = 0; n < rule.directions.size(); ++n)
            evaluateBasis(order, rule.directions[n], &y[n * static_cast<size_t>(count)]);
        size_t nonZero = 0;
        for (int i = 0; i < count; ++i)
            for (int j = 0; j < count; ++j)
                for (int k = 0; k < count; ++k) {
                    double q = 0;
                    for (size_t n = 0; n < rule.directions.size(); ++n) {
                        const double* yn = &y[n * static_cast<size_t>(count)];
                        q += rule.weights[n] * yn[i] * yn[j] * yn[k];
                    }
                    if (std::abs(q) > 1e-9) ++nonZero;
                    const double tensor = g.value(i, j, k);
                    ASSERT_NEAR(tensor, q, 1e-9) << "order " << order << " (" << i << ", " << j << ", " << k
                                                 << ") quadrature: " << q << ", tensor: " << tensor;
                }
        EXPECT_EQ(nonZero, g.entries().size()) << "order " << order;
    }
}

TEST(ShGaunt, SymmetricUnderPermutations) {
    const GauntTensor& g = gauntTensor(kMaxOrder);
    for (const GauntEntry& e : g.entries()) {
        const int i = e.i, j = e.j, k = e.k;
        EXPECT_EQ(g.value(i, j, k), e.value);
        EXPECT_EQ(g.value(i, k, j), e.value);
        EXPECT_EQ(g.value(j, i, k), e.value);
        EXPECT_EQ(g.value(j, k, i), e.value);
        EXPECT_EQ(g.value(k, i, j), e.value);
        EXPECT_EQ(g.value(k, j, i), e.value);
    }
}

TEST(ShGaunt, FirstIndexZeroIsScaledIdentity) {
    // y_0 = 1/(2√π), so Γ_0jk = δ_jk/(2√π) by orthonormality.
    const GauntTensor& g = gauntTensor(kMaxOrder);
    const double y0 = 0.5 / std::sqrt(kPi);
    for (int j = 0; j < 64; ++j)
        for (int k = 0; k < 64; ++k) EXPECT_NEAR(g.value(0, j, k), j == k ? y0 : 0.0, 1e-15) << j << ", " << k;
}

TEST(ShGaunt, ValueRejectsOutOfRangeIndex) {
    const GauntTensor& g = gauntTensor(3);
    EXPECT_EQ(g.value(8, 8, 0), g.value(0, 8, 8));
    try {
        g.value(0, 9, 0);
        FAIL() << "expected haze::Error";
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "sh::GauntTensor::value: index (0, 9, 0) out of range 0..8 for order 3");
    }
    EXPECT_THROW(g.value(-1, 0, 0), Error);
}

TEST(ShGaunt, SharedTensorIsBuiltOnceAcrossThreads) {
    std::vector<const GauntTensor*> seen(4, nullptr);
    std::vector<std::thread> threads;
    for (size_t t = 0; t < seen.size(); ++t) threads.emplace_back([&, t] { seen[t] = &gauntTensor(7); });
    for (auto& thread : threads) thread.join();
    for (const GauntTensor* p : seen) EXPECT_EQ(p, seen[0]);
    EXPECT_EQ(seen[0], &gauntTensor(7));
    EXPECT_THROW(gauntTensor(0), Error);
    EXPECT_THROW(GauntTensor(9), Error);
}

TEST(ShGaunt, ProductMatchesQuadratureOfProduct) {
    // c_k = ∫ f g y_k: degree 3(L−1); GL (3L/2 + 2, 3L + 1) is exact and is
    // not the rule the tensor was built with. Rounding only.
    for (int order = 1; order <= kMaxOrder; ++order) {
        const int count = coefficientCount(order);
        const std::vector<double> a = randomCoefficients(order, 100 + order);
        const std::vector<double> b = randomCoefficients(order, 200 + order);
        std::vector<double> c(static_cast<size_t>(count));
        product(order, a.data(), b.data(), c.data());
        const std::vector<double> q = project(order, gaussLegendreRule(3 * order / 2 + 2, 3 * order + 1), [&](const Vec3& d) {
            return reconstruct(order, a.data(), d) * reconstruct(order, b.data(), d);
        });
        for (int k = 0; k < count; ++k)
            EXPECT_NEAR(c[static_cast<size_t>(k)], q[static_cast<size_t>(k)], 1e-10)
                << "order " << order << " k " << k << " quadrature: " << q[static_cast<size_t>(k)]
                << ", product: " << c[static_cast<size_t>(k)];
    }
}

TEST(ShGaunt, ProductIsCommutative) {
    const std::vector<double> a = randomCoefficients(kMaxOrder, 1), b = randomCoefficients(kMaxOrder, 2);
    std::vector<double> ab(64), ba(64);
    product(kMaxOrder, a.data(), b.data(), ab.data());
    product(kMaxOrder, b.data(), a.data(), ba.data());
    for (int k = 0; k < 64; ++k) EXPECT_EQ(ab[static_cast<size_t>(k)], ba[static_cast<size_t>(k)]);
}

TEST(ShGaunt, FloatProductMatchesDouble) {
    // Same inputs (the float ones widened), so only the float arithmetic
    // differs. Per output, a sum of n terms v·(a_i b_j + a_j b_i) with a
    // float-rounded weight has error ≤ (n + 4) ε Σ |v| (|a_i b_j| + |a_j b_i|)
    // (Higham, Accuracy and Stability, §3.1).
    for (int order = 1; order <= kMaxOrder; ++order) {
        const int count = coefficientCount(order);
        const std::vector<double> a = randomCoefficients(order, 300 + order);
        const std::vector<double> b = randomCoefficients(order, 400 + order);
        std::vector<float> af(a.begin(), a.end()), bf(b.begin(), b.end()), cf(static_cast<size_t>(count));
        const std::vector<double> aw(af.begin(), af.end()), bw(bf.begin(), bf.end());
        std::vector<double> c(static_cast<size_t>(count));
        product(order, af.data(), bf.data(), cf.data());
        product(order, aw.data(), bw.data(), c.data());
        std::vector<double> magnitude(static_cast<size_t>(count), 0.0);
        std::vector<int> terms(static_cast<size_t>(count), 0);
        for (const GauntEntry& e : gauntTensor(order).entries()) {
            magnitude[e.k] += std::abs(e.value * aw[e.i] * bw[e.j]);
            ++terms[e.k];
        }
        for (int k = 0; k < count; ++k) {
            const double bound = (terms[static_cast<size_t>(k)] + 4) * FLT_EPSILON * magnitude[static_cast<size_t>(k)];
            EXPECT_NEAR(cf[static_cast<size_t>(k)], c[static_cast<size_t>(k)], bound)
                << "order " << order << " k " << k << " float: " << cf[static_cast<size_t>(k)]
                << ", double: " << c[static_cast<size_t>(k)];
        }
    }
}

TEST(ShGaunt, TripleProductMatchesQuadrature) {
    // ∫ f g h has degree 3(L−1): exact with GL (3L/2 + 2, 3L + 1).
    for (int order = 1; order <= kMaxOrder; ++order) {
        const std::vector<double> a = randomCoefficients(order, 500 + order);
        const std::vector<double> b = randomCoefficients(order, 600 + order);
        const std::vector<double> c = randomCoefficients(order, 700 + order);
        const QuadratureRule rule = gaussLegendreRule(3 * order / 2 + 2, 3 * order + 1);
        double q = 0;
        for (size_t n = 0; n < rule.directions.size(); ++n) {
            const Vec3& d = rule.directions[n];
            q += rule.weights[n] * reconstruct(order, a.data(), d) * reconstruct(order, b.data(), d) *
                 reconstruct(order, c.data(), d);
        }
        const double t = tripleProduct(order, a.data(), b.data(), c.data());
        EXPECT_NEAR(t, q, 1e-10) << "order " << order << " quadrature: " << q << ", triple product: " << t;
    }
}

TEST(ShGaunt, ProductRejectsBadOrder) {
    double a[64] = {}, c[64];
    try {
        product(9, a, a, c);
        FAIL() << "expected haze::Error";
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "sh::product: order 9 out of range 1..8");
    }
    EXPECT_THROW(tripleProduct(0, a, a, a), Error);
}

} // namespace
} // namespace haze::sh
