#include "haze/format/scalar_srf.h"

#include <algorithm>
#include <cmath>

namespace haze {

bool validSrfColour(const std::array<float, 3>& colour) {
    const bool finite = std::all_of(colour.begin(), colour.end(), [](float c) { return std::isfinite(c) && c >= 0; });
    return finite && std::max({colour[0], colour[1], colour[2]}) == 1.f;
}

std::optional<std::array<float, 3>> srfColourOfEmission(const Vec3& emission, int& reference) {
    const double c[3] = {emission.x, emission.y, emission.z};
    reference = c[0] >= c[1] && c[0] >= c[2] ? 0 : (c[1] >= c[2] ? 1 : 2);
    if (!(c[reference] > 0) || !std::isfinite(c[reference])) return std::nullopt;
    std::array<float, 3> colour{};
    for (int k = 0; k < 3; ++k) colour[std::size_t(k)] = k == reference ? 1.f : float(c[k] / c[reference]);
    return colour;
}

std::vector<float> srfScalarChannel(const Field& srf, int reference) {
    const std::size_t n = std::size_t(srf.coefficientCount()), samples = srf.layout.sampleCount();
    std::vector<float> scalar(samples * n);
    for (std::size_t s = 0; s < samples; ++s)
        std::copy_n(srf.coefficients.data() + (s * 3 + std::size_t(reference)) * n, n, scalar.data() + s * n);
    return scalar;
}

void setSrfChannels(Field& srf, const std::array<float, 3>& colour, const float* scalar) {
    const std::size_t n = std::size_t(srf.coefficientCount()), samples = srf.layout.sampleCount();
    for (std::size_t s = 0; s < samples; ++s)
        for (std::size_t c = 0; c < 3; ++c) {
            float* out = srf.coefficients.data() + (s * 3 + c) * n;
            for (std::size_t k = 0; k < n; ++k) out[k] = colour[c] * scalar[s * n + k];
        }
}

std::size_t srfColourMismatches(const Field& srf, const std::array<float, 3>& colour) {
    const std::size_t reference = std::size_t(srfColourReference(colour));
    const std::size_t n = std::size_t(srf.coefficientCount()), samples = srf.layout.sampleCount();
    std::size_t mismatches = 0;
    for (std::size_t s = 0; s < samples; ++s) {
        const float* v = srf.coefficients.data() + s * 3 * n;
        for (std::size_t k = 0; k < n; ++k)
            for (std::size_t c = 0; c < 3; ++c) mismatches += v[c * n + k] != colour[c] * v[reference * n + k];
    }
    return mismatches;
}

} // namespace haze
