// Lobe and irradiance integrals over light proxies (light_integral.h).
#include "haze/format/light_integral.h"

#include <algorithm>
#include <bit>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <numbers>
#include <string>

#include "haze/format/error.h"

namespace haze::lobe {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kTwoPi = 2 * std::numbers::pi;
constexpr double kInvFourPi = 1 / (4 * std::numbers::pi);

std::string formatNumber(double v) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%.9g", v);
    return buffer;
}

void checkG(double g, const char* context) {
    if (!(std::abs(g) < 1))
        throw Error(std::string(context) + ": g = " + formatNumber(g) + " out of range (-1, 1)");
}

void checkTableG(double g, const char* context) {
    if (!(std::abs(g) <= kMaxTableG))
        throw Error(std::string(context) + ": g = " + formatNumber(g) + " outside the tables' range [-" +
                    formatNumber(kMaxTableG) + ", " + formatNumber(kMaxTableG) + "]");
}

// w_g as a function of 1 − μ, which callers can form without cancellation
// near the peak (1 + g² − 2gμ = (1 − g)² + 2g(1 − μ)).
inline double edgeKernelOmm(double g, double oneMinusMu) {
    const double r = std::sqrt((1 - g) * (1 - g) + 2 * g * oneMinusMu);
    return g * (r + 2) / (2 * kPi * r * ((1 + r - g) * (1 + r + g)));
}

// The far kernel w_F(μ) = F(μ)/(1 − μ²), F(μ) = ∫_{−1}^μ p_g, as a function of
// 1 − μ: F = (1 − g)(1 + μ)/(2π r (1 + g + r)) without cancellation, so
// w_F = (1 − g)/(2π r (1 + g + r)(1 − μ)). Small where p is small (the back),
// singular at the peak μ = 1.
inline double farKernelOmm(double g, double oneMinusMu) {
    const double r = std::sqrt((1 - g) * (1 - g) + 2 * g * oneMinusMu);
    return (1 - g) / (2 * kPi * r * (1 + g + r) * oneMinusMu);
}

// ---- Adaptive Gauss–Kronrod (7–15) on [a, b]. ----
constexpr std::array<double, 8> kKronrodX = {
    0.991455371120812639, 0.949107912342758525, 0.864864423359769073, 0.741531185599394440,
    0.586087235467691130, 0.405845151377397167, 0.207784955007898468, 0.0};
constexpr std::array<double, 8> kKronrodW = {0.022935322010529225, 0.063092092629978553, 0.104790010322250184,
                                             0.140653259715525919, 0.169004726639267903, 0.190350578064785410,
                                             0.204432940075298892, 0.209482141084727828};
constexpr std::array<double, 4> kGaussW = {0.129484966168869693, 0.279705391489276668, 0.381830050505118945,
                                           0.417959183673469388};

template <class F> void kronrod(const F& f, double a, double b, double& value, double& error) {
    const double half = (b - a) / 2, mid = (a + b) / 2;
    double k = kKronrodW[7] * f(mid), gsum = kGaussW[3] * f(mid);
    for (int i = 0; i < 7; ++i) {
        const double dx = half * kKronrodX[std::size_t(i)];
        const double s = f(mid - dx) + f(mid + dx);
        k += kKronrodW[std::size_t(i)] * s;
        if (i % 2 == 1)
            gsum += kGaussW[std::size_t(i / 2)] * s;
    }
    value = k * half;
    error = std::abs((k - gsum) * half);
}

template <class F> double adaptive(const F& f, double a, double b, double tolerance, int depth) {
    double value, error;
    kronrod(f, a, b, value, error);
    if (error <= tolerance || depth <= 0 || b - a < 1e-14)
        return value;
    const double mid = (a + b) / 2;
    return adaptive(f, a, mid, tolerance / 2, depth - 1) + adaptive(f, mid, b, tolerance / 2, depth - 1);
}

// ∫_a^b f with breakpoints refined geometrically toward `peak` (where the
// integrand's scale `width` is smallest; peak may lie outside [a, b]), then
// adaptive GK on each piece.
template <class F>
double integrateNear(const F& f, double a, double b, double peak, double width, double tolerance) {
    std::vector<double> points{a, b};
    if (peak > a && peak < b)
        points.push_back(peak);
    for (double h = width; h < 8 * kPi; h *= 2) {
        if (peak - h > a && peak - h < b)
            points.push_back(peak - h);
        if (peak + h > a && peak + h < b)
            points.push_back(peak + h);
    }
    std::sort(points.begin(), points.end());
    double sum = 0;
    const double pieceTolerance = tolerance / double(points.size());
    for (std::size_t i = 0; i + 1 < points.size(); ++i)
        if (points[i + 1] > points[i])
            sum += adaptive(f, points[i], points[i + 1], pieceTolerance, 40);
    return sum;
}

// ∫_{t0}^{t1} w(√(1−c²) cos τ) dτ by quadrature (t0 ≤ t1, any range).
double edgeArcExact(double g, double c, double t0, double t1) {
    if (!(t1 > t0) || g == 0)
        return 0;
    const double cc = std::min(1.0, c * c);
    const double s = std::sqrt(1 - cc);
    const double ommBase = cc / (1 + s); // 1 − s without cancellation
    auto f = [&](double tau) {
        const double h = std::sin(tau / 2);
        return edgeKernelOmm(g, ommBase + 2 * s * h * h);
    };
    // |w(s cos τ)| peaks at τ ≡ 0 (g > 0) or τ ≡ π (g < 0), over a width of
    // about max(|c|, 1 − |g|).
    const double width = std::max(std::max(std::abs(c), 1 - std::abs(g)) / 8, 1e-7);
    const double centre = g > 0 ? 0.0 : kPi;
    const double tolerance = 1e-15 * (1 + std::abs(g) / ((1 - std::abs(g)) * (1 - std::abs(g))));
    std::vector<double> cuts{t0};
    for (double k = std::ceil((t0 - centre) / kTwoPi); centre + k * kTwoPi < t1; ++k)
        if (centre + k * kTwoPi > t0)
            cuts.push_back(centre + k * kTwoPi);
    cuts.push_back(t1);
    double sum = 0;
    for (std::size_t i = 0; i + 1 < cuts.size(); ++i) {
        const double l = cuts[i], r = cuts[i + 1];
        // The nearest copy of the peak to [l, r].
        const double kl = std::round((l - centre) / kTwoPi), kr = std::round((r - centre) / kTwoPi);
        const double pl = centre + kl * kTwoPi, pr = centre + kr * kTwoPi;
        const double peak = std::abs(pl - l) <= std::abs(pr - r) ? pl : pr;
        sum += integrateNear(f, l, r, peak, width, tolerance);
    }
    return sum;
}

} // namespace

// ---------------------------------------------------------------------------
// Scalar kernels.

double hgPhase(double g, double mu) {
    const double q = 1 + g * g - 2 * g * mu;
    return (1 - g * g) / (4 * kPi * q * std::sqrt(q));
}

float hgPhase(float g, float mu) {
    const float q = 1 + g * g - 2 * g * mu;
    return (1 - g * g) / (4 * std::numbers::pi_v<float> * q * std::sqrt(q));
}

double hgEdgeKernel(double g, double mu) {
    return edgeKernelOmm(g, 1 - mu);
}

double hgEdgePrimitiveExact(double g, double c, double t) {
    checkG(g, "lobe::hgEdgePrimitiveExact");
    if (t < 0)
        return -hgEdgePrimitiveExact(g, c, -t);
    return edgeArcExact(g, c, 0, t);
}

