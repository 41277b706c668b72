// The real-SH Gaunt tensor and the products built on it (docs/method.md §3;
// Zhou et al. 2005, §4 "triple product").
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <tuple>

#include "haze/format/error.h"
#include "haze/format/sh.h"

namespace haze::sh {
namespace {

// An entry is zero when its quadrature value is below this. The smallest
// non-zero real Gaunt coefficient for L ≤ 8 is 4.8e-3 (at L = 8), while the
// quadrature is exact up to rounding (≲ 1e-15), so the gap is wide.
constexpr double kZeroThreshold = 1e-12;

bool keyLess(const GauntEntry& a, const GauntEntry& b) {
    return std::tie(a.k, a.i, a.j) < std::tie(b.k, b.i, b.j);
}

// The product's view of the tensor: for each output k, the entries with
// i ≤ j (Γ_ijk = Γ_jik halves the work), weighted so that one formula
//     c_k += v · (a_i b_j + a_j b_i)
// serves both i < j (v = Γ) and i = j (v = Γ/2, exact in floating point).
struct ProductPlan {
    std::array<std::uint32_t, coefficientCount(kMaxOrder) + 1> begin{};
    std::vector<std::uint8_t> first, second;
    std::vector<double> weight;
    std::vector<float> weightFloat;
};

ProductPlan makePlan(const GauntTensor& tensor) {
    ProductPlan plan;
    const int count = coefficientCount(tensor.order());
    for (const GauntEntry& e : tensor.entries()) {
        if (e.i > e.j) continue;
        plan.first.push_back(static_cast<std::uint8_t>(e.i));
        plan.second.push_back(static_cast<std::uint8_t>(e.j));
        const double v = e.i == e.j ? 0.5 * e.value : e.value;
        plan.weight.push_back(v);
        plan.weightFloat.push_back(static_cast<float>(v));
        plan.begin[static_cast<size_t>(e.k) + 1] = static_cast<std::uint32_t>(plan.weight.size());
    }
    // Outputs without entries (none for real SH, but cheap to be safe) inherit
    // the previous end.
    for (int k = 1; k <= count; ++k)
        plan.begin[static_cast<size_t>(k)] = std::max(plan.begin[static_cast<size_t>(k)], plan.begin[static_cast<size_t>(k) - 1]);
    return plan;
}

const ProductPlan& productPlan(int order) {
    static std::array<std::once_flag, kMaxOrder + 1> flags;
    static std::array<std::unique_ptr<ProductPlan>, kMaxOrder + 1> plans;
    const auto o = static_cast<size_t>(order);
    std::call_once(flags[o], [&] { plans[o] = std::make_unique<ProductPlan>(makePlan(gauntTensor(order))); });
    return *plans[o];
}

template <class T>
void productImpl(int order, const ProductPlan& plan, const T* w, const T* a, const T* b, T* c) {
    const std::uint8_t* first = plan.first.data();
    const std::uint8_t* second = plan.second.data();
    for (int k = 0; k < coefficientCount(order); ++k) {
        // Four partial sums: one accumulator would make the loop wait on the
        // floating-point add latency for every entry.
        T sum0 = 0, sum1 = 0, sum2 = 0, sum3 = 0;
        std::uint32_t e = plan.begin[static_cast<size_t>(k)];
        const std::uint32_t end = plan.begin[static_cast<size_t>(k) + 1];
        for (; e + 4 <= end; e += 4) {
            sum0 += w[e] * (a[first[e]] * b[second[e]] + a[second[e]] * b[first[e]]);
            sum1 += w[e + 1] * (a[first[e + 1]] * b[second[e + 1]] + a[second[e + 1]] * b[first[e + 1]]);
            sum2 += w[e + 2] * (a[first[e + 2]] * b[second[e + 2]] + a[second[e + 2]] * b[first[e + 2]]);
            sum3 += w[e + 3] * (a[first[e + 3]] * b[second[e + 3]] + a[second[e + 3]] * b[first[e + 3]]);
        }
        for (; e < end; ++e) sum0 += w[e] * (a[first[e]] * b[second[e]] + a[second[e]] * b[first[e]]);
        c[k] = (sum0 + sum1) + (sum2 + sum3);
    }
}

} // namespace

GauntTensor::GauntTensor(int order) : mOrder(order) {
    checkOrder(order, "sh::GauntTensor");
    const int count = coefficientCount(order);
    // The integrand y_i y_j y_k is a polynomial of degree ≤ 3(L−1) on S², so
    // a Gauss–Legendre product rule with 2·nTheta − 1 ≥ 3(L−1) and
    // nPhi − 1 ≥ 3(L−1) integrates it exactly (up to rounding).
    const QuadratureRule rule = gaussLegendreRule(3 * order / 2 + 1, 3 * order);
    const size_t nodes = rule.directions.size();
    std::vector<double> y(nodes * static_cast<size_t>(count));
    for (size_t n = 0; n < nodes; ++n) evaluateBasis(order, rule.directions[n], &y[n * static_cast<size_t>(count)]);

    // Evaluate each unordered triple i ≤ j ≤ k once and copy it to every
    // permutation, so the stored tensor is exactly symmetric.
    for (int k = 0; k < count; ++k) {
        const int lk = bandOf(k);
        for (int j = 0; j <= k; ++j) {
            const int lj = bandOf(j);
            for (int i = 0; i <= j; ++i) {
                const int li = bandOf(i);
                // Selection rules (exact zeros): the bands must satisfy the
                // triangle inequality and have an even sum (parity).
                if (lk > li + lj || lk < std::abs(li - lj) || (li + lj + lk) % 2 != 0) continue;
                // Neumaier's compensated sum keeps the stored values within
                // a few ulps instead of (nodes · ε) of the exact integrals.
                double sum = 0, compensation = 0;
                for (size_t n = 0; n < nodes; ++n) {
                    const double* yn = &y[n * static_cast<size_t>(count)];
                    const double term = rule.weights[n] * yn[i] * yn[j] * yn[k];
                    const double t = sum + term;
                    compensation += std::abs(sum) >= std::abs(term) ? (sum - t) + term : (term - t) + sum;
                    sum = t;
                }
                sum += compensation;
                if (std::abs(sum) < kZeroThreshold) continue;
                std::array<std::array<int, 3>, 6> permutations{{{i, j, k}, {i, k, j}, {j, i, k},
                                                                {j, k, i}, {k, i, j}, {k, j, i}}};
                std::sort(permutations.begin(), permutations.end());
                const auto last = std::unique(permutations.begin(), permutations.end());
                for (auto p = permutations.begin(); p != last; ++p)
                    mEntries.push_back({static_cast<std::uint16_t>((*p)[0]), static_cast<std::uint16_t>((*p)[1]),
                                        static_cast<std::uint16_t>((*p)[2]), sum});
            }
        }
    }
    std::sort(mEntries.begin(), mEntries.end(), keyLess);
}

double GauntTensor::value(int i, int j, int k) const {
    const int count = coefficientCount(mOrder);
    if (i < 0 || j < 0 || k < 0 || i >= count || j >= count || k >= count)
        throw Error("sh::GauntTensor::value: index (" + std::to_string(i) + ", " + std::to_string(j) + ", " +
                    std::to_string(k) + ") out of range 0.." + std::to_string(count - 1) + " for order " +
                    std::to_string(mOrder));
    const GauntEntry key{static_cast<std::uint16_t>(i), static_cast<std::uint16_t>(j), static_cast<std::uint16_t>(k),
                         0.0};
    const auto it = std::lower_bound(mEntries.begin(), mEntries.end(), key, keyLess);
    if (it == mEntries.end() || it->i != key.i || it->j != key.j || it->k != key.k) return 0.0;
    return it->value;
}

const GauntTensor& gauntTensor(int order) {
    checkOrder(order, "sh::gauntTensor");
    static std::array<std::once_flag, kMaxOrder + 1> flags;
    static std::array<std::unique_ptr<GauntTensor>, kMaxOrder + 1> tensors;
    const auto o = static_cast<size_t>(order);
    std::call_once(flags[o], [&] { tensors[o] = std::make_unique<GauntTensor>(order); });
    return *tensors[o];
}

void product(int order, const double* a, const double* b, double* c) {
    checkOrder(order, "sh::product");
    const ProductPlan& plan = productPlan(order);
    productImpl(order, plan, plan.weight.data(), a, b, c);
}

void product(int order, const float* a, const float* b, float* c) {
    checkOrder(order, "sh::product");
    const ProductPlan& plan = productPlan(order);
    productImpl(order, plan, plan.weightFloat.data(), a, b, c);
}

double tripleProduct(int order, const double* a, const double* b, const double* c) {
    checkOrder(order, "sh::tripleProduct");
    // Σ_k c_k (Σ_ij Γ_ijk a_i b_j): the truncated product dotted with c.
    const ProductPlan& plan = productPlan(order);
    std::array<double, coefficientCount(kMaxOrder)> ab;
    productImpl(order, plan, plan.weight.data(), a, b, ab.data());
    double total = 0;
    for (int k = 0; k < coefficientCount(order); ++k) total += c[k] * ab[static_cast<size_t>(k)];
    return total;
}

} // namespace haze::sh
