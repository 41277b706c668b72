#pragma once
// Helpers of the SH tests (sh_basis, sh_gaunt, sh_rotation): random
// coefficient vectors and an independent quadrature rule.

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "haze/format/sh.h"

namespace haze::sh::test {

/// N = order² coefficients uniform in [−1, 1], reproducible from `seed`.
inline std::vector<double> randomCoefficients(int order, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> uniform(-1, 1);
    std::vector<double> f(static_cast<size_t>(coefficientCount(order)));
    for (double& v : f) v = uniform(rng);
    return f;
}

/// Fejér's first rule on the cell-centred latitude–longitude grid:
/// θ_j = (j + ½)π/n, w_j = (2/n)[1 − 2 Σ_{k=1}^{⌊n/2⌋} cos(2kθ_j)/(4k² − 1)],
/// exact for polynomials in cos θ of degree ≤ n − 1 (Fejér 1933; Waldvogel
/// 2006). Times nPhi azimuths φ_k = 2πk/nPhi (not offset like the GL rule's),
/// exact for degree ≤ min(nTheta − 1, nPhi − 1) on S². Shares nothing with
/// gaussLegendreRule (no Newton iteration, different nodes and weights), the
/// rule the library builds its tables with.
inline QuadratureRule fejerRule(int nTheta, int nPhi) {
    constexpr double kPi = std::numbers::pi;
    QuadratureRule rule;
    for (int j = 0; j < nTheta; ++j) {
        const double theta = (j + 0.5) * kPi / nTheta;
        double s = 0;
        for (int k = 1; k <= nTheta / 2; ++k) s += std::cos(2 * k * theta) / (4.0 * k * k - 1);
        const double w = 2.0 / nTheta * (1 - 2 * s);
        for (int k = 0; k < nPhi; ++k) {
            const double phi = 2 * kPi * k / nPhi;
            rule.directions.emplace_back(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                                         std::cos(theta));
            rule.weights.push_back(w * 2 * kPi / nPhi);
        }
    }
    return rule;
}

} // namespace haze::sh::test
