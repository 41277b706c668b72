// Sparse SH product plans (sh_plan.h).
#include "haze/format/sh_plan.h"

#include <algorithm>
#include <array>
#include <memory>
#include <mutex>

#include "haze/format/error.h"
#include "kernels/lane_kernels.h"

namespace haze::sh {

ProductPlan::ProductPlan(int order) : mOrder(order) {
    checkOrder(order, "sh::ProductPlan");
    const GauntTensor& tensor = gauntTensor(order);
    const int n = coefficientCount();
    mBegin.assign(std::size_t(n) + 1, 0);
    // entries() is sorted by (k, i, j): the terms of one output are contiguous.
    for (const GauntEntry& e : tensor.entries()) {
        mEntries.push_back(e);
        if (e.i > e.j) continue;
        mFirst.push_back(std::uint8_t(e.i));
        mSecond.push_back(std::uint8_t(e.j));
        mWeight.push_back(float(e.i == e.j ? 0.5 * e.value : e.value));
        mBegin[std::size_t(e.k) + 1] = std::uint32_t(mWeight.size());
    }
    for (int k = 1; k <= n; ++k) mBegin[std::size_t(k)] = std::max(mBegin[std::size_t(k)], mBegin[std::size_t(k) - 1]);
}

void ProductPlan::product(const float* a, const float* b, float* c) const {
    const int n = coefficientCount();
    for (int k = 0; k < n; ++k) {
        float s0 = 0, s1 = 0;
        std::uint32_t e = mBegin[std::size_t(k)];
        const std::uint32_t end = mBegin[std::size_t(k) + 1];
        for (; e + 2 <= end; e += 2) {
            s0 += mWeight[e] * (a[mFirst[e]] * b[mSecond[e]] + a[mSecond[e]] * b[mFirst[e]]);
            s1 += mWeight[e + 1] * (a[mFirst[e + 1]] * b[mSecond[e + 1]] + a[mSecond[e + 1]] * b[mFirst[e + 1]]);
        }
        if (e < end) s0 += mWeight[e] * (a[mFirst[e]] * b[mSecond[e]] + a[mSecond[e]] * b[mFirst[e]]);
        c[k] = s0 + s1;
    }
}

void ProductPlan::productLanes(const float* a, const float* b, float* c, int lanes) const {
    detail::laneKernels().productLanes(coefficientCount(), mBegin.data(), mFirst.data(), mSecond.data(),
                                       mWeight.data(), a, b, c, lanes);
}

void ProductPlan::productMatrix(const float* a, float* matrix) const {
    const int n = coefficientCount();
    std::fill(matrix, matrix + std::size_t(n) * std::size_t(n), 0.f);
    for (const GauntEntry& e : mEntries) matrix[std::size_t(e.k) * n + e.j] += float(e.value) * a[e.i];
}

const ProductPlan& productPlan(int order) {
    checkOrder(order, "sh::productPlan");
    static std::array<std::once_flag, kMaxOrder + 1> flags;
    static std::array<std::unique_ptr<ProductPlan>, kMaxOrder + 1> plans;
    const auto o = std::size_t(order);
    std::call_once(flags[o], [&] { plans[o] = std::make_unique<ProductPlan>(order); });
    return *plans[o];
}

} // namespace haze::sh
