// Real SH basis evaluation, quadrature and projection (format/SPEC.md §3).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <numbers>
#include <string>

#include "haze/format/error.h"
#include "haze/format/sh.h"

namespace haze::sh {
namespace {

constexpr double kPi = std::numbers::pi;

// std::sqrt is not constexpr before C++26; Newton's iteration lets the
// normalisation tables below be compile-time constants (no static-init order
// question, no guard in the hot path). Converges to within 1 ulp.
constexpr double constexprSqrt(double a) {
    if (a <= 0) return 0;
    double x = a > 1 ? a : 1;
    for (int i = 0; i < 128; ++i) {
        const double next = 0.5 * (x + a / x);
        if (next == x) break;
        x = next;
    }
    return x;
}

// Write y_lm = F_l^m(z) · C_m(x, y) for m > 0 and F_l^|m|(z) · S_|m|(x, y) for
// m < 0, where C_m + i·S_m = (x + iy)^m = sin^m θ · e^{imφ} and F_l^m is the
// polynomial part of the normalised associated Legendre function including
// the Condon–Shortley phase and the √2 of the real basis. F obeys the
// normalised form of the three-term recurrence in l (A&S 8.5.3, rescaled;
// cf. Press et al., Numerical Recipes 3rd ed., §6.7):
//     F_l^m = a_lm · z · F_{l−1}^m − b_lm · F_{l−2}^m,
//     a_lm = √((4l² − 1)/(l² − m²)),
//     b_lm = √((2l + 1)(l + m − 1)(l − m − 1) / ((2l − 3)(l² − m²))),
// started from F_m^m = s_m (−1)^m (2m − 1)!! √((2m + 1)/(4π (2m)!)),
// s_0 = 1, s_{m>0} = √2, and F_{m−1}^m = 0.
struct BasisTables {
    std::array<double, kMaxOrder> diagonal{};                      // F_m^m
    std::array<std::array<double, kMaxOrder>, kMaxOrder> a{};      // [l][m]
    std::array<std::array<double, kMaxOrder>, kMaxOrder> b{};      // [l][m]
};

constexpr BasisTables makeBasisTables() {
    BasisTables t;
    for (int m = 0; m < kMaxOrder; ++m) {
        double factorial2m = 1;
        for (int k = 2; k <= 2 * m; ++k) factorial2m *= k;
        double doubleFactorial = 1;
        for (int k = 2 * m - 1; k > 1; k -= 2) doubleFactorial *= k;
        const double sign = (m % 2 == 0) ? 1.0 : -1.0;
        const double realFactor = (m == 0) ? 1.0 : constexprSqrt(2.0);
        t.diagonal[static_cast<size_t>(m)] =
            realFactor * sign * doubleFactorial * constexprSqrt((2.0 * m + 1) / (4.0 * kPi * factorial2m));
        for (int l = m + 1; l < kMaxOrder; ++l) {
            const double l2m2 = double(l) * l - double(m) * m;
            t.a[static_cast<size_t>(l)][static_cast<size_t>(m)] = constexprSqrt((4.0 * l * l - 1) / l2m2);
            t.b[static_cast<size_t>(l)][static_cast<size_t>(m)] =
                l >= m + 2 ? constexprSqrt((2.0 * l + 1) * (l + m - 1) * (l - m - 1) / ((2.0 * l - 3) * l2m2)) : 0.0;
        }
    }
    return t;
}

template <class T>
struct TypedTables {
    std::array<T, kMaxOrder> diagonal{};
    std::array<std::array<T, kMaxOrder>, kMaxOrder> a{};
    std::array<std::array<T, kMaxOrder>, kMaxOrder> b{};
};

template <class T>
constexpr TypedTables<T> castTables(const BasisTables& t) {
    TypedTables<T> r;
    for (size_t m = 0; m < kMaxOrder; ++m) {
        r.diagonal[m] = static_cast<T>(t.diagonal[m]);
        for (size_t l = 0; l < kMaxOrder; ++l) {
            r.a[l][m] = static_cast<T>(t.a[l][m]);
            r.b[l][m] = static_cast<T>(t.b[l][m]);
        }
    }
    return r;
}

constexpr BasisTables kTables = makeBasisTables();
constexpr TypedTables<double> kTablesDouble = castTables<double>(kTables);
constexpr TypedTables<float> kTablesFloat = castTables<float>(kTables);

template <class T>
void evaluateBasisImpl(int order, T x, T y, T z, T* out, const TypedTables<T>& t) {
    checkOrder(order, "sh::evaluateBasis");
    T c = 1, s = 0; // C_m, S_m
    for (int m = 0; m < order; ++m) {
        T previous = 0;
        T current = t.diagonal[static_cast<size_t>(m)];
        out[index(m, m)] = current * c;
        if (m > 0) out[index(m, -m)] = current * s;
        for (int l = m + 1; l < order; ++l) {
            const T next = t.a[static_cast<size_t>(l)][static_cast<size_t>(m)] * z * current -
                           t.b[static_cast<size_t>(l)][static_cast<size_t>(m)] * previous;
            previous = current;
            current = next;
            out[index(l, m)] = current * c;
            if (m > 0) out[index(l, -m)] = current * s;
        }
        const T nextC = x * c - y * s;
        s = x * s + y * c;
        c = nextC;
    }
}

// P_n(t) and P_{n−1}(t) by Bonnet's recurrence (k+1) P_{k+1} = (2k+1) t P_k − k P_{k−1}.
void legendre(int n, double t, double& pn, double& pnMinus1) {
    double p0 = 1, p1 = t;
    if (n == 0) {
        pn = 1;
        pnMinus1 = 0;
        return;
    }
    for (int k = 1; k < n; ++k) {
        const double p2 = ((2.0 * k + 1) * t * p1 - k * p0) / (k + 1);
        p0 = p1;
        p1 = p2;
    }
    pn = p1;
    pnMinus1 = p0;
}

} // namespace

void checkOrder(int order, const char* context) {
    if (order < 1 || order > kMaxOrder)
        throw Error(std::string(context) + ": order " + std::to_string(order) + " out of range 1.." +
                    std::to_string(kMaxOrder));
}

void evaluateBasis(int order, double x, double y, double z, double* out) {
    evaluateBasisImpl(order, x, y, z, out, kTablesDouble);
}

void evaluateBasis(int order, float x, float y, float z, float* out) {
    evaluateBasisImpl(order, x, y, z, out, kTablesFloat);
}

void evaluateBasisBatch(int order, std::size_t count, const float* x, const float* y, const float* z, float* out,
                        std::size_t stride) {
    checkOrder(order, "sh::evaluateBasisBatch");
    // evaluateBasisImpl with the vector index innermost, in chunks that keep
    // the recurrence state (C_m, S_m, F_{l-1}^m, F_l^m) on the stack.
    constexpr std::size_t kChunk = 64;
    const TypedTables<float>& t = kTablesFloat;
    alignas(64) float c[kChunk], s[kChunk], previous[kChunk], current[kChunk];
    for (std::size_t first = 0; first < count; first += kChunk) {
        const std::size_t n = std::min(kChunk, count - first);
        const float* xs = x + first;
        const float* ys = y + first;
        const float* zs = z + first;
        float* o = out + first;
        for (std::size_t b = 0; b < n; ++b) c[b] = 1, s[b] = 0;
        for (int m = 0; m < order; ++m) {
            const float diagonal = t.diagonal[static_cast<size_t>(m)];
            float* cosine = o + std::size_t(index(m, m)) * stride;
            for (std::size_t b = 0; b < n; ++b) {
                previous[b] = 0;
                current[b] = diagonal;
                cosine[b] = diagonal * c[b];
            }
            if (m > 0) {
                float* sine = o + std::size_t(index(m, -m)) * stride;
                for (std::size_t b = 0; b < n; ++b) sine[b] = diagonal * s[b];
            }
            for (int l = m + 1; l < order; ++l) {
                const float a = t.a[static_cast<size_t>(l)][static_cast<size_t>(m)];
                const float bl = t.b[static_cast<size_t>(l)][static_cast<size_t>(m)];
                float* cosineL = o + std::size_t(index(l, m)) * stride;
                for (std::size_t b = 0; b < n; ++b) {
                    const float next = a * zs[b] * current[b] - bl * previous[b];
                    previous[b] = current[b];
                    current[b] = next;
                    cosineL[b] = next * c[b];
                }
                if (m > 0) {
                    float* sineL = o + std::size_t(index(l, -m)) * stride;
                    for (std::size_t b = 0; b < n; ++b) sineL[b] = current[b] * s[b];
                }
            }
            for (std::size_t b = 0; b < n; ++b) {
                const float nextC = xs[b] * c[b] - ys[b] * s[b];
                s[b] = xs[b] * s[b] + ys[b] * c[b];
                c[b] = nextC;
            }
        }
    }
}

double reconstruct(int order, const double* coefficients, const Vec3& direction) {
    std::array<double, coefficientCount(kMaxOrder)> y;
    evaluateBasis(order, direction, y.data());
    double sum = 0;
    for (int i = 0; i < coefficientCount(order); ++i) sum += coefficients[i] * y[static_cast<size_t>(i)];
    return sum;
}

QuadratureRule gaussLegendreRule(int nTheta, int nPhi) {
    if (nTheta < 1 || nPhi < 1)
        throw Error("sh::gaussLegendreRule: node counts must be positive (nTheta " + std::to_string(nTheta) +
                    ", nPhi " + std::to_string(nPhi) + ")");
    // Nodes: roots of P_n by Newton's iteration from Tricomi's estimate
    // cos(π(i + 3/4)/(n + 1/2)); weights w = 2 / ((1 − t²) P_n'(t)²)
    // (Abramowitz & Stegun 25.4.29). The rule is symmetric, so solve one half.
    const int n = nTheta;
    std::vector<double> nodes(static_cast<size_t>(n)), nodeWeights(static_cast<size_t>(n));
    for (int i = 0; i < (n + 1) / 2; ++i) {
        double t = (n % 2 == 1 && i == n / 2) ? 0.0 : std::cos(kPi * (i + 0.75) / (n + 0.5));
        double pn = 0, pn1 = 0, derivative = 0;
        for (int iteration = 0; iteration < 100; ++iteration) {
            legendre(n, t, pn, pn1);
            derivative = n * (t * pn - pn1) / (t * t - 1);
            const double step = pn / derivative;
            t -= step;
            // Quadratic convergence: after a step this small the rest is rounding.
            if (std::abs(step) < 1e-15) break;
        }
        legendre(n, t, pn, pn1);
        derivative = n * (t * pn - pn1) / (t * t - 1);
        const double w = 2 / ((1 - t * t) * derivative * derivative);
        nodes[static_cast<size_t>(i)] = t;
        nodes[static_cast<size_t>(n - 1 - i)] = -t;
        nodeWeights[static_cast<size_t>(i)] = w;
        nodeWeights[static_cast<size_t>(n - 1 - i)] = w;
    }

    QuadratureRule rule;
    const size_t count = static_cast<size_t>(nTheta) * static_cast<size_t>(nPhi);
    rule.directions.reserve(count);
    rule.weights.reserve(count);
    const double dPhi = 2 * kPi / nPhi;
    for (int j = 0; j < nTheta; ++j) {
        const double t = nodes[static_cast<size_t>(j)];
        const double sinTheta = std::sqrt(std::max(0.0, 1 - t * t));
        for (int k = 0; k < nPhi; ++k) {
            const double phi = (k + 0.5) * dPhi;
            rule.directions.emplace_back(sinTheta * std::cos(phi), sinTheta * std::sin(phi), t);
            rule.weights.push_back(nodeWeights[static_cast<size_t>(j)] * dPhi);
        }
    }
    return rule;
}

void projectSamples(int order, std::span<const Vec3> directions, std::span<const double> weights,
                    std::span<const double> values, double* out) {
    checkOrder(order, "sh::projectSamples");
    if (weights.size() != directions.size() || values.size() != directions.size())
        throw Error("sh::projectSamples: " + std::to_string(directions.size()) + " directions, " +
                    std::to_string(weights.size()) + " weights and " + std::to_string(values.size()) +
                    " values (must be equal)");
    const int count = coefficientCount(order);
    std::array<double, coefficientCount(kMaxOrder)> y;
    for (size_t n = 0; n < directions.size(); ++n) {
        evaluateBasis(order, directions[n], y.data());
        const double fw = values[n] * weights[n];
        for (int i = 0; i < count; ++i) out[i] += fw * y[static_cast<size_t>(i)];
    }
}

std::vector<double> bandEnergy(int order, const double* coefficients) {
    checkOrder(order, "sh::bandEnergy");
    std::vector<double> energy(static_cast<size_t>(order), 0.0);
    for (int l = 0; l < order; ++l)
        for (int m = -l; m <= l; ++m) energy[static_cast<size_t>(l)] += coefficients[index(l, m)] * coefficients[index(l, m)];
    return energy;
}

} // namespace haze::sh