float fastAtan2(float y, float x) {
    // Abramowitz & Stegun 4.4.49: atan z = z(1 + Σ a_2k z^2k) on [0, 1], |ε| ≤ 2e-8.
    const float ax = std::abs(x), ay = std::abs(y);
    const float big = std::max(ax, ay), small = std::min(ax, ay);
    const float z = big > 0 ? small / big : 0.0f;
    const float z2 = z * z;
    float p = 0.0028662257f;
    p = p * z2 - 0.0161657367f;
    p = p * z2 + 0.0429096138f;
    p = p * z2 - 0.0752896400f;
    p = p * z2 + 0.1065626393f;
    p = p * z2 - 0.1420889944f;
    p = p * z2 + 0.1999355085f;
    p = p * z2 - 0.3333314528f;
    float r = z + z * z2 * p;
    // Branch-free octant fix-up (random directions would mispredict branches).
    const float swap = ay > ax ? 1.0f : 0.0f, negative = x < 0 ? 1.0f : 0.0f;
    r += swap * (std::numbers::pi_v<float> / 2 - 2 * r);
    r += negative * (std::numbers::pi_v<float> - 2 * r);
    return std::copysign(r, y);
}

// ---------------------------------------------------------------------------
// Table axes: nodes at the floats whose bit patterns step by 2^shift from the
// offset's, i.e. 2^(23−shift) nodes per binade of value + offset: geometric
// spacing away from 0, uniform below the offset. A lookup reads its cell and
// fraction from the bits; cells never straddle a binade (the offset is
// rounded down to a multiple of 2^shift), so interpolation is linear in value.
namespace {

using Axis = HgEdgeTable::Axis;

Axis makeAxis(double offset, double maxValue, int nodesPerBinadeLog2, std::vector<double>& nodes) {
    Axis a;
    a.shift = 23 - nodesPerBinadeLog2;
    const std::uint32_t mask = (std::uint32_t(1) << a.shift) - 1;
    a.base = std::bit_cast<std::uint32_t>(float(offset)) & ~mask;
    a.offset = std::bit_cast<float>(a.base);
    a.scale = std::ldexp(1.0f, -a.shift);
    nodes.clear();
    for (std::uint32_t j = 0;; ++j) {
        const float y = std::bit_cast<float>(a.base + (j << a.shift));
        const double value = double(y) - double(a.offset);
        nodes.push_back(value);
        if (value >= maxValue)
            break;
    }
    a.count = int(nodes.size());
    return a;
}

inline void locate(const Axis& a, float value, int& cell, float& frac) {
    const float y = (value > 0 ? value : 0.0f) + a.offset;
    const std::uint32_t d = std::bit_cast<std::uint32_t>(y) - a.base;
    cell = int(d >> a.shift);
    frac = float(d & ((std::uint32_t(1) << a.shift) - 1)) * a.scale;
    if (cell >= a.count - 1) {
        cell = a.count - 2;
        frac = 1;
    }
}

// Nodes per binade (log2) of the edge table's |c| and t axes and of the cap
// table's α and u axes (the accuracy each buys: light_integral_test.cpp).
constexpr int kEdgeCBits = 4, kEdgeTBits = 5;
constexpr int kCapABits = 4, kCapUBits = 4;

constexpr std::array<double, 4> kGl4X = {-0.861136311594052575, -0.339981043584856265, 0.339981043584856265,
                                         0.861136311594052575};
constexpr std::array<double, 4> kGl4W = {0.347854845137453857, 0.652145154862546143, 0.652145154862546143,
                                         0.347854845137453857};
constexpr std::array<double, 8> kGl8X = {-0.960289856497536232, -0.796666477413626740, -0.525532409916328986,
                                         -0.183434642495649805, 0.183434642495649805,  0.525532409916328986,
                                         0.796666477413626740,  0.960289856497536232};
constexpr std::array<double, 8> kGl8W = {0.101228536290376259, 0.222381034453374471, 0.313706645877887287,
                                         0.362683783378361983, 0.362683783378361983, 0.313706645877887287,
                                         0.222381034453374471, 0.101228536290376259};

template <std::size_t N, class F>
double gaussLegendre(const std::array<double, N>& x, const std::array<double, N>& w, const F& f, double a,
                     double b) {
    const double half = (b - a) / 2, mid = (a + b) / 2;
    double sum = 0;
    for (std::size_t i = 0; i < N; ++i)
        sum += w[i] * f(mid + half * x[i]);
    return sum * half;
}

// 8-point Gauss–Legendre nodes on the dyadic intervals [π/2^(j+1), π/2^j]
// (outer[j]) and [0, π/2^j] (inner[j]) of ψ, with sin²(ψ/2) and cos ψ
// precomputed: the cap table's quadratures reuse them for every node.
struct DyadicRule {
    static constexpr int kLevels = 48;
    struct Node {
        double h2, cosPsi, weight;
    };
    std::array<std::array<Node, 8>, kLevels> outer{}, inner{};
    DyadicRule() {
        for (int j = 0; j < kLevels; ++j) {
            const double hi = kPi * std::ldexp(1.0, -j);
            fill(outer[std::size_t(j)], hi / 2, hi);
            fill(inner[std::size_t(j)], 0, hi);
        }
    }
    static void fill(std::array<Node, 8>& nodes, double a, double b) {
        const double half = (b - a) / 2, mid = (a + b) / 2;
        for (std::size_t i = 0; i < 8; ++i) {
            const double psi = mid + half * kGl8X[i];
            const double h = std::sin(psi / 2);
            nodes[i] = {h * h, std::cos(psi), kGl8W[i] * half};
        }
    }
};

// The cap integral ∫_cap p_g dω by the edge form on the boundary circle
// ψ ↦ cos α·a + sin α (cos ψ e₁ + sin ψ e₂), v = cos γ·a + sin γ·e₁:
//   μ(ψ) = cos α cos γ + sin α sin γ cos ψ,  v·(ω × ω') = sin α (sin α cos γ − cos α sin γ cos ψ),
//   I = (1 − cos α)/2 + 2 sin α ∫_0^π w(μ(ψ)) (sin α cos γ − cos α sin γ cos ψ) dψ.
// exact: adaptive quadrature; otherwise 8-point Gauss–Legendre on the dyadic
// intervals of ψ down to the scale of the peak at ψ = 0 (the circle's point
// nearest v; g > 0 only).
double capIntegral(double g, double alpha, double gamma, bool exact) {
    const double sa = std::sin(alpha), ca = std::cos(alpha), sg = std::sin(gamma), cg = std::cos(gamma);
    const double sd = std::sin((alpha - gamma) / 2);
    const double ommBase = 2 * sd * sd; // 1 − cos(α − γ)
    const double halfOmega = std::sin(alpha / 2);
    const double isotropic = halfOmega * halfOmega; // (1 − cos α)/2
    if (g == 0)
        return isotropic;
    const double spread = std::sqrt(std::max(sa * sg, 1e-12));
    const double width =
        std::clamp(std::max(std::abs(gamma - alpha), 1 - std::abs(g)) / (8 * spread), 1e-12, kPi / 8);
    double sum = 0;
    if (exact) {
        auto f = [&](double psi) {
            const double h = std::sin(psi / 2);
            return edgeKernelOmm(g, ommBase + 2 * sa * sg * h * h) * (sa * cg - ca * sg * std::cos(psi));
        };
        const double tolerance = 1e-15 * (1 + std::abs(g) / ((1 - std::abs(g)) * (1 - std::abs(g))));
        sum = integrateNear(f, 0, kPi, g > 0 ? 0.0 : kPi, width, tolerance);
    } else {
        static const DyadicRule rule;
        const int levels = std::min(DyadicRule::kLevels - 1, int(std::ceil(std::log2(kPi / width))));
        auto add = [&](const std::array<DyadicRule::Node, 8>& nodes) {
            for (const DyadicRule::Node& n : nodes)
                sum += n.weight * edgeKernelOmm(g, ommBase + 2 * sa * sg * n.h2) *
                       (sa * cg - ca * sg * n.cosPsi);
        };
        for (int j = 0; j < levels; ++j)
            add(rule.outer[std::size_t(j)]);
        add(rule.inner[std::size_t(levels)]);
    }
    return isotropic + 2 * sa * sum;
}

// P̄ = I_cap/Ω; below α = 1e-3·(1 − |g|) the boundary integral loses digits
// (its terms cancel to O(α)), and the small-disc expansion
// P̄ = p + (α²/8)Δp + O(α⁴), Δp = (1 − μ²)p'' − 2μp', is exact to ~1e-12.
double capAverage(double g, double alpha, double gamma, bool exact) {
    const double mu = std::cos(gamma);
    if (alpha < 1e-3 * (1 - std::abs(g))) {
        const double q = 1 + g * g - 2 * g * mu;
        const double p = hgPhase(g, mu);
        const double d1 = 3 * g * p / q, d2 = 15 * g * g * p / (q * q);
        return p + alpha * alpha / 8 * ((1 - mu * mu) * d2 - 2 * mu * d1);
    }
    const double h = std::sin(alpha / 2);
    return capIntegral(g, alpha, gamma, exact) / (4 * kPi * h * h);
}

std::uint64_t cacheKey(double g) {
    return std::bit_cast<std::uint64_t>(g == 0 ? 0.0 : g);
}

// The process-wide table of one kind and g, built on first use, kept for the
// process' lifetime.
template <class Table> const Table& cachedTable(double g, const char* context) {
    checkTableG(g, context);
    static std::mutex mutex;
    static std::map<std::uint64_t, std::unique_ptr<Table>> tables;
    const std::lock_guard<std::mutex> lock(mutex);
    std::unique_ptr<Table>& slot = tables[cacheKey(g)];
    if (!slot)
        slot = std::make_unique<Table>(g);
    return *slot;
}


} // namespace

