// Zonal kernels as Funk–Hecke eigenvalues λ_l = 2π ∫ k(t) P_l(t) dt.
#include <array>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include "haze/format/error.h"
#include "haze/format/text.h"
#include "haze/format/sh.h"

namespace haze::sh {
namespace {

constexpr double kTwoPi = 2 * std::numbers::pi;

// P_0(t) … P_{count−1}(t) by Bonnet's recurrence.
std::array<double, kMaxOrder + 2> legendreValues(int count, double t) {
    std::array<double, kMaxOrder + 2> p{};
    p[0] = 1;
    if (count > 1) p[1] = t;
    for (int n = 1; n + 1 < count; ++n)
        p[static_cast<size_t>(n) + 1] =
            ((2.0 * n + 1) * t * p[static_cast<size_t>(n)] - n * p[static_cast<size_t>(n) - 1]) / (n + 1);
    return p;
}

void checkKernel(int order, const ZonalKernel& kernel, const char* context) {
    checkOrder(order, context);
    if (kernel.lambda.size() < static_cast<size_t>(order))
        throw Error(std::string(context) + ": kernel has " + std::to_string(kernel.lambda.size()) +
                    " bands, order " + std::to_string(order) + " needs " + std::to_string(order));
}

} // namespace

ZonalKernel henyeyGreensteinKernel(int order, double g) {
    checkOrder(order, "sh::henyeyGreensteinKernel");
    if (!(std::abs(g) < 1))
        throw Error("sh::henyeyGreensteinKernel: g = " + formatNumber(g, 9) + " out of range (-1, 1)");
    // ρ(t) = Σ_l (2l+1)/(4π) g^l P_l(t) (the HG generating function), so
    // λ_l = 2π · (2l+1)/(4π) · g^l · 2/(2l+1) = g^l.
    ZonalKernel kernel;
    kernel.lambda.resize(static_cast<size_t>(order));
    double power = 1;
    for (int l = 0; l < order; ++l, power *= g) kernel.lambda[static_cast<size_t>(l)] = power;
    return kernel;
}

ZonalKernel capKernel(int order, double cosHalfAngle) {
    checkOrder(order, "sh::capKernel");
    if (!(cosHalfAngle >= -1 && cosHalfAngle <= 1))
        throw Error("sh::capKernel: cosHalfAngle " + formatNumber(cosHalfAngle, 9) + " out of range [-1, 1]");
    // ∫_c^1 P_l = (P_{l−1}(c) − P_{l+1}(c)) / (2l+1) for l ≥ 1, from
    // (2l+1) P_l = P'_{l+1} − P'_{l−1} and P_n(1) = 1.
    const auto p = legendreValues(order + 1, cosHalfAngle);
    ZonalKernel kernel;
    kernel.lambda.resize(static_cast<size_t>(order));
    kernel.lambda[0] = kTwoPi * (1 - cosHalfAngle);
    for (int l = 1; l < order; ++l)
        kernel.lambda[static_cast<size_t>(l)] =
            kTwoPi * (p[static_cast<size_t>(l) - 1] - p[static_cast<size_t>(l) + 1]) / (2 * l + 1);
    return kernel;
}

ZonalKernel clampedCosineKernel(int order) {
    checkOrder(order, "sh::clampedCosineKernel");
    // t P_l = ((l+1) P_{l+1} + l P_{l−1}) / (2l+1) reduces ∫_0^1 t P_l to
    // I_n = ∫_0^1 P_n: I_0 = 1, I_n = (P_{n−1}(0) − P_{n+1}(0)) / (2n+1), where
    // P_n(0) = 0 for odd n and P_{n+1}(0) = −n/(n+1) · P_{n−1}(0). All odd
    // λ_l beyond l = 1 come out exactly 0.
    const auto p0 = legendreValues(order + 2, 0.0);
    std::array<double, kMaxOrder + 1> integral{};
    integral[0] = 1;
    for (int n = 1; n <= order; ++n)
        integral[static_cast<size_t>(n)] = (p0[static_cast<size_t>(n) - 1] - p0[static_cast<size_t>(n) + 1]) / (2 * n + 1);
    ZonalKernel kernel;
    kernel.lambda.resize(static_cast<size_t>(order));
    for (int l = 0; l < order; ++l) {
        const double below = l > 0 ? l * integral[static_cast<size_t>(l) - 1] : 0.0;
        kernel.lambda[static_cast<size_t>(l)] =
            kTwoPi * ((l + 1) * integral[static_cast<size_t>(l) + 1] + below) / (2 * l + 1);
    }
    return kernel;
}

void kernelCoefficients(int order, const ZonalKernel& kernel, const Vec3& axis, double* out) {
    checkKernel(order, kernel, "sh::kernelCoefficients");
    evaluateBasis(order, axis, out);
    for (int l = 0; l < order; ++l)
        for (int m = -l; m <= l; ++m) out[index(l, m)] *= kernel.lambda[static_cast<size_t>(l)];
}

void convolve(int order, const ZonalKernel& kernel, const double* in, double* out) {
    checkKernel(order, kernel, "sh::convolve");
    for (int l = 0; l < order; ++l)
        for (int m = -l; m <= l; ++m) out[index(l, m)] = kernel.lambda[static_cast<size_t>(l)] * in[index(l, m)];
}

} // namespace haze::sh
