// Error-bounded quantisation of field coefficients (format/SPEC.md §6.7).
// Includes OpenVDB's half only, so the float16 rounding checked here is the
// one OpenVDB's writer applies.
#include "haze/format/quantize.h"

#include <openvdb/Types.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "haze/format/error.h"

namespace haze {
namespace {

/// How many times the step may be halved below the largest power of two
/// ≤ 2·ε·D before falling back to plain rounding. Each halving buys one bit
/// of headroom for the float16 rounding; 16 is far more than any shell needs.
constexpr int kMaxHalvings = 16;

double roundedToHalf(double x) { return double(float(openvdb::math::half(float(x)))); }

/// The flat index of coefficient 0 of (shell, sample-in-shell, channel).
std::size_t baseIndex(const Field& f, int shell, std::size_t sampleInShell, int channel) {
    const std::size_t perShell = std::size_t(f.layout.nTheta) * std::size_t(f.layout.nPhi);
    return ((std::size_t(shell) * perShell + sampleInShell) * std::size_t(f.channelCount()) + std::size_t(channel)) *
           std::size_t(f.coefficientCount());
}

/// Largest power of two ≤ x (x > 0, finite).
double powerOfTwoFloor(double x) {
    int exponent = 0;
    std::frexp(x, &exponent); // x = m·2^e, m in [0.5, 1)
    return std::ldexp(1.0, exponent - 1);
}

} // namespace

double shellMeanAbsDc(const Field& field, int shell, int channel) {
    const std::size_t perShell = std::size_t(field.layout.nTheta) * std::size_t(field.layout.nPhi);
    double sum = 0;
    for (std::size_t s = 0; s < perShell; ++s) sum += std::abs(double(field.coefficients[baseIndex(field, shell, s, channel)]));
    return sum / double(perShell);
}

std::vector<bool> halfMeetsBound(const Field& field, double relativeTolerance) {
    if (!(relativeTolerance >= 0) || !std::isfinite(relativeTolerance))
        throw Error("quantisation of " + field.metadata.nodeName + ": relative tolerance " +
                    std::to_string(relativeTolerance) + " must be finite and ≥ 0");
    const std::size_t perShell = std::size_t(field.layout.nTheta) * std::size_t(field.layout.nPhi);
    const int nCoeff = field.coefficientCount();
    std::vector<bool> fits(std::size_t(nCoeff), true);
    for (int shell = 0; shell < field.layout.nShells; ++shell)
        for (int c = 0; c < field.channelCount(); ++c) {
            const double bound = relativeTolerance * shellMeanAbsDc(field, shell, c);
            for (std::size_t s = 0; s < perShell; ++s) {
                const std::size_t base = baseIndex(field, shell, s, c);
                for (int n = 0; n < nCoeff; ++n) {
                    const double x = double(field.coefficients[base + std::size_t(n)]);
                    // The nearest half is the best any step can give (the same
                    // test quantizeCoefficients makes before its step search).
                    if (fits[std::size_t(n)] && !(std::abs(roundedToHalf(x) - x) <= bound)) fits[std::size_t(n)] = false;
                }
            }
        }
    return fits;
}

QuantizationResult quantizeCoefficients(Field& field, double relativeTolerance, bool toHalf) {
    return quantizeCoefficients(field, relativeTolerance, std::vector<bool>(std::size_t(field.coefficientCount()), toHalf));
}

QuantizationResult quantizeCoefficients(Field& field, double relativeTolerance, const std::vector<bool>& halfGrids) {
    if (!(relativeTolerance >= 0) || !std::isfinite(relativeTolerance))
        throw Error("quantisation of " + field.metadata.nodeName + ": relative tolerance " +
                    std::to_string(relativeTolerance) + " must be finite and ≥ 0");
    if (halfGrids.size() != std::size_t(field.coefficientCount()))
        throw Error("quantisation of " + field.metadata.nodeName + ": " + std::to_string(halfGrids.size()) +
                    " grid precisions given for " + std::to_string(field.coefficientCount()) + " coefficients");
    QuantizationResult result;
    const std::size_t perShell = std::size_t(field.layout.nTheta) * std::size_t(field.layout.nPhi);
    const int nCoeff = field.coefficientCount();
    std::vector<float> out = field.coefficients;
    std::vector<double> x(perShell);
    std::vector<float> candidate(perShell);

    for (int shell = 0; shell < field.layout.nShells; ++shell)
        for (int c = 0; c < field.channelCount(); ++c) {
            const double d = shellMeanAbsDc(field, shell, c);
            const double bound = relativeTolerance * d;
            // One step per shell, channel and coefficient: each grid has its
            // own precision, and a coarse float32 grid (the DC) must not force
            // a finer step on the others.
            for (int n = 0; n < nCoeff; ++n) {
                const bool half = halfGrids[std::size_t(n)];
                auto stored = [&](double y) { return half ? roundedToHalf(y) : double(float(y)); };
                for (std::size_t s = 0; s < perShell; ++s)
                    x[s] = double(field.coefficients[baseIndex(field, shell, s, c) + std::size_t(n)]);

                // Tries step q (0: no rounding, only the storage conversion);
                // on success the stored values are in `candidate`.
                auto attempt = [&](double q) {
                    for (std::size_t s = 0; s < perShell; ++s) {
                        const double y = q > 0 ? std::round(x[s] / q) * q : x[s];
                        const double z = stored(y);
                        if (!(std::abs(z - x[s]) <= bound)) return false;
                        candidate[s] = float(z);
                    }
                    return true;
                };

                bool done = false;
                if (!(bound > 0) || !std::isfinite(bound)) {
                    done = attempt(0); // exact (float32 always; half only for exact halves)
                } else if (!attempt(0)) {
                    // The nearest half is the best any step can give: if it
                    // misses the bound, no quantisation makes float16 fit.
                    done = false;
                } else {
                    const double q0 = powerOfTwoFloor(2 * bound);
                    // Half grid already on a grid the search could have
                    // produced: keep it (a coarser step might fit the rounded
                    // values and move them). Not for float32 grids: their
                    // search stops at q0 (unless float32 rounding of values
                    // beyond 2^23 steps needs more), which leaves values on
                    // q0's grid unchanged, while the finest grid would accept
                    // raw float32 values of large magnitude unquantised.
                    const double finest = std::ldexp(q0, -(kMaxHalvings + 1));
                    bool onGrid = half;
                    for (std::size_t s = 0; s < perShell && onGrid; ++s)
                        onGrid = std::fmod(x[s], finest) == 0 && stored(x[s]) == x[s];
                    if (onGrid) {
                        for (std::size_t s = 0; s < perShell; ++s) candidate[s] = float(x[s]);
                        done = true;
                    }
                    for (int h = 0; h <= kMaxHalvings && !done; ++h) done = attempt(std::ldexp(q0, -h));
                    if (!done) done = attempt(0); // plain rounding, known to fit
                }
                if (!done) {
                    result.fits = false;
                    result.changed = false;
                    return result; // field untouched
                }
                for (std::size_t s = 0; s < perShell; ++s) {
                    float& target = out[baseIndex(field, shell, s, c) + std::size_t(n)];
                    const float value = candidate[s];
                    // Bitwise comparison: -0 vs 0 is a change of bytes.
                    if (std::signbit(target) != std::signbit(value) || target != value) result.changed = true;
                    target = value;
                }
            }
        }
    field.coefficients = std::move(out);
    return result;
}

ShellError measureShellError(const Field& exact, const Field& stored) {
    if (exact.kind != stored.kind || exact.shOrder != stored.shOrder ||
        exact.layout.nShells != stored.layout.nShells || exact.layout.nTheta != stored.layout.nTheta ||
        exact.layout.nPhi != stored.layout.nPhi || exact.coefficients.size() != stored.coefficients.size())
        throw Error("error measure of " + exact.metadata.nodeName + ": the two fields differ in kind, order or layout");
    ShellError out;
    const std::size_t perShell = std::size_t(exact.layout.nTheta) * std::size_t(exact.layout.nPhi);
    const std::size_t nCoeff = std::size_t(exact.coefficientCount());
    for (int shell = 0; shell < exact.layout.nShells; ++shell)
        for (int c = 0; c < exact.channelCount(); ++c) {
            double maxError = 0, sumSquares = 0;
            for (std::size_t s = 0; s < perShell; ++s) {
                const std::size_t base = baseIndex(exact, shell, s, c);
                for (std::size_t n = 0; n < nCoeff; ++n) {
                    const double e = double(stored.coefficients[base + n]) - double(exact.coefficients[base + n]);
                    maxError = std::max(maxError, std::abs(e));
                    sumSquares += e * e;
                }
            }
            if (maxError == 0) continue;
            const double d = shellMeanAbsDc(exact, shell, c);
            const double rms = std::sqrt(sumSquares / double(perShell * nCoeff));
            const double maxOverDc = d > 0 ? maxError / d : std::numeric_limits<double>::infinity();
            const double rmsOverDc = d > 0 ? rms / d : std::numeric_limits<double>::infinity();
            if (maxOverDc > out.maxOverDc) {
                out.maxOverDc = maxOverDc;
                out.worstShell = shell;
                out.worstChannel = c;
            }
            out.rmsOverDc = std::max(out.rmsOverDc, rmsOverDc);
        }
    return out;
}

} // namespace haze