HgEdgeTable::HgEdgeTable(double g) : mG(g), mSingularity(g == 0 ? 1e300 : std::log(1 / std::abs(g))) {
    checkTableG(g, "lobe::HgEdgeTable");
    const double ag = std::abs(g);
    const double sigma = 1 - ag;
    // Rows in z = tan(δ/2) = |c|/(1 + s), δ = asin|c|: J is smooth in δ (in
    // |c| it has an infinite slope at |c| = 1, where s = √(1 − c²) does).
    mCAxis = makeAxis(sigma / 4, 1.0, kEdgeCBits, mCNodes);
    mTAxis = makeAxis(sigma / 2, kPi, kEdgeTBits, mTNodes);
    const std::size_t nc = mCNodes.size(), nt = mTNodes.size();
    mNodes.assign(2 * nc * nt, 0.0f);
    mAtPi.assign(nc, 0.0f);
    mFarAtZero.assign(nc, 0.0f);
    for (std::size_t i = 0; i < nc; ++i) {
        const double z = mCNodes[i]; // the last node lies beyond 1 (δ > π/2): J continues smoothly
        const double s = (1 - z * z) / (1 + z * z);     // cos δ
        const double ommBase = 2 * z * z / (1 + z * z); // 1 − cos δ
        auto omm = [&](double tau) {
            const double h = std::sin(tau / 2);
            return ommBase + 2 * s * h * h;
        };
        auto near = [&](double tau) { return edgeKernelOmm(ag, omm(tau)); };
        auto far = [&](double tau) { return farKernelOmm(ag, omm(tau)); };
        float* nodes = mNodes.data() + 2 * i * nt;
        auto row = [&](std::size_t j) -> float& { return nodes[2 * j]; };
        auto farRow = [&](std::size_t j) -> float& { return nodes[2 * j + 1]; };
        double sum = 0;
        std::size_t piCell = nt - 2;
        for (std::size_t j = 0; j + 1 < nt; ++j) {
            const double a = mTNodes[j], b = mTNodes[j + 1];
            if (a < kPi && b >= kPi) {
                piCell = j;
                if (ag > 0)
                    mAtPi[i] = float(sum + gaussLegendre(kGl4X, kGl4W, near, a, kPi));
            }
            if (ag > 0)
                sum += gaussLegendre(kGl4X, kGl4W, near, a, b);
            row(j + 1) = float(sum);
        }
        // W(t) = ∫_π^t w_F, accumulated outward from π so that rows near the
        // singular corner (z, t) = (0, 0) lose no digits where they are used.
        const double aPi = mTNodes[piCell], bPi = mTNodes[piCell + 1];
        double w = -gaussLegendre(kGl4X, kGl4W, far, aPi, kPi);
        farRow(piCell) = float(w);
        farRow(piCell + 1) = float(gaussLegendre(kGl4X, kGl4W, far, kPi, bPi));
        for (std::size_t j = piCell; j-- > 0;) {
            w -= gaussLegendre(kGl4X, kGl4W, far, mTNodes[j], mTNodes[j + 1]);
            farRow(j) = float(std::max(w, -1e30));
        }
        mFarAtZero[i] = farRow(0);
    }
}

const HgEdgeTable& HgEdgeTable::get(double g) { return cachedTable<HgEdgeTable>(g, "lobe::HgEdgeTable::get"); }

namespace {
// The edge table's row coordinate z = tan(δ/2) of c = sin δ.
inline float rowCoordinate(float c) {
    const float a = std::abs(c);
    return a / (1 + std::sqrt((1 - a) * (1 + a)));
}
} // namespace

void HgEdgeTable::cell(float c, float t, int& ic, int& it) const {
    float fc, ft;
    locate(mCAxis, rowCoordinate(c), ic, fc);
    locate(mTAxis, t, it, ft);
}

namespace {
// Bilinear interpolation of nodes `step` floats apart (the edge table's J and
// W are interleaved: step 2, the second at +1; the cap table's: step 1).
inline float bilinear(const float* values, std::size_t nt, std::size_t step, int ic, float fc, int it,
                      float ft) {
    const float* r0 = values + (std::size_t(ic) * nt + std::size_t(it)) * step;
    const float* r1 = r0 + nt * step;
    const float a = r0[0] + ft * (r0[step] - r0[0]);
    const float b = r1[0] + ft * (r1[step] - r1[0]);
    return a + fc * (b - a);
}
} // namespace

float HgEdgeTable::primitive(float c, float t) const {
    int ic, it;
    float fc, ft;
    locate(mCAxis, rowCoordinate(c), ic, fc);
    locate(mTAxis, t, it, ft);
    return bilinear(mNodes.data(), mTNodes.size(), 2, ic, fc, it, ft);
}

float HgEdgeTable::primitiveFar(float c, float t) const {
    int ic, it;
    float fc, ft;
    locate(mCAxis, rowCoordinate(c), ic, fc);
    locate(mTAxis, t, it, ft);
    return bilinear(mNodes.data() + 1, mTNodes.size(), 2, ic, fc, it, ft);
}

void HgEdgeTable::primitives(float c, float t, float& near, float& far) const {
    int ic, it;
    float fc, ft;
    locate(mCAxis, rowCoordinate(c), ic, fc);
    locate(mTAxis, t, it, ft);
    near = bilinear(mNodes.data(), mTNodes.size(), 2, ic, fc, it, ft);
    far = bilinear(mNodes.data() + 1, mTNodes.size(), 2, ic, fc, it, ft);
}

float HgEdgeTable::primitiveFarAtZero(float c) const {
    int ic;
    float fc;
    locate(mCAxis, rowCoordinate(c), ic, fc);
    const float a = mFarAtZero[std::size_t(ic)];
    return a + fc * (mFarAtZero[std::size_t(ic) + 1] - a);
}

