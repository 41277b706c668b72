#pragma once
/// \file sh.h
/// Real spherical harmonics: the one convention every haze asset uses.
///
/// Convention (format/SPEC.md §3): real, orthonormal SH on S²
/// with the Condon–Shortley phase, index i = l(l+1)+m, bands l = 0..L−1,
/// N = L² coefficients, evaluated as polynomials of the unit vector (x, y, z)
/// with +z the polar axis of the basis:
///
///     y0 = 1/(2√π),  y1 = −c1·y,  y2 = c1·z,  y3 = −c1·x   (c1 = √(3/4π)), ...
///
/// "order" is always L (the number of bands), 1 ≤ L ≤ kMaxOrder.
/// Projection: f_i = ∫ f(ω) y_i(ω) dω; reconstruction f(ω) ≈ Σ f_i y_i(ω).
///
/// Everything here is pure math: no I/O, no allocation in the per-point
/// functions, thread-safe.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "haze/format/math.h"

namespace haze::sh {

/// Largest supported order L (bands 0..7, N = 64).
constexpr int kMinOrder = 1, kMaxOrder = 8;
/// √(4π), correctly rounded: the y0 coefficient of the constant function 1
/// (∫ y0 dω with y0 = 1/(2√π)), so an unoccluded OOF is (√(4π), 0, …) and a
/// DC coefficient c0 stands for the mean c0 / √(4π).
constexpr double kSqrt4Pi = 3.5449077018110320546;
constexpr int coefficientCount(int order) { return order * order; }
constexpr int index(int l, int m) { return l * (l + 1) + m; }
/// Band l of coefficient index i.
constexpr int bandOf(int i) {
    int l = 0;
    while ((l + 1) * (l + 1) <= i) ++l;
    return l;
}

/// Throws haze::Error unless 1 ≤ order ≤ kMaxOrder; `context` names the caller.
void checkOrder(int order, const char* context);

/// Evaluates y_0 … y_{N−1} at the unit vector (x, y, z) into out[0..N). No
/// trigonometry: recurrences in x, y, z only. The vector must be unit length.
void evaluateBasis(int order, double x, double y, double z, double* out);
void evaluateBasis(int order, float x, float y, float z, float* out);
inline void evaluateBasis(int order, const Vec3& d, double* out) { evaluateBasis(order, d.x, d.y, d.z, out); }

/// Evaluates the basis at `count` unit vectors given as structure of arrays
/// (x[b], y[b], z[b]): y_i at vector b goes to out[i·stride + b], so that each
/// coefficient's values over the batch are contiguous (a loop over b per
/// coefficient is what a compiler vectorises). The same recurrence as the
/// scalar float evaluateBasis, so the values agree with it to rounding.
/// Requires stride ≥ count; out holds N·stride floats. No allocation.
void evaluateBasisBatch(int order, std::size_t count, const float* x, const float* y, const float* z, float* out,
                        std::size_t stride);

/// Reconstructs f(ω) = Σ f_i y_i(ω).
double reconstruct(int order, const double* coefficients, const Vec3& direction);

/// A spherical quadrature rule: ∫ f dω ≈ Σ w_n f(ω_n).
struct QuadratureRule {
    std::vector<Vec3> directions;
    std::vector<double> weights;
};
/// Gauss–Legendre nodes in cos θ (about +z) times nPhi uniform azimuths:
/// exact for every polynomial of degree ≤ min(2·nTheta−1, nPhi−1) on S².
QuadratureRule gaussLegendreRule(int nTheta, int nPhi);

/// Projects samples onto SH: out_i += Σ_n w_n f_n y_i(ω_n). Accumulates into
/// out (N doubles) so callers can split a sphere into parts.
void projectSamples(int order, std::span<const Vec3> directions, std::span<const double> weights,
                    std::span<const double> values, double* out);

/// Projects an arbitrary function with a quadrature rule: returns N coefficients.
template <class Function>
std::vector<double> project(int order, const QuadratureRule& rule, Function&& f) {
    std::vector<double> out(static_cast<size_t>(coefficientCount(order)), 0.0);
    std::vector<double> y(out.size());
    for (size_t n = 0; n < rule.directions.size(); ++n) {
        const Vec3& d = rule.directions[n];
        evaluateBasis(order, d, y.data());
        const double fw = f(d) * rule.weights[n];
        for (size_t i = 0; i < y.size(); ++i) out[i] += fw * y[i];
    }
    return out;
}

/// One non-zero Gaunt coefficient Γ_ijk = ∫ y_i y_j y_k dω.
struct GauntEntry {
    std::uint16_t i, j, k;
    double value;
};

/// The exact sparse Gaunt tensor for one order: every ordered triple (i, j, k),
/// all < N, with Γ_ijk ≠ 0, sorted by (k, i, j). Counts (docs/method.md §6):
/// 83 for L = 3, 353 for L = 4, 1158 for L = 5, 2907 for L = 6.
class GauntTensor {
public:
    explicit GauntTensor(int order);
    int order() const { return mOrder; }
    std::span<const GauntEntry> entries() const { return mEntries; }
    /// Γ_ijk for any i, j, k < N (0 where it vanishes). O(log n).
    double value(int i, int j, int k) const;

private:
    int mOrder;
    std::vector<GauntEntry> mEntries;
};

/// The shared tensor for `order`, built once on first use (thread-safe).
const GauntTensor& gauntTensor(int order);

/// Truncated SH product: c_k = Σ_ij Γ_ijk a_i b_j for k < N (the projection of
/// a·b back onto the first N functions). c must not alias a or b.
void product(int order, const double* a, const double* b, double* c);
void product(int order, const float* a, const float* b, float* c);

/// Triple product ∫ A·B·C dω = Σ_ijk Γ_ijk a_i b_j c_k (Zhou et al. 2005), the
/// in-scattering integral of one light, one occluder and the phase function.
double tripleProduct(int order, const double* a, const double* b, const double* c);

/// Rotation of SH coefficient vectors. For f with coefficients `in`, apply()
/// gives the coefficients of the rotated function g(ω) = f(R⁻¹·ω). Built
/// once per rotation (band matrices, Ivanic–Ruedenberg recurrences), applied
/// many times. R must be a proper rotation (orthonormal, det +1).
class Rotation {
public:
    Rotation(int order, const Mat3& rotation);
    int order() const { return mOrder; }
    void apply(const double* in, double* out) const;
    void apply(const float* in, float* out) const;
    /// (2l+1)×(2l+1) row-major matrix of band l: out_{l,m} = Σ_m' M[m][m'] in_{l,m'}.
    std::span<const double> bandMatrix(int l) const;

private:
    int mOrder;
    std::vector<double> mMatrices; // bands concatenated
};

/// A zonal (rotationally symmetric) kernel k(ω·a), stored as its Funk–Hecke
/// eigenvalues λ_l = 2π ∫_{−1}^{1} k(t) P_l(t) dt, so that
/// the coefficients of k(ω·a) are λ_l · y_{lm}(a) and
/// ∫ k(ω·n) f(ω) dω = Σ_lm λ_l f_lm y_lm(n).
struct ZonalKernel {
    std::vector<double> lambda; // one per band
};
/// Henyey–Greenstein phase function ρ(μ) (docs/method.md §2): λ_l = g^l.
ZonalKernel henyeyGreensteinKernel(int order, double g);
/// Indicator of the cap {ω : ω·a ≥ cosHalfAngle}: λ_l = 2π ∫_{cosα}^{1} P_l.
ZonalKernel capKernel(int order, double cosHalfAngle);
/// Clamped cosine max(0, ω·n) (irradiance): λ_0 = π, λ_1 = 2π/3, λ_2 = π/4, ...
ZonalKernel clampedCosineKernel(int order);
/// Coefficients of k(ω·axis): out_lm = λ_l y_lm(axis). axis must be unit.
void kernelCoefficients(int order, const ZonalKernel& kernel, const Vec3& axis, double* out);
/// Convolution with a zonal kernel: out_lm = λ_l in_lm (may alias).
void convolve(int order, const ZonalKernel& kernel, const double* in, double* out);

/// Per-band energy E_l = Σ_m f_lm² (rotation invariant).
std::vector<double> bandEnergy(int order, const double* coefficients);

} // namespace haze::sh
