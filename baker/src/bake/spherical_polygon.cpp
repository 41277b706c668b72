#include "spherical_polygon.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "haze/format/error.h"

namespace haze::bake {
namespace {

/// Band l of Wang & Ramamoorthi's solve: 2l+1 axes w_k and the inverse of
/// M[k][m] = 4π/(2l+1) · y_lm(w_k), so that ∫ y_lm = Σ_k inverse[m][k] ·
/// ∫ P_l(w_k·ω) (the addition theorem P_l(w·ω) = 4π/(2l+1) Σ_m y_lm(w) y_lm(ω)).
struct BandSolve {
    std::vector<Vec3> axes;
    std::vector<double> inverse;  // (2l+1)², row m, column k
    std::vector<double> legendre; // P_l(t) = Σ_k legendre[k] t^k
    double condition = 0;         // ‖M‖·‖M⁻¹‖ (Frobenius)
};

std::vector<double> invert(std::vector<double> m, int n) {
    std::vector<double> inv(std::size_t(n) * n, 0.0);
    for (int i = 0; i < n; ++i)
        inv[std::size_t(i) * n + i] = 1;
    for (int col = 0; col < n; ++col) {
        int pivot = col;
        for (int r = col + 1; r < n; ++r)
            if (std::abs(m[std::size_t(r) * n + col]) > std::abs(m[std::size_t(pivot) * n + col]))
                pivot = r;
        if (!(std::abs(m[std::size_t(pivot) * n + col]) > 1e-12))
            throw Error("spherical polygon projection: singular axis matrix");
        for (int k = 0; k < n; ++k) {
            std::swap(m[std::size_t(col) * n + k], m[std::size_t(pivot) * n + k]);
            std::swap(inv[std::size_t(col) * n + k], inv[std::size_t(pivot) * n + k]);
        }
        const double d = m[std::size_t(col) * n + col];
        for (int k = 0; k < n; ++k) {
            m[std::size_t(col) * n + k] /= d;
            inv[std::size_t(col) * n + k] /= d;
        }
        for (int r = 0; r < n; ++r) {
            if (r == col)
                continue;
            const double f = m[std::size_t(r) * n + col];
            if (f == 0)
                continue;
            for (int k = 0; k < n; ++k) {
                m[std::size_t(r) * n + k] -= f * m[std::size_t(col) * n + k];
                inv[std::size_t(r) * n + k] -= f * inv[std::size_t(col) * n + k];
            }
        }
    }
    return inv;
}

const std::vector<BandSolve>& bandSolves() {
    static const std::vector<BandSolve> solves = [] {
        std::vector<BandSolve> out(sh::kMaxOrder);
        std::vector<std::vector<double>> legendre = {{1.0}, {0.0, 1.0}};
        for (int l = 1; l + 1 < sh::kMaxOrder; ++l) {
            std::vector<double> next(std::size_t(l) + 2, 0.0);
            for (int k = 0; k <= l; ++k)
                next[std::size_t(k) + 1] += (2 * l + 1) * legendre[std::size_t(l)][std::size_t(k)] / (l + 1);
            for (int k = 0; k < l; ++k)
                next[std::size_t(k)] -= l * legendre[std::size_t(l) - 1][std::size_t(k)] / double(l + 1);
            legendre.push_back(next);
        }
        for (int l = 0; l < sh::kMaxOrder; ++l) {
            BandSolve& band = out[std::size_t(l)];
            const int n = 2 * l + 1;
            // Axes: of 64 fixed pseudo-random sets, the one whose M is best
            // conditioned (Frobenius norms; ‖M‖·‖M⁻¹‖ is printed by the
            // tests). Symmetric sets such as a Fibonacci spiral can be
            // singular (three points of one were coplanar).
            double bestCondition = 1e300;
            for (std::uint32_t seed = 0; seed < 64; ++seed) {
                std::vector<Vec3> axes;
                std::uint32_t state = 0x9e3779b9u * (seed + 1) + std::uint32_t(l) * 0x85ebca6bu;
                auto next = [&state] {
                    state ^= state >> 16, state *= 0x7feb352dU, state ^= state >> 15, state *= 0x846ca68bU,
                        state ^= state >> 16;
                    return state * (1.0 / 4294967296.0);
                };
                for (int k = 0; k < n; ++k) {
                    const double z = 2 * next() - 1, phi = 2 * M_PI * next();
                    const double r = std::sqrt(std::max(0.0, 1 - z * z));
                    axes.push_back(Vec3{r * std::cos(phi), r * std::sin(phi), z});
                }
                std::vector<double> m(std::size_t(n) * n);
                std::array<double, sh::kMaxOrder * sh::kMaxOrder> y{};
                for (int k = 0; k < n; ++k) {
                    sh::evaluateBasis(l + 1, axes[std::size_t(k)], y.data());
                    for (int mm = -l; mm <= l; ++mm)
                        m[std::size_t(k) * n + std::size_t(mm + l)] =
                            4 * M_PI / n * y[std::size_t(sh::index(l, mm))];
                }
                std::vector<double> inverse;
                try {
                    inverse = invert(m, n);
                } catch (const Error&) {
                    continue;
                }
                double norm = 0, inverseNorm = 0;
                for (std::size_t e = 0; e < m.size(); ++e)
                    norm += m[e] * m[e], inverseNorm += inverse[e] * inverse[e];
                const double condition = std::sqrt(norm * inverseNorm);
                if (condition < bestCondition) {
                    bestCondition = condition;
                    band.axes = axes;
                    band.inverse = inverse; // Y = M⁻¹ Z, M[k][m]
                    band.condition = condition;
                }
            }
            band.legendre = legendre[std::size_t(l)];
        }
        return out;
    }();
    return solves;
}

} // namespace

double sphericalTriangleArea(const Vec3& a, const Vec3& b, const Vec3& c) {
    const double numerator = std::abs(dot(a, cross(b, c)));
    const double denominator = 1 + dot(a, b) + dot(b, c) + dot(c, a);
    return 2 * std::atan2(numerator, denominator);
}

void sphericalTriangleProjection(int order, const Vec3& a, const Vec3& b, const Vec3& c, double* out) {
    const int n = order * order;
    std::fill(out, out + n, 0.0);
    // Interior on the positive side of every edge normal v_j × v_{j+1}.
    std::array<Vec3, 3> v = {a, b, c};
    if (dot(a, cross(b, c)) < 0)
        std::swap(v[1], v[2]);
    const double area = sphericalTriangleArea(a, b, c);
    if (!(area > 0))
        return;
    struct Edge {
        Vec3 start, end, normal, startTangent, endTangent;
        double angle = 0;
    };
    std::array<Edge, 3> edges;
    for (int j = 0; j < 3; ++j) {
        Edge& e = edges[std::size_t(j)];
        e.start = v[std::size_t(j)];
        e.end = v[std::size_t((j + 1) % 3)];
        const Vec3 normal = cross(e.start, e.end);
        const double sine = length(normal);
        e.angle = std::atan2(sine, dot(e.start, e.end));
        if (!(sine > 0))
            continue; // a zero-length edge adds nothing
        e.normal = normal / sine;
        e.startTangent = cross(e.normal, e.start);
        e.endTangent = cross(e.normal, e.end);
    }
    const std::vector<BandSolve>& solves = bandSolves();
    std::array<double, 2 * sh::kMaxOrder + 1> integrals{};
    for (int l = 0; l < order; ++l) {
        const BandSolve& band = solves[std::size_t(l)];
        const int axes = 2 * l + 1;
        for (int k = 0; k < axes; ++k) {
            const Vec3& w = band.axes[std::size_t(k)];
            // Axial moments τ_m = ∫_T (w·ω)^m dω (Arvo 1995):
            // τ_m = ((m − 1) τ_{m−2} + Σ_j (w·n_j) E_j^{m−1}) / (m + 1), τ_0 = area,
            // E_j^k = ∫_0^{Θ_j} (w·ω_j(s))^k ds along edge j, by
            // E^k = ((k − 1) c² E^{k−2} − [f^{k−1} f']) / k, f = w·ω(s), c² = f² + f'².
            std::array<double, sh::kMaxOrder> edgeSum{};
            for (const Edge& e : edges) {
                if (!(e.angle > 0))
                    continue;
                const double f0 = dot(w, e.start), fp0 = dot(w, e.startTangent);
                const double f1 = dot(w, e.end), fp1 = dot(w, e.endTangent);
                const double c2 = f0 * f0 + fp0 * fp0, wn = dot(w, e.normal);
                double previous = e.angle, current = fp0 - fp1; // E^0, E^1
                double power0 = 1, power1 = 1;                  // f0^{k−1}, f1^{k−1}
                edgeSum[0] += wn * previous;
                if (l >= 2)
                    edgeSum[1] += wn * current;
                for (int kk = 2; kk < l; ++kk) {
                    power0 *= f0, power1 *= f1;
                    const double next = ((kk - 1) * c2 * previous - (power1 * fp1 - power0 * fp0)) / kk;
                    previous = current;
                    current = next;
                    edgeSum[std::size_t(kk)] += wn * current;
                }
            }
            std::array<double, sh::kMaxOrder> tau{};
            tau[0] = area;
            if (l >= 1)
                tau[1] = edgeSum[0] / 2;
            for (int m = 2; m <= l; ++m)
                tau[std::size_t(m)] =
                    ((m - 1) * tau[std::size_t(m) - 2] + edgeSum[std::size_t(m) - 1]) / (m + 1);
            double z = 0;
            for (int m = 0; m <= l; ++m)
                z += band.legendre[std::size_t(m)] * tau[std::size_t(m)];
            integrals[std::size_t(k)] = z;
        }
        for (int m = 0; m < axes; ++m) {
            double sum = 0;
            for (int k = 0; k < axes; ++k)
                sum += band.inverse[std::size_t(m) * axes + k] * integrals[std::size_t(k)];
            out[sh::index(l, m - l)] = sum;
        }
    }
}

SphericalTriangleMap::SphericalTriangleMap(const Vec3& a, const Vec3& b, const Vec3& c)
    : mA(a), mB(b), mC(c) {
    mArea = sphericalTriangleArea(a, b, c);
    const Vec3 towardB = b - a * dot(a, b), towardC = c - a * dot(a, c);
    mCPerpendicular = normalize(towardC);
    const Vec3 unitB = normalize(towardB);
    mCosAlpha = dot(unitB, mCPerpendicular);
    mSinAlpha = length(cross(unitB, mCPerpendicular));
    mAlpha = std::atan2(mSinAlpha, mCosAlpha);
    mCosC = dot(a, b);
}

Vec3 SphericalTriangleMap::edgePoint(double xi1) const {
    const double subArea = xi1 * mArea;
    const double s = std::sin(subArea - mAlpha), t = std::cos(subArea - mAlpha);
    const double u = t - mCosAlpha, v = s + mSinAlpha * mCosC;
    double q = ((v * t - u * s) * mCosAlpha - v) / ((v * s + u * t) * mSinAlpha);
    q = std::clamp(q, -1.0, 1.0);
    return mA * q + mCPerpendicular * std::sqrt(std::max(0.0, 1 - q * q));
}

Vec3 SphericalTriangleMap::point(const Vec3& edgePoint, double xi2) const {
    // 1 − cos(B, Ĉ) as |Ĉ − B|²/2 and sin² as (1 − z)(1 + z): no cancellation
    // for a small triangle.
    const Vec3 chord = edgePoint - mB;
    const double oneMinusZ = xi2 * 0.5 * dot(chord, chord);
    const Vec3 perpendicular = edgePoint - mB * dot(edgePoint, mB);
    const double perpendicularLength = length(perpendicular);
    if (!(perpendicularLength > 0))
        return mB;
    return mB * (1 - oneMinusZ) +
           perpendicular * (std::sqrt(std::max(0.0, oneMinusZ * (2 - oneMinusZ))) / perpendicularLength);
}

const GaussRule01& gaussRule01(int n) {
    static const std::array<GaussRule01, kMaxGaussPoints + 1> rules = [] {
        std::array<GaussRule01, kMaxGaussPoints + 1> out{};
        for (int count = 1; count <= kMaxGaussPoints; ++count) {
            GaussRule01& rule = out[std::size_t(count)];
            rule.count = count;
            for (int i = 0; i < count; ++i) {
                // Newton on P_count from the Chebyshev-like initial guess.
                double x = std::cos(M_PI * (i + 0.75) / (count + 0.5)), derivative = 0;
                for (int iteration = 0; iteration < 100; ++iteration) {
                    double p0 = 1, p1 = x;
                    for (int k = 2; k <= count; ++k) {
                        const double p2 = ((2 * k - 1) * x * p1 - (k - 1) * p0) / k;
                        p0 = p1;
                        p1 = p2;
                    }
                    derivative = count * (x * p1 - p0) / (x * x - 1);
                    const double step = p1 / derivative;
                    x -= step;
                    if (std::abs(step) < 1e-16)
                        break;
                }
                double p0 = 1, p1 = x;
                for (int k = 2; k <= count; ++k) {
                    const double p2 = ((2 * k - 1) * x * p1 - (k - 1) * p0) / k;
                    p0 = p1;
                    p1 = p2;
                }
                derivative = count * (x * p1 - p0) / (x * x - 1);
                rule.nodes[std::size_t(i)] = 0.5 * (1 - x);
                rule.weights[std::size_t(i)] =
                    1 / ((1 - x * x) * derivative * derivative); // 2/(…) on [−1,1], halved
            }
        }
        return out;
    }();
    if (n < 1 || n > kMaxGaussPoints)
        throw Error("gaussRule01: " + std::to_string(n) + " points: must be 1.." +
                    std::to_string(kMaxGaussPoints));
    return rules[std::size_t(n)];
}

} // namespace haze::bake