float HgEdgeTable::primitiveAtPi(float c) const {
    int ic;
    float fc;
    locate(mCAxis, rowCoordinate(c), ic, fc);
    const float a = mAtPi[std::size_t(ic)];
    return a + fc * (mAtPi[std::size_t(ic) + 1] - a);
}

float HgEdgeTable::primitiveExtended(float c, float t) const {
    if (t < 0)
        return -primitive(c, -t);
    if (t > std::numbers::pi_v<float>)
        return 2 * primitiveAtPi(c) - primitive(c, 2 * std::numbers::pi_v<float> - t);
    return primitive(c, t);
}

HgCapTable::HgCapTable(double g) : mG(g), mSingularity(g == 0 ? 1e300 : std::log(1 / std::abs(g))) {
    checkTableG(g, "lobe::HgCapTable");
    const double ag = std::abs(g);
    const double sigma = 1 - ag;
    std::vector<double> pos, neg;
    mAAxis = makeAxis(sigma / 2, kPi / 2, kCapABits, mANodes);
    mUPos = makeAxis(sigma / 4, kPi, kCapUBits, pos);
    mUNeg = makeAxis(sigma / 4, kPi / 2, kCapUBits, neg);
    mUNodes.clear();
    for (std::size_t k = neg.size(); k-- > 1;)
        mUNodes.push_back(-neg[k]);
    mUZero = int(mUNodes.size());
    mUNodes.insert(mUNodes.end(), pos.begin(), pos.end());
    const std::size_t na = mANodes.size(), nu = mUNodes.size();
    mValues.assign(na * nu, 0.0f);
    for (std::size_t i = 0; i < na; ++i) {
        const double alpha = mANodes[i];
        for (std::size_t j = 0; j < nu; ++j) {
            double gamma = std::abs(alpha + mUNodes[j]); // P̄ is even in γ and 2π-periodic
            if (gamma > kPi)
                gamma = 2 * kPi - gamma;
            mValues[i * nu + j] = float(capAverage(ag, alpha, gamma, false));
        }
    }
}

const HgCapTable& HgCapTable::get(double g) { return cachedTable<HgCapTable>(g, "lobe::HgCapTable::get"); }

void HgCapTable::cell(float alpha, float gamma, int& ia, int& iu) const {
    float fa;
    locate(mAAxis, alpha, ia, fa);
    const float u = gamma - alpha;
    int k;
    float fu;
    if (u >= 0) {
        locate(mUPos, u, k, fu);
        iu = mUZero + k;
    } else {
        locate(mUNeg, -u, k, fu);
        iu = mUZero - k - 1;
    }
}

float HgCapTable::average(float alpha, float gamma) const {
    int ia, k;
    float fa, fu;
    locate(mAAxis, alpha, ia, fa);
    const float u = gamma - alpha;
    int iu;
    if (u >= 0) {
        locate(mUPos, u, k, fu);
        iu = mUZero + k;
    } else {
        locate(mUNeg, -u, k, fu);
        iu = mUZero - k - 1;
        fu = 1 - fu;
    }
    const std::size_t nu = mUNodes.size();
    const float* r0 = mValues.data() + std::size_t(ia) * nu + std::size_t(iu);
    const float* r1 = r0 + nu;
    const float a = r0[0] + fu * (r0[1] - r0[0]);
    const float b = r1[0] + fu * (r1[1] - r1[0]);
    return a + fa * (b - a);
}

double hgCapAverageExact(double g, double alpha, double gamma) {
    checkG(g, "lobe::hgCapAverageExact");
    return capAverage(g, alpha, gamma, true);
}

// ---------------------------------------------------------------------------
// Light polygons.

LightPolygon makeLightPolygon(std::span<const Vec3> vertices, bool twoSided, std::string_view context) {
    const std::string where(context);
    const int n = int(vertices.size());
    if (n < 3 || n > kMaxLightVertices)
        throw Error(where + ": light polygon has " + std::to_string(n) + " vertices (3.." +
                    std::to_string(kMaxLightVertices) + " supported)");
    for (const Vec3& p : vertices)
        if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
            throw Error(where + ": light polygon has a non-finite vertex");
    // Newell's area vector: its direction is the front normal of the given order.
    Vec3 areaVector;
    for (int i = 0; i < n; ++i)
        areaVector += cross(vertices[std::size_t(i)], vertices[std::size_t((i + 1) % n)]);
    areaVector *= 0.5;
    const double area = length(areaVector);
    double size = 0;
    for (int i = 0; i < n; ++i)
        size = std::max(size, length(vertices[std::size_t((i + 1) % n)] - vertices[std::size_t(i)]));
    if (!(size > 0) || !(area > 1e-12 * size * size))
        throw Error(where + ": light polygon is degenerate (area " + formatNumber(area) + ")");
    const Vec3 normal = areaVector / area;
    Vec3 mean;
    for (const Vec3& p : vertices)
        mean += p;
    mean = mean / double(n);
    // Planarity, then project onto the plane so the precomputed vectors agree.
    LightPolygon out;
    out.count = n;
    out.twoSided = twoSided;
    out.normal = normal;
    for (int i = 0; i < n; ++i) {
        const Vec3& p = vertices[std::size_t(i)];
        const double off = dot(normal, p - mean);
        if (std::abs(off) > 1e-6 * size)
            throw Error(where + ": light polygon is not planar (vertex " + std::to_string(i) + " is " +
                        formatNumber(off) + " from the plane, polygon size " + formatNumber(size) + ")");
        out.vertices[std::size_t(i)] = p - normal * off;
    }
    out.offset = dot(normal, mean);
    double turning = 0;
    for (int i = 0; i < n; ++i) {
        const Vec3& a = out.vertices[std::size_t(i)];
        const Vec3& b = out.vertices[std::size_t((i + 1) % n)];
        const Vec3& c = out.vertices[std::size_t((i + 2) % n)];
        const Vec3 e0 = b - a, e1 = c - b;
        if (!(length(e0) > 1e-9 * size))
            throw Error(where + ": light polygon repeats vertex " + std::to_string((i + 1) % n));
        const double turn = dot(cross(e0, e1), normal);
        if (turn < -1e-9 * size * size)
            throw Error(where + ": light polygon is not convex (reflex at vertex " +
                        std::to_string((i + 1) % n) + ")");
        turning += std::atan2(turn, dot(e0, e1));
    }
    if (std::abs(turning - kTwoPi) > 1e-6)
        throw Error(where + ": light polygon winds " + formatNumber(turning / kTwoPi) +
                    " times (not simple)");
    Vec3 centroid;
    double fanArea = 0;
    for (int i = 0; i < n; ++i)
        out.edges[std::size_t(i)] = out.vertices[std::size_t((i + 1) % n)] - out.vertices[std::size_t(i)];
    for (int i = 1; i + 1 < n; ++i) {
        const Vec3& p0 = out.vertices[0];
        const Vec3& p1 = out.vertices[std::size_t(i)];
        const Vec3& p2 = out.vertices[std::size_t(i + 1)];
        out.fan[std::size_t(i)] = cross(p1 - p0, p2 - p0);
        const double a = 0.5 * dot(out.fan[std::size_t(i)], normal);
        centroid += (p0 + p1 + p2) * (a / 3);
        fanArea += a;
    }
    out.area = fanArea;
    out.centroid = centroid / fanArea;
    for (int i = 0; i < n; ++i)
        out.boundingRadius =
            std::max(out.boundingRadius, length(out.vertices[std::size_t(i)] - out.centroid));
    return out;
}

