#pragma once
/// \file sh_plan.h
/// Precomputed sparse plans for SH products (docs/method.md §3), for the
/// per-point loops of a renderer: only the non-zero Gaunt entries
/// Γ_ijk = ∫ y_i y_j y_k dω (353 at L = 4), in float, in an order that keeps
/// the inner loops free of branches.
///
/// Same convention and same truncation as sh::product() (sh.h): these are
/// faster forms of it, not other products. Pure math, no I/O, no allocation
/// after construction; a plan is immutable and thread-safe once built.

#include <cstdint>
#include <vector>

#include "haze/format/sh.h"

namespace haze::sh {

/// The truncated product c_k = Σ_ij Γ_ijk a_i b_j (k < N) as a list of
/// symmetric terms: for i ≤ j, c_k += w · (a_i b_j + a_j b_i) with w = Γ_ijk
/// (i < j) or Γ_iik / 2 (i = j, exact in floating point). At L = 4 that is
/// 184 terms for the 353 ordered entries.
class ProductPlan {
public:
    explicit ProductPlan(int order);
    int order() const { return mOrder; }
    int coefficientCount() const { return mOrder * mOrder; }
    /// Number of symmetric terms (see the class comment).
    int termCount() const { return int(mWeight.size()); }
    /// Multiplies per product: scalar form (2 per term + 1 per term for the weight).
    int multiplyCount() const { return 3 * termCount(); }

    /// One product of N-vectors; c must not alias a or b.
    void product(const float* a, const float* b, float* c) const;

    /// `lanes` products at once in structure-of-arrays layout: element n of
    /// lane p at [n · lanes + p] (so the inner loop over p vectorizes).
    /// lanes ≤ kMaxLanes; c must not alias a or b.
    void productLanes(const float* a, const float* b, float* c, int lanes) const;
    static constexpr int kMaxLanes = 64;

    /// M_kj = Σ_i Γ_ijk a_i, row-major N×N: then the product with a fixed a
    /// is the dense matrix–vector product c = M·b (for a kernel shared by
    /// many points, e.g. the phase function along one view ray).
    void productMatrix(const float* a, float* matrix) const;

private:
    int mOrder;
    std::vector<std::uint32_t> mBegin;   // per output k: first term
    std::vector<std::uint8_t> mFirst, mSecond;
    std::vector<float> mWeight;
    std::vector<GauntEntry> mEntries;    // ordered entries, for productMatrix
};

/// The shared plan for `order` (built once on first use, thread-safe).
const ProductPlan& productPlan(int order);

} // namespace haze::sh
