// Sparse SH product plans (sh_plan.h).
#include "haze/format/sh_plan.h"

#include <algorithm>
#include <array>
#include <memory>
#include <mutex>

#include "haze/format/error.h"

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

namespace {
// The lane count as a compile-time constant where it is the common one, so
// the inner loop compiles to whole vector registers without a remainder.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__)
#define HAZE_SIMD_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"), optimize("no-trapping-math")))
#else
#define HAZE_SIMD_CLONES
#endif

// Two accumulators per output (even and odd entries) halve the chain of
// dependent additions, which bounds this loop (about 7 entries per output at L = 4).
template <std::size_t W>
[[gnu::always_inline]] inline void lanesImpl(int n, const std::uint32_t* begin, const std::uint8_t* first,
                                             const std::uint8_t* second, const float* weight, const float* a,
                                             const float* b, float* c, std::size_t w) {
    if constexpr (W != 0) w = W;
    auto term = [&](std::uint32_t e, float* acc) {
        const float g = weight[e];
        const float* ai = a + first[e] * w;
        const float* aj = a + second[e] * w;
        const float* bi = b + first[e] * w;
        const float* bj = b + second[e] * w;
        for (std::size_t p = 0; p < w; ++p) acc[p] += g * (ai[p] * bj[p] + aj[p] * bi[p]);
    };
    for (int k = 0; k < n; ++k) {
        float even[ProductPlan::kMaxLanes], odd[ProductPlan::kMaxLanes];
        for (std::size_t p = 0; p < w; ++p) even[p] = 0, odd[p] = 0;
        std::uint32_t e = begin[k];
        for (; e + 1 < begin[k + 1]; e += 2) {
            term(e, even);
            term(e + 1, odd);
        }
        if (e < begin[k + 1]) term(e, even);
        float* ck = c + std::size_t(k) * w;
        for (std::size_t p = 0; p < w; ++p) ck[p] = even[p] + odd[p];
    }
}
HAZE_SIMD_CLONES void lanes16(int n, const std::uint32_t* begin, const std::uint8_t* first, const std::uint8_t* second,
                               const float* weight, const float* a, const float* b, float* c) {
    lanesImpl<16>(n, begin, first, second, weight, a, b, c, 16);
}
HAZE_SIMD_CLONES void lanesAny(int n, const std::uint32_t* begin, const std::uint8_t* first, const std::uint8_t* second,
                               const float* weight, const float* a, const float* b, float* c, std::size_t w) {
    lanesImpl<0>(n, begin, first, second, weight, a, b, c, w);
}

} // namespace

void ProductPlan::productLanes(const float* a, const float* b, float* c, int lanes) const {
    const int n = coefficientCount();
    if (lanes == 16)
        lanes16(n, mBegin.data(), mFirst.data(), mSecond.data(), mWeight.data(), a, b, c);
    else
        lanesAny(n, mBegin.data(), mFirst.data(), mSecond.data(), mWeight.data(), a, b, c, std::size_t(lanes));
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