LightPolygonF toFloat(const LightPolygon& p) {
    LightPolygonF out;
    out.count = p.count;
    for (std::size_t i = 0; i < p.vertices.size(); ++i) {
        out.vertices[i] = Vec3f(p.vertices[i]);
        out.edges[i] = Vec3f(p.edges[i]);
        out.fan[i] = Vec3f(p.fan[i]);
    }
    out.normal = Vec3f(p.normal);
    out.offset = float(p.offset);
    out.centroid = Vec3f(p.centroid);
    out.boundingRadius = float(p.boundingRadius);
    out.area = float(p.area);
    out.twoSided = p.twoSided;
    return out;
}

// ---------------------------------------------------------------------------
// The per-point kernels, one template for double and float.
namespace {

template <class V> struct ScalarOf;
template <> struct ScalarOf<Vec3> { using type = double; };
template <> struct ScalarOf<Vec3f> { using type = float; };
template <class V> using Scalar = typename ScalarOf<V>::type;

inline double atan2T(double y, double x) {
    return std::atan2(y, x);
}
inline float atan2T(float y, float x) {
    return fastAtan2(y, x);
}

// J(c, t_a + Δ) − J(c, t_a) by quadrature (the reference).
struct ExactArc {
    double g;
    double operator()(double c, double ta, double delta) const { return edgeArcExact(g, c, ta, ta + delta); }
};

// One edge's term c·[J(c, t_b) − J(c, t_a)] of the lobe edge form, from the
// vector q_a toward the arc's start (any length), m = q_a × q_b and
// dab = q_a·q_b, both formed by the caller where they are well conditioned.
template <class V, class Arc>
Scalar<V> edgeTerm(const V& qa, const V& m, Scalar<V> dab, const V& v, const Arc& arc) {
    using T = Scalar<V>;
    const T mm = dot(m, m);
    if (!(mm > 0))
        return 0;
    const T inv = 1 / std::sqrt(mm);
    const T c = std::clamp(dot(m, v) * inv, T(-1), T(1));
    const T delta = atan2T(mm * inv, dab);
    const T ta = atan2T(dot(v, cross(qa, m)) * inv, dot(qa, v));
    return c * arc(c, ta, delta);
}

template <class T> T smoothstep(T e0, T e1, T x) {
    const T t =
        std::clamp((x - e0) * (1 / (e1 - e0)), T(0), T(1)); // the reciprocal is a constant of the band
    return t * t * (3 - 2 * t);
}

// A positive multiple of (cos(t/2), sin(t/2)) from (x, y) = r(cos t, sin t),
// r = |(x, y)|, |t| ≤ π, without cancellation: (r + x, y) ∝ (1 + cos t, sin t)
// where cos t ≥ 0, else ±(y, r − x) ∝ ±(sin t, 1 − cos t) with the sign of sin t.
template <class T> void halfAngleVector(T x, T y, T r, T& ch, T& sh) {
    if (x >= 0) {
        ch = r + x;
        sh = y;
    } else {
        ch = std::abs(y);
        sh = std::copysign(r - x, y);
    }
}

// One edge's term X = c·∫_arc w_H dτ of the lobe edge form from the tables:
// near the peak (the arc within kNearPeak·θ_s of it) from the near table,
// X = c·[J(t_b) − J(t_a)]; elsewhere from the far table and the closed form of
// the identity w_H = 1/(4π(1 − μ)) − w_F:
//   X = sign(c)/(2π)·[ψ(t_b) − ψ(t_a)] − c·[W(t_b) − W(t_a)],
//   ψ(τ) = arg(|c| cos(τ/2), (1 + s) sin(τ/2))  (∫ dτ/(1 − s cos τ) = 2ψ/|c|),
// blended with a smoothstep in between. qa: toward the arc's start (any
// length); m = q_a × q_b, dab = q_a·q_b (formed accurately by the caller);
// muA, muB: the end points' cosines to the peak direction vp.
template <class V>
Scalar<V> tableEdge(const V& qa, const V& m, Scalar<V> dab, Scalar<V> muA, Scalar<V> muB, const V& vp,
                    const HgEdgeTable& table) {
    using T = Scalar<V>;
    const T mm = dot(m, m);
    if (!(mm > 0))
        return 0;
    const T inv = 1 / std::sqrt(mm);
    const T sinD = mm * inv;
    const T c = std::clamp(dot(m, vp) * inv, T(-1), T(1));
    const T ac = std::abs(c);
    const T s = std::sqrt((1 - ac) * (1 + ac));
    const T delta = atan2T(sinD, dab);
    const T ya = dot(vp, cross(qa, m)) * inv, xa = dot(qa, vp);
    const T ta = atan2T(ya, xa);
    const T tb = ta + delta;
    const bool containsNearest = ta < 0 && tb > 0;
    const T muNear = containsNearest ? s : std::max(muA, muB);
    const T d2 = 2 * (1 - muNear); // squared chord from the peak to the arc
    const T d0 = T(kNearPeak * table.singularityDistance());
    const T beta = 1 - smoothstep(d0 * d0, 4 * d0 * d0, d2); // weight of the near form
    const float fc = float(c);
    // Both end points folded into the tables' range [0, π] (t_a ∈ (−π, π],
    // t_b ∈ (−π, 2π)), so that J and W are read at the same cells: J is odd
    // and J(2π − t) = 2J(π) − J(t); W is odd about π.
    const bool beyond = tb > T(kPi);
    const T fa = std::abs(ta), fb = tb < 0 ? -tb : (beyond ? T(2 * kPi) - tb : tb);
    float ja, wa = 0, jb, wb = 0;
    if (beta < 1) {
        table.primitives(fc, float(fa), ja, wa);
        table.primitives(fc, float(fb), jb, wb);
    } else { // the same J, without W
        ja = table.primitive(fc, float(fa));
        jb = table.primitive(fc, float(fb));
    }
    T x = 0;
    if (beta > 0) {
        const T jA = ta < 0 ? -T(ja) : T(ja);
        const T jB = tb < 0 ? -T(jb) : (beyond ? 2 * T(table.primitiveAtPi(fc)) - T(jb) : T(jb));
        x += beta * c * (jB - jA);
    }
    if (beta < 1) {
        // ψ(t_b) − ψ(t_a): half-angle vectors of t_a and t_b = t_a + Δ, left
        // unnormalised (the arg of their product is scale-free).
        T cha, sha, chd, shd;
        halfAngleVector(xa, ya, std::sqrt(xa * xa + ya * ya), cha, sha);
        halfAngleVector(dab, sinD, std::sqrt(dab * dab + mm), chd, shd);
        const T chb = cha * chd - sha * shd, shb = sha * chd + cha * shd;
        const T k = 1 + s;
        const T uax = ac * cha, uay = k * sha, ubx = ac * chb, uby = k * shb;
        const T psi = atan2T(uax * uby - uay * ubx, uax * ubx + uay * uby);
        // W(t_b) − W(t_a), W(t) = ∫_π^t w_F: about the nearest point (t_a < 0 < t_b
        // ≤ π) W(−t_a) + W(t_b) − 2W(0); else, t_a ≥ 0: ±W(f_b) − W(t_a), minus
        // beyond π; t_a < t_b ≤ 0: the arc's mirror image, W(−t_a) − W(−t_b).
        T dw;
        if (containsNearest)
            dw = T(wa) + T(wb) - 2 * T(table.primitiveFarAtZero(fc));
        else if (ta >= 0)
            dw = (beyond ? -T(wb) : T(wb)) - T(wa);
        else
            dw = T(wa) - T(wb);
        x += (1 - beta) * ((c >= 0 ? psi : -psi) * T(1 / kTwoPi) - c * dw);
    }
    return x;
}

// A light polygon as seen from x: the vectors to its vertices, the solid angle
// (Van Oosterom–Strackee over the fan, numerators from the precomputed fan
// vectors) and the solid-angle-weighted centroid direction.
template <class V> struct PolygonView {
    using T = Scalar<V>;
    // Written for the light's vertices before use; not zeroed (per-point use).
    std::array<V, kMaxLightVertices> q;
    std::array<T, kMaxLightVertices> len;
    std::array<V, kMaxLightVertices> unit; // q/|q|
    T sign = 0;  // −1: the stored order is negatively oriented from x (x in front)
    T omega = 0; // > 0
    V centroid{};
    std::array<T, kMaxLightVertices> fan; // the fan triangles' solid angles (index i: triangle 0, i, i+1)
};

template <class V> bool viewFrom(const LightPolygonT<V>& light, const V& x, PolygonView<V>& view) {
    using T = Scalar<V>;
    const T h = dot(light.normal, x) - light.offset;
    if (h > 0)
        view.sign = -1;
    else if (light.twoSided && h < 0)
        view.sign = 1;
    else
        return false;
    const int n = light.count;
    for (int i = 0; i < n; ++i) {
        const V q = light.vertices[std::size_t(i)] - x;
        const T len = std::sqrt(dot(q, q));
        view.q[std::size_t(i)] = q;
        view.len[std::size_t(i)] = len;
        view.unit[std::size_t(i)] = q * (1 / len);
    }
    const V& q0 = view.q[0];
    const T l0 = view.len[0];
    T omega = 0;
    V centroid{};
    for (int i = 1; i + 1 < n; ++i) {
        const V& qi = view.q[std::size_t(i)];
        const V& qj = view.q[std::size_t(i + 1)];
        const T li = view.len[std::size_t(i)], lj = view.len[std::size_t(i + 1)];
        const T num = dot(q0, light.fan[std::size_t(i)]);
        const T den = l0 * li * lj + dot(q0, qi) * lj + dot(q0, qj) * li + dot(qi, qj) * l0;
        const T part = view.sign * 2 * atan2T(num, den);
        view.fan[std::size_t(i)] = part;
        omega += part;
        centroid += (view.unit[0] + view.unit[std::size_t(i)] + view.unit[std::size_t(i + 1)]) * part;
    }
    view.omega = omega;
    view.centroid = centroid;
    return omega > 0;
}

// The hybrid's weights from ρ/R (see the header: R = √(θ²/2 + θ_s²)).
template <class T> LobeRegimeT<T> regimeT(T singularity, T rho, T theta) {
    LobeRegimeT<T> out;
    if (!(singularity < T(1e30))) { // g = 0: p is constant, the 1-point rule is exact
        out.guard = 1;
        return out;
    }
    // The gnomonic Jacobian 1/|u|³ is analytic within |u| < 1 of the tangent
    // point: R never exceeds 1 however smooth p is.
    const T ratio = rho / std::min(T(1), std::sqrt(theta * theta / 2 + singularity * singularity));
    out.table = smoothstep(T(kCubatureRatio[0]), T(kCubatureRatio[1]), ratio);
    out.guard = 1 - smoothstep(T(kGuardRatio[0]), T(kGuardRatio[1]), ratio);
    out.cubature = 1 - out.guard - out.table;
    return out;
}

// Radon's 7-point degree-5 rule on a triangle (barycentric nodes, weights
// summing to 1): Stroud T2:5-1. Its nodes are the centre (1/3, 1/3, 1/3) and,
// for k = 1, 2, the three permutations of (a_k, a_k, b_k), i.e. the points
// a_k·(A + B + C) + (b_k − a_k)·X for X = C, B, A, each of weight w_k.
struct RadonRule {
    double third = 1.0 / 3, centreWeight = 9.0 / 40;
    std::array<double, 2> a{}, d{}, weight{}; // a_k, b_k − a_k, w_k
    constexpr RadonRule() {
        const double r = 3.872983346207416885; // √15
        a = {(6 - r) / 21, (6 + r) / 21};
        d = {(9 + 2 * r) / 21 - a[0], (9 - 2 * r) / 21 - a[1]};
        weight = {(155 - r) / 1200, (155 + r) / 1200};
    }
};
constexpr RadonRule kRadon{};

// ∫ p_g(ω·v) dω over the spherical triangle (A, B, C), unit vectors, of solid
// angle `omega`, by the gnomonic projection onto a plane normal to the
// triangle's centre m = A + B + C (great arcs map to lines, dω ∝ dA/|u|³) and
// Radon's rule there, as the ratio estimator Ω·Σ w p/|u|³ / Σ w/|u|³: the
// triangle's area in the plane cancels (it is ill conditioned in float for
// slivers), Ω comes exact from the fan, and a constant p is integrated exactly.
// The ratio does not change when u is scaled, so the plane is u·m =
// (A·m)(B·m)(C·m), which needs no division. With Q = (1 + g²)|u| − 2g(u·v),
// p_g(û·v)/|u|³ = K/(Q|u|)^{3/2}, K = (1 − g²)/(4π); one division per node gives
// both terms. Evaluated as a batch of 8 nodes (the eighth with weight 0) that
// the compiler vectorises.
template <class V>
Scalar<V> triangleCubature(const V& A, const V& B, const V& C, Scalar<V> omega, const V& v, Scalar<V> g) {
    using T = Scalar<V>;
    const V m = A + B + C;
    const T da = dot(A, m), db = dot(B, m), dc = dot(C, m);
    const V ta = A * (db * dc), tb = B * (da * dc), tc = C * (da * db); // on the plane u·m = da·db·dc
    const V sum3 = ta + tb + tc;
    const std::array<V, 3> corners = {tc, tb, ta};
    alignas(32) T ux[8], uy[8], uz[8], w[8];
    const V centre = sum3 * T(kRadon.third);
    ux[0] = ux[7] = centre.x, uy[0] = uy[7] = centre.y, uz[0] = uz[7] = centre.z;
    w[0] = T(kRadon.centreWeight), w[7] = 0;
    for (std::size_t k = 0; k < 2; ++k) {
        const V base = sum3 * T(kRadon.a[k]);
        for (std::size_t i = 0; i < 3; ++i) {
            const V u = base + corners[i] * T(kRadon.d[k]);
            const std::size_t n = 1 + 3 * k + i;
            ux[n] = u.x, uy[n] = u.y, uz[n] = u.z, w[n] = T(kRadon.weight[k]);
        }
    }
    const T onePlusG2 = 1 + g * g, twoG = 2 * g;
    T sum = 0, jacobian = 0;
    for (std::size_t k = 0; k < 8; ++k) {
        const T l2 = ux[k] * ux[k] + uy[k] * uy[k] + uz[k] * uz[k];
        const T len = std::sqrt(l2);
        const T x = (onePlusG2 * len - twoG * (ux[k] * v.x + uy[k] * v.y + uz[k] * v.z)) * len;
        const T p = x * std::sqrt(x), j = l2 * len; // (Q|u|)^{3/2}, |u|³
        const T inv = w[k] / (p * j);
        sum += inv * j;
        jacobian += inv * p;
    }
    return omega * sum / jacobian * (1 - g * g) * T(kInvFourPi);
}

// Fan solid angle (Van Oosterom–Strackee) and solid-angle-weighted centroid
// (unnormalised) of a positively oriented spherical polygon.
template <class V>
void fanMoments(const V* dirs, int count, Scalar<V>& omega, V& centroid, Scalar<V>* parts) {
    using T = Scalar<V>;
    omega = 0;
    centroid = V{};
    const V& a = dirs[0];
    for (int i = 1; i + 1 < count; ++i) {
        const V& b = dirs[i];
        const V& c = dirs[i + 1];
        const T part = 2 * atan2T(dot(a, cross(b, c)), 1 + dot(a, b) + dot(b, c) + dot(c, a));
        parts[i] = part;
        omega += part;
        centroid += (a + b + c) * part;
    }
}

// The hybrid lobe of a convex spherical polygon given by its unit directions,
// solid angle and unit centroid direction; `tablePart` returns the edge form
// from the table (called only where its weight is non-zero).
template <class V, class TablePart>
LobePartsT<Scalar<V>> hybridParts(const V* dirs, int count, Scalar<V> omega, const Scalar<V>* fanOmega,
                                  const V& centroid, const V& v, const HgEdgeTable& table,
                                  const TablePart& tablePart, bool all) {
    using T = Scalar<V>;
    const T g = T(table.g());
    // Chords from difference vectors: no 1 − cos cancellation for small lights.
    T rho2 = 0;
    for (int i = 0; i < count; ++i) {
        const V d = dirs[i] - centroid;
        rho2 = std::max(rho2, dot(d, d));
    }
    const T rho = std::sqrt(rho2);
    const V toPeak = centroid - v * T(table.viewSign());
    const T theta = std::sqrt(dot(toPeak, toPeak));
    LobePartsT<T> out;
    out.weights = regimeT(T(table.singularityDistance()), rho, theta);
    out.solidAngle = omega;
    if (all || out.weights.guard > 0)
        out.guard = omega * hgPhase(g, std::clamp(dot(centroid, v), T(-1), T(1)));
    if (all || out.weights.cubature > 0)
        for (int i = 1; i + 1 < count; ++i)
            out.cubature += triangleCubature(dirs[0], dirs[i], dirs[i + 1], fanOmega[i], v, g);
    if (all || out.weights.table > 0)
        out.table = tablePart();
    return out;
}

template <class T> T combine(const LobePartsT<T>& p) {
    T integral = 0;
    if (p.weights.guard > 0)
        integral += p.weights.guard * p.guard;
    if (p.weights.cubature > 0)
        integral += p.weights.cubature * p.cubature;
    if (p.weights.table > 0)
        integral += p.weights.table * p.table;
    return integral;
}

template <class V>
LobePartsT<Scalar<V>> polygonPartsT(const LightPolygonT<V>& light, const V& x, const V& v,
                                    const HgEdgeTable& table, bool all) {
    using T = Scalar<V>;
    PolygonView<V> view;
    if (!viewFrom(light, x, view))
        return {};
    const int n = light.count;
    const std::array<V, kMaxLightVertices>& dirs = view.unit;
    const V centroid = view.centroid * (1 / std::sqrt(dot(view.centroid, view.centroid)));
    auto tablePart = [&] {
        // Edges from the world-space edge vectors: m = q_a × q_b stays accurate for short edges.
        const V vp = v * T(table.viewSign());
        std::array<T, kMaxLightVertices> mu;
        for (int i = 0; i < n; ++i)
            mu[std::size_t(i)] = dot(dirs[std::size_t(i)], vp);
        T sum = 0;
        for (int i = 0; i < n; ++i) {
            const V& qa = view.q[std::size_t(i)];
            const V& e = light.edges[std::size_t(i)];
            const int j = i + 1 == n ? 0 : i + 1;
            sum += tableEdge(qa, cross(qa, e), dot(qa, qa) + dot(qa, e), mu[std::size_t(i)],
                             mu[std::size_t(j)], vp, table);
        }
        return view.omega * T(kInvFourPi) + view.sign * sum;
    };
    return hybridParts(dirs.data(), n, view.omega, view.fan.data(), centroid, v, table, tablePart, all);
}

template <class V>
LobeT<Scalar<V>> polygonLobeT(const LightPolygonT<V>& light, const V& x, const V& v,
                              const HgEdgeTable& table) {
    const LobePartsT<Scalar<V>> parts = polygonPartsT(light, x, v, table, false);
    return {combine(parts), parts.solidAngle};
}

template <class V> SphericalPolygonT<V> sphericalPolygonT(const LightPolygonT<V>& light, const V& x) {
    SphericalPolygonT<V> out;
    PolygonView<V> view;
    if (!viewFrom(light, x, view))
        return out;
    const int n = light.count;
    for (int i = 0; i < n; ++i) {
        const int k = view.sign > 0 ? i : n - 1 - i;
        out.dirs[std::size_t(i)] = view.unit[std::size_t(k)];
    }
    out.count = n;
    return out;
}

template <class V> Scalar<V> solidAngleT(const SphericalPolygonT<V>& p) {
    using T = Scalar<V>;
    T omega = 0;
    const V& a = p.dirs[0];
    for (int i = 1; i + 1 < p.count; ++i) {
        const V& b = p.dirs[std::size_t(i)];
        const V& c = p.dirs[std::size_t(i + 1)];
        omega += 2 * atan2T(dot(a, cross(b, c)), 1 + dot(a, b) + dot(b, c) + dot(c, a));
    }
    return omega;
}

template <class V, class Arc>
LobeT<Scalar<V>> sphericalLobeT(const SphericalPolygonT<V>& p, const V& v, const Arc& arc) {
    using T = Scalar<V>;
    if (p.count < 3)
        return {};
    const T omega = solidAngleT(p);
    T sum = 0;
    for (int i = 0; i < p.count; ++i) {
        const V& a = p.dirs[std::size_t(i)];
        const V& b = p.dirs[std::size_t(i + 1 == p.count ? 0 : i + 1)];
        sum += edgeTerm(a, cross(a, b), dot(a, b), v, arc);
    }
    return {omega * T(kInvFourPi) + sum, omega};
}

template <class V>
LobePartsT<Scalar<V>> sphericalPartsT(const SphericalPolygonT<V>& p, const V& v, const HgEdgeTable& table,
                                      bool all) {
    using T = Scalar<V>;
    if (p.count < 3)
        return {};
    T omega;
    V centroid;
    std::array<T, kMaxSphericalVertices> fan;
    fanMoments(p.dirs.data(), p.count, omega, centroid, fan.data());
    if (!(omega > 0))
        return {};
    centroid = centroid / std::sqrt(dot(centroid, centroid));
    auto tablePart = [&] {
        const V vp = v * T(table.viewSign());
        T sum = 0;
        for (int i = 0; i < p.count; ++i) {
            const V& a = p.dirs[std::size_t(i)];
            const V& b = p.dirs[std::size_t(i + 1 == p.count ? 0 : i + 1)];
            sum += tableEdge(a, cross(a, b), dot(a, b), dot(a, vp), dot(b, vp), vp, table);
        }
        return omega * T(kInvFourPi) + sum;
    };
    return hybridParts(p.dirs.data(), p.count, omega, fan.data(), centroid, v, table, tablePart, all);
}

template <class V>
LobeT<Scalar<V>> sphericalHybridT(const SphericalPolygonT<V>& p, const V& v, const HgEdgeTable& table) {
    const LobePartsT<Scalar<V>> parts = sphericalPartsT(p, v, table, false);
    return {combine(parts), parts.solidAngle};
}

template <class V> SphericalPolygonT<V> clipT(const SphericalPolygonT<V>& p, const V& m) {
    using T = Scalar<V>;
    SphericalPolygonT<V> out;
    if (p.count == 0)
        return out;
    int n = 0;
    const V* prev = &p.dirs[std::size_t(p.count - 1)];
    T dPrev = dot(m, *prev);
    for (int i = 0; i < p.count; ++i) {
        const V& cur = p.dirs[std::size_t(i)];
        const T dCur = dot(m, cur);
        if ((dCur >= 0) != (dPrev >= 0) && n < kMaxSphericalVertices) {
            const T t = dPrev / (dPrev - dCur);
            const V q = *prev + (cur - *prev) * t;
            out.dirs[std::size_t(n++)] = q / std::sqrt(dot(q, q));
        }
        if (dCur >= 0 && n < kMaxSphericalVertices)
            out.dirs[std::size_t(n++)] = cur;
        prev = &cur;
        dPrev = dCur;
    }
    out.count = n >= 3 ? n : 0;
    return out;
}

// Lambert: E = ½ Σ Δ_e (n̂_e·n) over the polygon clipped to n·ω ≥ 0.
template <class V> Scalar<V> irradianceT(const SphericalPolygonT<V>& p, const V& n) {
    using T = Scalar<V>;
    bool allAbove = true;
    for (int i = 0; i < p.count; ++i)
        allAbove = allAbove && dot(p.dirs[std::size_t(i)], n) >= 0;
    const SphericalPolygonT<V> clipped = allAbove ? p : clipT(p, n);
    T sum = 0;
    for (int i = 0; i < clipped.count; ++i) {
        const V& a = clipped.dirs[std::size_t(i)];
        const V& b = clipped.dirs[std::size_t(i + 1 == clipped.count ? 0 : i + 1)];
        const V m = cross(a, b);
        const T mm = dot(m, m);
        if (!(mm > 0))
            continue;
        const T inv = 1 / std::sqrt(mm);
        sum += atan2T(mm * inv, dot(a, b)) * dot(m, n) * inv;
    }
    return sum / 2;
}

template <class V>
LobeT<Scalar<V>> sphereLobeT(const V& center, Scalar<V> radius, const V& x, const V& v,
                             const HgCapTable& table) {
    using T = Scalar<V>;
    const V d = center - x;
    const T dd = dot(d, d);
    if (dd <= radius * radius)
        return {1, T(4 * kPi)};
    const T dist = std::sqrt(dd);
    const T sinA = radius / dist;
    const T cosA = std::sqrt((dist - radius) * (dist + radius)) / dist;
    const T omega = T(kTwoPi) * sinA * sinA / (1 + cosA);
    const V a = d / dist;
    const T g = T(table.g());
    const V peak = a * T(table.viewSign());
    const T theta = std::sqrt(std::max(T(0), 2 * (1 - dot(peak, v))));
    // The cap table has no cancellation to fear; only tiny caps take the 1-point rule.
    const LobeRegimeT<T> w = regimeT(T(table.singularityDistance()), sinA, theta);
    const T beta = 1 - w.guard;
    T average = 0;
    if (beta < 1)
        average = (1 - beta) * hgPhase(g, std::clamp(dot(a, v), T(-1), T(1)));
    if (beta > 0) {
        const V ax = cross(a, v);
        T gamma = atan2T(std::sqrt(dot(ax, ax)), dot(a, v));
        if (g < 0)
            gamma = T(kPi) - gamma;
        average += beta * T(table.average(float(atan2T(sinA, cosA)), float(gamma)));
    }
    return {omega * average, omega};
}

} // namespace

LobeRegime lobeRegime(double g, double angularRadius, double angleFromPeak) {
    return regimeT(g == 0 ? 1e300 : std::log(1 / std::abs(g)), angularRadius, angleFromPeak);
}

double solidAngle(const LightPolygon& light, const Vec3& x) {
    PolygonView<Vec3> view;
    return viewFrom(light, x, view) ? view.omega : 0.0;
}
float solidAngle(const LightPolygonF& light, const Vec3f& x) {
    PolygonView<Vec3f> view;
    return viewFrom(light, x, view) ? view.omega : 0.0f;
}

Lobe polygonLobeExact(const LightPolygon& light, const Vec3& x, const Vec3& v, double g) {
    checkG(g, "lobe::polygonLobeExact");
    PolygonView<Vec3> view;
    if (!viewFrom(light, x, view))
        return {};
    const ExactArc arc{g};
    double sum = 0;
    for (int i = 0; i < light.count; ++i) {
        const Vec3& qa = view.q[std::size_t(i)];
        const Vec3& e = light.edges[std::size_t(i)];
        sum += edgeTerm(qa, cross(qa, e), dot(qa, qa) + dot(qa, e), v, arc);
    }
    return {view.omega * kInvFourPi + view.sign * sum, view.omega};
}

LobeParts polygonLobeParts(const LightPolygon& light, const Vec3& x, const Vec3& v,
                           const HgEdgeTable& table) {
    return polygonPartsT(light, x, v, table, true);
}
LobeParts sphericalPolygonLobeParts(const SphericalPolygon& polygon, const Vec3& v,
                                    const HgEdgeTable& table) {
    return sphericalPartsT(polygon, v, table, true);
}

Lobe polygonLobe(const LightPolygon& light, const Vec3& x, const Vec3& v, const HgEdgeTable& table) {
    return polygonLobeT(light, x, v, table);
}
LobeF polygonLobe(const LightPolygonF& light, const Vec3f& x, const Vec3f& v, const HgEdgeTable& table) {
    return polygonLobeT(light, x, v, table);
}

Lobe sphereLobeExact(const Vec3& center, double radius, const Vec3& x, const Vec3& v, double g) {
    checkG(g, "lobe::sphereLobeExact");
    const Vec3 d = center - x;
    const double dd = dot(d, d);
    if (dd <= radius * radius)
        return {1, 4 * kPi};
    const double dist = std::sqrt(dd);
    const double alpha = std::asin(radius / dist);
    const double omega = 4 * kPi * std::sin(alpha / 2) * std::sin(alpha / 2);
    const Vec3 a = d / dist;
    const double gamma = std::atan2(length(cross(a, v)), dot(a, v));
    return {omega * capAverage(g, alpha, gamma, true), omega};
}

Lobe sphereLobe(const Vec3& center, double radius, const Vec3& x, const Vec3& v, const HgCapTable& table) {
    return sphereLobeT(center, radius, x, v, table);
}
LobeF sphereLobe(const Vec3f& center, float radius, const Vec3f& x, const Vec3f& v, const HgCapTable& table) {
    return sphereLobeT(center, radius, x, v, table);
}

double polygonIrradiance(const LightPolygon& light, const Vec3& x, const Vec3& n) {
    return irradianceT(sphericalPolygonT(light, x), n);
}
float polygonIrradiance(const LightPolygonF& light, const Vec3f& x, const Vec3f& n) {
    return irradianceT(sphericalPolygonT(light, x), n);
}

SphericalPolygon sphericalPolygon(const LightPolygon& light, const Vec3& x) {
    return sphericalPolygonT(light, x);
}
SphericalPolygonF sphericalPolygon(const LightPolygonF& light, const Vec3f& x) {
    return sphericalPolygonT(light, x);
}

double solidAngle(const SphericalPolygon& polygon) {
    return solidAngleT(polygon);
}
float solidAngle(const SphericalPolygonF& polygon) {
    return solidAngleT(polygon);
}

Lobe sphericalPolygonLobeExact(const SphericalPolygon& polygon, const Vec3& v, double g) {
    checkG(g, "lobe::sphericalPolygonLobeExact");
    return sphericalLobeT(polygon, v, ExactArc{g});
}
Lobe sphericalPolygonLobe(const SphericalPolygon& polygon, const Vec3& v, const HgEdgeTable& table) {
    return sphericalHybridT(polygon, v, table);
}
LobeF sphericalPolygonLobe(const SphericalPolygonF& polygon, const Vec3f& v, const HgEdgeTable& table) {
    return sphericalHybridT(polygon, v, table);
}

double sphericalPolygonIrradiance(const SphericalPolygon& polygon, const Vec3& n) {
    return irradianceT(polygon, n);
}
float sphericalPolygonIrradiance(const SphericalPolygonF& polygon, const Vec3f& n) {
    return irradianceT(polygon, n);
}

SphericalPolygon clipToHalfSpace(const SphericalPolygon& polygon, const Vec3& m) {
    return clipT(polygon, m);
}
SphericalPolygonF clipToHalfSpace(const SphericalPolygonF& polygon, const Vec3f& m) {
    return clipT(polygon, m);
}

} // namespace haze::lobe
