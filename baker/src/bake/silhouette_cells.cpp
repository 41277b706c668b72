#include "silhouette_cells.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <utility>

#include "haze/format/sh.h"
#include "spherical_polygon.h"

namespace haze::bake {
namespace {

constexpr int kBatch = 256;
constexpr int kMaxDepth = 40;
// Cells wider than this are split without testing arcs: the cap that
// bounds a cell by its corners is valid only for cells much smaller than a
// hemisphere.
constexpr double kLargestTestedCell = M_PI / 4;
// Angular margin added to every cell's bounding cap: covers float rounding
// of the traced rays (origins and directions are float) and of the arcs.
constexpr double kMarginRadians = 1e-5;
// Largest leaf crossed by one arc that is integrated exactly (Gauss in u
// along the arc converges spectrally; larger cells need more points).
constexpr double kLargestExactCell = 0.5;
// Gauss points in u per piece of an exact leaf; one more for its error estimate.
constexpr int kExactPoints = 3;
// The leaf size when the sample point lies on an edge or vertex of the mesh.
constexpr double kEverywhereLeaf = 0.1;

// Insertion sort of at most four values (std::sort on a std::array prefix
// trips GCC 12's -Warray-bounds).
void sortFew(double* v, int count) {
    for (int i = 1; i < count; ++i)
        for (int j = i; j > 0 && v[j] < v[j - 1]; --j)
            std::swap(v[j], v[j - 1]);
}

double uniform01(std::uint32_t& state) {
    state = hash32(state + 0x6d2b79f5u);
    return state * (1.0 / 4294967296.0);
}

// Polynomial helpers for the polar antiderivatives (coefficients in z, low first).
using Polynomial = std::vector<double>;
Polynomial multiply(const Polynomial& a, const Polynomial& b) {
    Polynomial c(a.size() + b.size() - 1, 0.0);
    for (std::size_t i = 0; i < a.size(); ++i)
        for (std::size_t j = 0; j < b.size(); ++j)
            c[i + j] += a[i] * b[j];
    return c;
}
Polynomial derivative(const Polynomial& a) {
    if (a.size() <= 1)
        return {0.0};
    Polynomial d(a.size() - 1);
    for (std::size_t i = 1; i < a.size(); ++i)
        d[i - 1] = a[i] * double(i);
    return d;
}
double evaluate(const Polynomial& p, double z) {
    double v = 0;
    for (std::size_t i = p.size(); i-- > 0;)
        v = v * z + p[i];
    return v;
}

double factorial(int n) {
    double f = 1;
    for (int i = 2; i <= n; ++i)
        f *= i;
    return f;
}

/// The polar factor of every local SH function y_lm (m ≥ 0): for even m,
/// G_lm with G' = P_l^m (a polynomial in z); for odd m, S_lm with P_l^m(cos θ)
/// = sin θ · S_lm(cos θ). P_l^m includes the Condon–Shortley phase.
struct PolarTables {
    std::vector<Polynomial> polynomial; // index l(l+1)/2 + m
    std::vector<double> norm;           // K_lm, times √2 for m > 0
};

const PolarTables& polarTables() {
    static const PolarTables tables = [] {
        PolarTables t;
        std::vector<Polynomial> legendre = {{1.0}, {0.0, 1.0}};
        for (int l = 1; l + 1 < sh::kMaxOrder; ++l) {
            Polynomial next(std::size_t(l) + 2, 0.0);
            for (int k = 0; k <= l; ++k)
                next[std::size_t(k) + 1] += (2 * l + 1) * legendre[std::size_t(l)][std::size_t(k)] / (l + 1);
            for (int k = 0; k < l; ++k)
                next[std::size_t(k)] -= l * legendre[std::size_t(l) - 1][std::size_t(k)] / double(l + 1);
            legendre.push_back(next);
        }
        const Polynomial oneMinusZ2 = {1.0, 0.0, -1.0};
        for (int l = 0; l < sh::kMaxOrder; ++l)
            for (int m = 0; m <= l; ++m) {
                Polynomial r = legendre[std::size_t(l)];
                for (int k = 0; k < m; ++k)
                    r = derivative(r);
                if (m % 2)
                    for (double& c : r)
                        c = -c; // (−1)^m
                Polynomial factor = {1.0};
                for (int k = 0; k < m / 2; ++k)
                    factor = multiply(factor, oneMinusZ2);
                Polynomial p = multiply(factor, r); // P_l^m for even m; S_lm for odd m
                if (m % 2 == 0) {
                    Polynomial g(p.size() + 1, 0.0);
                    for (std::size_t i = 0; i < p.size(); ++i)
                        g[i + 1] = p[i] / double(i + 1);
                    p = g;
                }
                t.polynomial.push_back(p);
                const double k = std::sqrt((2 * l + 1) / (4 * M_PI) * factorial(l - m) / factorial(l + m));
                t.norm.push_back(m == 0 ? k : std::sqrt(2.0) * k);
            }
        return t;
    }();
    return tables;
}

/// 2π / 2^level: a cell's width in φ (no libm call on the hot path).
double phiWidth(int level) {
    static const std::array<double, 64> widths = [] {
        std::array<double, 64> w{};
        for (int l = 0; l < 64; ++l)
            w[std::size_t(l)] = 2 * M_PI * std::ldexp(1.0, -l);
        return w;
    }();
    return widths[std::size_t(std::min(level, 63))];
}

/// φ = 2π·k/2^j for j ≤ kPhiTableLevel, shared by all samples.
constexpr int kPhiTableLevel = 12;
const std::vector<std::pair<double, double>>& phiTable() {
    static const std::vector<std::pair<double, double>> table = [] {
        std::vector<std::pair<double, double>> t((1u << kPhiTableLevel) + 1);
        for (std::size_t k = 0; k < t.size(); ++k) {
            const double phi = 2 * M_PI * double(k) / double(1u << kPhiTableLevel);
            t[k] = {std::cos(phi), std::sin(phi)};
        }
        return t;
    }();
    return table;
}

/// ∫ over u ∈ [u0, u1], φ ∈ [φ0, φ1] (given by cos/sin of both ends and
/// φ1 − φ0) of the local-frame basis y_lm = N_lm P_l^m(cos θ)·trig(mφ), 1 − cos θ
/// = u·span: polar parts from their antiderivatives, azimuthal parts exact.
void cellIntegralCore(int order, double span, double u0, double u1, double c0, double s0, double c1,
                      double s1, double dPhi, double scale, double* out) {
    const PolarTables& tables = polarTables();
    std::array<double, sh::kMaxOrder*(sh::kMaxOrder + 1) / 2> polar{};
    for (int side = 0; side < 2; ++side) {
        const double w = (side == 0 ? u0 : u1) * span;
        const double z = 1 - w, sinTheta = std::sqrt(std::max(0.0, w * (2 - w)));
        const double theta = 2 * std::asin(std::min(1.0, std::sqrt(0.5 * w)));
        // I_n = ∫_0^θ cos^n: I_n = cos^{n−1} sin / n + (n−1)/n · I_{n−2}.
        std::array<double, sh::kMaxOrder + 3> cosIntegral{};
        cosIntegral[0] = theta;
        cosIntegral[1] = sinTheta;
        double power = 1; // cos^{n−1}
        for (int n = 2; n < order + 2; ++n) {
            power *= z;
            cosIntegral[std::size_t(n)] =
                power * sinTheta / n + (n - 1.0) / n * cosIntegral[std::size_t(n) - 2];
        }
        const double sign = side == 0 ? -1.0 : 1.0;
        for (int l = 0; l < order; ++l)
            for (int m = 0; m <= l; ++m) {
                const std::size_t at = std::size_t(l * (l + 1) / 2 + m);
                const Polynomial& p = tables.polynomial[at];
                double f;
                if (m % 2 == 0) {
                    f = -evaluate(p, z); // ∫_0^θ P(cos t) sin t dt = G(1) − G(cos θ); G(1) cancels
                } else {
                    f = 0;
                    for (std::size_t k = 0; k < p.size(); ++k)
                        f += p[k] * (cosIntegral[k] - cosIntegral[k + 2]);
                }
                polar[at] += sign * f;
            }
    }
    double cm0 = 1, sm0 = 0, cm1 = 1, sm1 = 0; // cos/sin of mφ at both ends (Chebyshev recurrences)
    for (int m = 0; m < order; ++m) {
        if (m > 0) {
            const double nc0 = cm0 * c0 - sm0 * s0, ns0 = sm0 * c0 + cm0 * s0;
            const double nc1 = cm1 * c1 - sm1 * s1, ns1 = sm1 * c1 + cm1 * s1;
            cm0 = nc0, sm0 = ns0, cm1 = nc1, sm1 = ns1;
        }
        const double cosPart = m == 0 ? dPhi : (sm1 - sm0) / m;
        const double sinPart = m == 0 ? 0.0 : (cm0 - cm1) / m;
        for (int l = m; l < order; ++l) {
            const std::size_t at = std::size_t(l * (l + 1) / 2 + m);
            const double t = scale * tables.norm[at] * polar[at];
            out[sh::index(l, m)] += t * cosPart;
            if (m > 0)
                out[sh::index(l, -m)] += t * sinPart;
        }
    }
}

/// N_lm·P_l^m(z) for all l < order, 0 ≤ m ≤ l (index l(l+1)/2 + m), sin θ given.
void normalizedLegendre(int order, double z, double sinTheta, double* out) {
    const PolarTables& tables = polarTables();
    double pmm = 1; // P_m^m = (−1)^m (2m−1)!! sin^m θ
    for (int m = 0; m < order; ++m) {
        if (m > 0)
            pmm *= -(2 * m - 1) * sinTheta;
        double previous = 0, current = pmm;
        for (int l = m; l < order; ++l) {
            if (l == m + 1) {
                previous = current;
                current = z * (2 * m + 1) * pmm;
            } else if (l > m + 1) {
                const double next = ((2 * l - 1) * z * current - (l + m - 1) * previous) / (l - m);
                previous = current;
                current = next;
            }
            const std::size_t at = std::size_t(l * (l + 1) / 2 + m);
            out[at] = tables.norm[at] * current;
        }
    }
}

} // namespace

SilhouetteMesh::SilhouetteMesh(const std::vector<Vec3>& p, const std::vector<scene::Triangle>& triangles)
    : positions(p) {
    // Per undirected edge, the opposite vertex of every face that has it.
    std::map<std::pair<std::uint32_t, std::uint32_t>, std::vector<std::uint32_t>> faces;
    for (const scene::Triangle& t : triangles)
        for (int e = 0; e < 3; ++e) {
            const std::uint32_t a = t[std::size_t(e)], b = t[std::size_t((e + 1) % 3)],
                                c = t[std::size_t((e + 2) % 3)];
            if (a == b)
                continue;
            faces[std::minmax(a, b)].push_back(c);
        }
    edges.reserve(faces.size());
    for (const auto& [key, opposite] : faces)
        edges.push_back({key.first, key.second, opposite[0], opposite.size() == 2 ? opposite[1] : kNone});
}

SilhouetteCells::SilhouetteCells(const SilhouetteMesh& mesh, const scene::RayTracer& tracer, int order)
    : mMesh(mesh), mTracer(tracer), mOrder(order), mDirX(kBatch), mDirY(kBatch), mDirZ(kBatch),
      mWeight(kBatch), mBasis(std::size_t(order) * order * kBatch), mOccluded(kBatch) {
    polarTables();
    phiTable();
}

void SilhouetteCells::cellIntegral(int order, double span, double u0, double u1, double phi0, double phi1,
                                   double* out) {
    cellIntegralCore(order, span, u0, u1, std::cos(phi0), std::sin(phi0), std::cos(phi1), std::sin(phi1),
                     phi1 - phi0, 1.0, out);
}

void SilhouetteCells::phiOf(std::uint64_t index, int level, double& cosPhi, double& sinPhi) const {
    if (level <= kPhiTableLevel) {
        const auto& [c, s] = phiTable()[std::size_t(index) << (kPhiTableLevel - level)];
        cosPhi = c, sinPhi = s;
        return;
    }
    const double phi = 2 * M_PI * std::ldexp(double(index), -level);
    cosPhi = std::cos(phi), sinPhi = std::sin(phi);
}

Vec3 SilhouetteCells::localDirection(double u, double phiFraction, const Cell& cell) const {
    const double w = u * mSpan; // 1 − cos θ, kept for the precision of sin θ in narrow cones
    const double sinTheta = std::sqrt(std::max(0.0, w * (2 - w)));
    // φ = φ0 + δ with δ ≤ π/4 (cells are at least eighths): Taylor series of
    // sin δ and cos δ to δ¹³ / δ¹² (error below 1e-11), then the angle sum.
    const double delta = phiFraction * phiWidth(cell.phiLevel), d2 = delta * delta;
    const double sinDelta =
        delta *
        (1 - d2 / 6 * (1 - d2 / 20 * (1 - d2 / 42 * (1 - d2 / 72 * (1 - d2 / 110 * (1 - d2 / 156))))));
    const double cosDelta =
        1 - d2 / 2 * (1 - d2 / 12 * (1 - d2 / 30 * (1 - d2 / 56 * (1 - d2 / 90 * (1 - d2 / 132)))));
    double c0, s0;
    phiOf(cell.phiIndex, cell.phiLevel, c0, s0);
    const double cosPhi = c0 * cosDelta - s0 * sinDelta, sinPhi = s0 * cosDelta + c0 * sinDelta;
    return {sinTheta * cosPhi, sinTheta * sinPhi, 1 - w};
}

SilhouetteCells::Geometry SilhouetteCells::geometry(const Cell& cell, bool withCap) const {
    Geometry g;
    g.w0 = cell.u0 * mSpan, g.w1 = cell.u1 * mSpan;
    g.sin0 = std::sqrt(std::max(0.0, g.w0 * (2 - g.w0))),
    g.sin1 = std::sqrt(std::max(0.0, g.w1 * (2 - g.w1)));
    g.dPhi = phiWidth(cell.phiLevel);
    phiOf(cell.phiIndex, cell.phiLevel, g.c0, g.s0);
    phiOf(cell.phiIndex + 1, cell.phiLevel, g.c1, g.s1);
    // Extents by chords (within 0.1% of the arcs for the cells that become
    // leaves); they steer the splits and the leaf size only.
    g.radial = std::sqrt((g.w1 - g.w0) * (g.w1 - g.w0) + (g.sin1 - g.sin0) * (g.sin1 - g.sin0));
    g.tangential = (g.w0 <= 1 && g.w1 >= 1 ? 1.0 : std::max(g.sin0, g.sin1)) * g.dPhi;
    if (!withCap)
        return g;
    // Bounding cap: centre at the cell's middle, radius its farthest corner
    // (the farthest point of such a cell from its middle is a corner).
    double cm, sm;
    phiOf(2 * cell.phiIndex + 1, cell.phiLevel + 1, cm, sm);
    const double wm = 0.5 * (g.w0 + g.w1);
    const double sinM = std::sqrt(std::max(0.0, wm * (2 - wm)));
    g.centre = {sinM * cm, sinM * sm, 1 - wm};
    g.corners[0] = {g.sin0 * g.c0, g.sin0 * g.s0, 1 - g.w0};
    g.corners[1] = {g.sin0 * g.c1, g.sin0 * g.s1, 1 - g.w0};
    g.corners[2] = {g.sin1 * g.c0, g.sin1 * g.s0, 1 - g.w1};
    g.corners[3] = {g.sin1 * g.c1, g.sin1 * g.s1, 1 - g.w1};
    double cosRadius = 1;
    for (const Vec3& corner : g.corners)
        cosRadius = std::min(cosRadius, dot(g.centre, corner));
    cosRadius = std::clamp(cosRadius, -1.0, 1.0);
    const double sinRadius = std::sqrt(std::max(0.0, 1 - cosRadius * cosRadius));
    g.cosInflated = cosRadius * mCosMargin - sinRadius * mSinMargin;
    g.sinInflated = sinRadius * mCosMargin + cosRadius * mSinMargin;
    return g;
}

bool SilhouetteCells::exactPossible(const Cell& cell, const Geometry& g, const Arc& arc) const {
    // A leaf crossed by one great-circle arc, end points outside it, not at
    // the cone's axis or its antipode (wedge cells), the circle entering and
    // leaving through two different edges and not touching its highest or
    // lowest latitude inside: then each side of the circle is one connected
    // piece of the cell, of one status.
    if (arc.point || cell.u0 <= 0 || (cell.u1 >= 1 && mSpan >= 2 - 1e-12))
        return false;
    if (dot(g.centre, arc.p) >= g.cosInflated || dot(g.centre, arc.q) >= g.cosInflated)
        return false;
    const Vec3& n = arc.normal;
    if (std::abs(n.z) > 1 - 1e-9)
        return false;
    const Vec3 top = normalize(Vec3{-n.z * n.x, -n.z * n.y, 1 - n.z * n.z});
    for (const Vec3& t : {top, -top}) {
        const double w = 1 - t.z;
        const bool inU = w >= g.w0 - 1e-9 && w <= g.w1 + 1e-9;
        const bool inPhi = t.y * g.c0 - t.x * g.s0 >= -1e-12 && t.x * g.s1 - t.y * g.c1 >= -1e-12;
        if (inU && inPhi)
            return false;
    }
    double v[4];
    for (int i = 0; i < 4; ++i) {
        v[i] = dot(n, g.corners[i]);
        if (std::abs(v[i]) < 1e-12)
            return false;
    }
    int crossings = (v[0] > 0) != (v[2] > 0);
    crossings += (v[1] > 0) != (v[3] > 0);
    const double amplitude = std::sqrt(n.x * n.x + n.y * n.y);
    for (int edge = 0; edge < 2; ++edge) {
        const double va = v[2 * edge], vb = v[2 * edge + 1];
        const double sinTheta = edge == 0 ? g.sin0 : g.sin1, cosTheta = 1 - (edge == 0 ? g.w0 : g.w1);
        const double d0 = -n.x * g.s0 + n.y * g.c0, d1 = -n.x * g.s1 + n.y * g.c1; // g'(φ) / sin θ
        int roots;
        if (d0 * d1 < 0 && sinTheta > 0) {
            const double extreme = (d0 > 0 ? 1 : -1) * amplitude * sinTheta + n.z * cosTheta;
            roots = ((va > 0) != (extreme > 0)) + ((extreme > 0) != (vb > 0));
        } else {
            roots = (va > 0) != (vb > 0);
        }
        if (roots > 1)
            return false;
        crossings += roots;
    }
    return crossings == 2;
}

bool SilhouetteCells::visit(const Cell& cell, std::size_t arcsBegin, std::size_t arcsEnd, int depth) {
    ++mCellsVisited;
    if (!mEverywhere && arcsBegin == arcsEnd) {
        mUniform.push_back(cell);
        return true;
    }
    const Geometry g = geometry(cell, true);
    const double extent = std::max(g.radial, g.tangential);
    std::size_t begin = arcsBegin, end = arcsEnd;
    if (!mEverywhere && extent <= kLargestTestedCell) {
        const double cos0 = 1 - g.w0, cos1 = 1 - g.w1;
        begin = mArcStack.size();
        for (std::size_t a = arcsBegin; a < arcsEnd; ++a) {
            const Arc& arc = mArcs[mArcStack[a]];
            // Farther from the arc's great circle than the cap's radius: from
            // every point of the arc too (one dot product rejects most arcs).
            if (!arc.point && std::abs(dot(g.centre, arc.normal)) > g.sinInflated)
                continue;
            const bool nearEnd =
                dot(g.centre, arc.p) >= g.cosInflated || dot(g.centre, arc.q) >= g.cosInflated;
            bool near = nearEnd;
            if (!near && !arc.point)
                near = dot(g.centre, arc.pastP) >= 0 && dot(g.centre, arc.beforeQ) >= 0;
            if (near && !nearEnd && !arc.point) {
                // The arc's great circle must cross the cell itself: n·ω takes
                // both signs on it. Its extremes over the cell are at corners
                // or at stationary points on the edges (inside, only ±n are
                // stationary, and they are far from a cell this small).
                const Vec3& n = arc.normal;
                double lo = 1e300, hi = -1e300;
                auto take = [&](double v) { lo = std::min(lo, v), hi = std::max(hi, v); };
                for (const Vec3& corner : g.corners)
                    take(dot(n, corner));
                // Latitude edges: sin θ (n_x cos φ + n_y sin φ) + n_z cos θ.
                const double d0 = -n.x * g.s0 + n.y * g.c0,
                             d1 = -n.x * g.s1 + n.y * g.c1; // its φ-derivative / sin θ
                if (d0 * d1 < 0) {
                    const double amplitude = std::sqrt(n.x * n.x + n.y * n.y) * (d0 > 0 ? 1 : -1);
                    take(amplitude * g.sin0 + n.z * cos0);
                    take(amplitude * g.sin1 + n.z * cos1);
                }
                // Meridian edges: c sin θ + n_z cos θ, c = n_x cos φ + n_y sin φ.
                for (int side = 0; side < 2; ++side) {
                    const double c = side == 0 ? n.x * g.c0 + n.y * g.s0 : n.x * g.c1 + n.y * g.s1;
                    const double f0 = c * cos0 - n.z * g.sin0,
                                 f1 = c * cos1 - n.z * g.sin1; // θ-derivative at both ends
                    if (f0 * f1 < 0)
                        take((f0 > 0 ? 1 : -1) * std::sqrt(c * c + n.z * n.z));
                }
                near = lo <= mSinMargin && hi >= -mSinMargin;
            }
            if (near)
                mArcStack.push_back(mArcStack[a]);
        }
        end = mArcStack.size();
        if (begin == end) {
            mArcStack.resize(begin);
            mUniform.push_back(cell);
            return true;
        }
        if (end - begin == 1 && extent <= kLargestExactCell &&
            exactPossible(cell, g, mArcs[mArcStack[begin]])) {
            // A status ray on each side of the arc: from the corner farthest
            // from its circle on that side, a quarter of the way to the
            // cell's middle (in (u, φ), so inside the cell). A side whose
            // point is not clear of the circle (a sliver) splits the cell on.
            const Vec3& normal = mArcs[mArcStack[begin]].normal;
            int most = 0, least = 0;
            double values[4];
            for (int c = 0; c < 4; ++c) {
                values[c] = dot(normal, g.corners[c]);
                if (values[c] > values[most])
                    most = c;
                if (values[c] < values[least])
                    least = c;
            }
            auto inward = [&](int corner) {
                const double u = (corner < 2 ? cell.u0 : cell.u1) * 0.75 + 0.25 * 0.5 * (cell.u0 + cell.u1);
                const double phi = (corner % 2 == 0 ? 0.0 : 1.0) * 0.75 + 0.25 * 0.5;
                return localDirection(u, phi, cell);
            };
            const Vec3 positive = inward(most), negative = inward(least);
            const double best = dot(normal, positive), worst = dot(normal, negative);
            if (best > 4 * kMarginRadians && worst < -4 * kMarginRadians) {
                mExact.push_back({cell, mArcStack[begin]});
                mSides.push_back(positive);
                mSides.push_back(negative);
                mArcStack.resize(begin);
                return false;
            }
        }
    }
    if (extent <= mLeafSize || depth >= kMaxDepth) {
        const Leaf leaf{cell, begin < end ? mArcStack[begin] : kNoArc};
        if (begin != arcsBegin)
            mArcStack.resize(begin);
        mLeaves.push_back(leaf);
        return false;
    }
    Cell first = cell, second = cell;
    // φ indices stay exact in 64 bits up to level 60 (far below any leaf).
    if (g.radial >= g.tangential || cell.phiLevel >= 60) {
        const double middle = 0.5 * (cell.u0 + cell.u1);
        first.u1 = middle;
        second.u0 = middle;
    } else {
        first.phiLevel = second.phiLevel = cell.phiLevel + 1;
        first.phiIndex = 2 * cell.phiIndex;
        second.phiIndex = 2 * cell.phiIndex + 1;
    }
    const bool firstUniform = visit(first, begin, end, depth + 1);
    const bool secondUniform = visit(second, begin, end, depth + 1);
    if (begin != arcsBegin)
        mArcStack.resize(begin);
    if (firstUniform && secondUniform) {
        // Two adjacent cells free of silhouette arcs: their union is too, so
        // one ray and one integral serve both.
        mUniform.pop_back();
        mUniform.pop_back();
        mUniform.push_back(cell);
        return true;
    }
    return false;
}

void SilhouetteCells::addCellIntegral(const Cell& cell, double scale, double* local) const {
    double c0, s0, c1, s1;
    phiOf(cell.phiIndex, cell.phiLevel, c0, s0);
    phiOf(cell.phiIndex + 1, cell.phiLevel, c1, s1);
    cellIntegralCore(mOrder, mSpan, cell.u0, cell.u1, c0, s0, c1, s1, phiWidth(cell.phiLevel), scale, local);
}

void SilhouetteCells::sideIntegral(const Cell& cell, const Vec3& n, int points, double* out) const {
    const Geometry g = geometry(cell, false);
    // Pieces in u: split where the circle meets a meridian edge (there the
    // crossing leaves or enters the cell and the integrand has a kink).
    std::array<double, 4> splits = {cell.u0, cell.u1, cell.u1, cell.u1};
    int splitCount = 2;
    for (int side = 0; side < 2; ++side) {
        const double c = side == 0 ? n.x * g.c0 + n.y * g.s0 : n.x * g.c1 + n.y * g.s1;
        const double r = std::sqrt(c * c + n.z * n.z);
        if (!(r > 0))
            continue;
        // c sin θ + n_z cos θ = 0 with sin θ ≥ 0.
        double cosTheta = c / r;
        if (-n.z / r < 0)
            cosTheta = -cosTheta;
        const double u = (1 - cosTheta) / mSpan;
        if (u > cell.u0 && u < cell.u1)
            splits[std::size_t(splitCount++)] = u;
    }
    sortFew(splits.data(), splitCount);
    const double amplitude = std::sqrt(n.x * n.x + n.y * n.y);
    const double cosBeta = amplitude > 0 ? n.x / amplitude : 1, sinBeta = amplitude > 0 ? n.y / amplitude : 0;
    const double phi0 = phiWidth(cell.phiLevel) * double(cell.phiIndex);
    const double beta = std::atan2(n.y, n.x);
    const GaussRule01& rule = gaussRule01(points);
    std::array<double, sh::kMaxOrder*(sh::kMaxOrder + 1) / 2> legendre;
    for (int piece = 0; piece + 1 < splitCount; ++piece) {
        const double a = splits[std::size_t(piece)], b = splits[std::size_t(piece) + 1];
        if (!(b > a))
            continue;
        for (int q = 0; q < points; ++q) {
            const double u = a + (b - a) * rule.nodes[std::size_t(q)];
            const double weight = (b - a) * rule.weights[std::size_t(q)] * mSpan; // dω = span du dφ
            const double w = u * mSpan, z = 1 - w, sinTheta = std::sqrt(std::max(0.0, w * (2 - w)));
            // The line's cuts by the circle, A sin θ cos(φ − β) = −n_z cos θ,
            // at φ = β ± α: their offsets from φ0 and their cos/sin (angle
            // sums); the line's ends are the offsets 0 and Δφ.
            std::array<double, 4> offset = {0, g.dPhi, 0, 0}, cutCos = {g.c0, g.c1, 0, 0},
                                  cutSin = {g.s0, g.s1, 0, 0};
            int cutCount = 2;
            const double kappa = amplitude * sinTheta > 0 ? -n.z * z / (amplitude * sinTheta) : 2.0;
            if (std::abs(kappa) < 1) {
                const double alpha = std::acos(kappa), sinAlpha = std::sqrt(1 - kappa * kappa);
                for (const double sign : {1.0, -1.0}) {
                    double o = std::fmod(beta + sign * alpha - phi0, 2 * M_PI);
                    if (o < 0)
                        o += 2 * M_PI;
                    if (!(o > 0 && o < g.dPhi))
                        continue;
                    offset[std::size_t(cutCount)] = o;
                    cutCos[std::size_t(cutCount)] = cosBeta * kappa - sign * sinBeta * sinAlpha;
                    cutSin[std::size_t(cutCount)] = sinBeta * kappa + sign * cosBeta * sinAlpha;
                    ++cutCount;
                }
            }
            // Points in φ order: start, the cuts, end.
            std::array<int, 4> sequence = {0, 2, 3, 1};
            if (cutCount == 4 && offset[3] < offset[2])
                std::swap(sequence[1], sequence[2]);
            if (cutCount == 3)
                sequence[2] = 1;
            if (cutCount == 2)
                sequence[1] = 1;
            const int ends = cutCount;
            normalizedLegendre(mOrder, z, sinTheta, legendre.data());
            // The sign of n·ω at φ0, then alternating at each (transversal) cut.
            bool positive = sinTheta * (n.x * g.c0 + n.y * g.s0) + n.z * z > 0;
            for (int k = 0; k + 1 < ends; ++k, positive = !positive) {
                if (!positive)
                    continue;
                const std::size_t ia = std::size_t(sequence[std::size_t(k)]),
                                  ib = std::size_t(sequence[std::size_t(k) + 1]);
                const double ca = cutCos[ia], sa = cutSin[ia], cb = cutCos[ib], sb = cutSin[ib];
                const double length = offset[ib] - offset[ia];
                double cma = 1, sma = 0, cmb = 1, smb = 0;
                for (int m = 0; m < mOrder; ++m) {
                    if (m > 0) {
                        const double nca = cma * ca - sma * sa, nsa = sma * ca + cma * sa;
                        const double ncb = cmb * cb - smb * sb, nsb = smb * cb + cmb * sb;
                        cma = nca, sma = nsa, cmb = ncb, smb = nsb;
                    }
                    const double cosPart = m == 0 ? length : (smb - sma) / m;
                    const double sinPart = m == 0 ? 0.0 : (cma - cmb) / m;
                    for (int l = m; l < mOrder; ++l) {
                        const double t = weight * legendre[std::size_t(l * (l + 1) / 2 + m)];
                        out[sh::index(l, m)] += t * cosPart;
                        if (m > 0)
                            out[sh::index(l, -m)] += t * sinPart;
                    }
                }
            }
        }
    }
}

void SilhouetteCells::traceBatch(double* worldSum) {
    if (mBatch == 0)
        return;
    const float origin[3] = {float(mPoint.x), float(mPoint.y), float(mPoint.z)};
    mTracer.occluded(origin, std::size_t(mBatch), mDirX.data(), mDirY.data(), mDirZ.data(), 1e30f,
                     mOccluded.data());
    int hits = 0;
    for (int b = 0; b < mBatch; ++b) { // branchless compaction
        mDirX[std::size_t(hits)] = mDirX[std::size_t(b)], mDirY[std::size_t(hits)] = mDirY[std::size_t(b)];
        mDirZ[std::size_t(hits)] = mDirZ[std::size_t(b)],
        mWeight[std::size_t(hits)] = mWeight[std::size_t(b)];
        hits += mOccluded[std::size_t(b)];
    }
    mBatch = 0;
    if (hits == 0)
        return;
    sh::evaluateBasisBatch(mOrder, std::size_t(hits), mDirX.data(), mDirY.data(), mDirZ.data(), mBasis.data(),
                           kBatch);
    constexpr int kLanes = 8;
    const int n = mOrder * mOrder, full = hits / kLanes * kLanes;
    const float* __restrict weight = mWeight.data();
    for (int i = 0; i < n; ++i) {
        const float* __restrict y = mBasis.data() + std::size_t(i) * kBatch;
        float lane[kLanes] = {};
        for (int b = 0; b < full; b += kLanes)
            for (int l = 0; l < kLanes; ++l)
                lane[l] += weight[b + l] * y[b + l];
        double sum = 0;
        for (int l = 0; l < kLanes; ++l)
            sum += lane[l];
        for (int b = full; b < hits; ++b)
            sum += double(weight[b]) * y[b];
        worldSum[i] += sum;
    }
}

void SilhouetteCells::project(const Vec3& point, const Cone& cone, const Frame& frame, double leafSize,
                              int raysPerLeaf, std::uint32_t seed, double* mean, double* delta,
                              double& systematicSquared, CellCounters& counters) {
    const int n = mOrder * mOrder;
    mPoint = point;
    mSpan = 1 - cone.cosHalfAngle;
    mLeafSize = leafSize;
    mCosMargin = std::cos(kMarginRadians);
    mSinMargin = std::sin(kMarginRadians);
    mEverywhere = false;
    mArcs.clear();
    mArcStack.clear();
    mUniform.clear();
    mLeaves.clear();
    mExact.clear();
    mSides.clear();
    mCellsVisited = 0;

    // Silhouette arcs in the cone's frame.
    auto toLocal = [&](const Vec3& v) {
        return Vec3{dot(v, frame.tangent), dot(v, frame.bitangent), dot(v, frame.axis)};
    };
    for (const SilhouetteMesh::Edge& e : mMesh.edges) {
        const Vec3 p = mMesh.positions[e.p] - point, q = mMesh.positions[e.q] - point;
        if (e.g != SilhouetteMesh::kNone) {
            const Vec3 m = cross(p, q);
            const Vec3 f = mMesh.positions[e.f] - point, g = mMesh.positions[e.g] - point;
            const double sf = dot(m, f), sg = dot(m, g);
            // Faces on opposite sides of the plane through x and the edge
            // cover both sides of its arc: not a silhouette edge.
            if (sf * sg < -1e-9 * dot(m, m) * length(f) * length(g))
                continue;
        }
        const double lp = length(p), lq = length(q);
        if (!(lp > 0) || !(lq > 0)) {
            mEverywhere = true; // the point is on the mesh: every cell may straddle
            continue;
        }
        Arc arc;
        arc.p = toLocal(p / lp);
        arc.q = toLocal(q / lq);
        const Vec3 normal = cross(arc.p, arc.q);
        const double sine = length(normal);
        if (sine < 1e-12) {
            if (dot(arc.p, arc.q) < 0)
                mEverywhere = true; // the point is on the edge
            arc.point = true;
        } else {
            arc.normal = normal / sine;
            arc.pastP = cross(arc.normal, arc.p);
            arc.beforeQ = cross(arc.q, arc.normal);
        }
        mArcStack.push_back(std::uint32_t(mArcs.size()));
        mArcs.push_back(arc);
    }
    counters.edges += std::int64_t(mMesh.edges.size());
    // A point on the mesh itself (every cell may straddle) is sampled at a
    // coarser leaf size: random leaves over the whole cone, still unbiased.
    if (mEverywhere) mLeafSize = std::max(mLeafSize, kEverywhereLeaf);

    // Base cells: the cone's eight azimuth sectors (φ is halved from there).
    const std::size_t rootArcs = mArcStack.size();
    for (std::uint32_t k = 0; k < 8; ++k)
        visit(Cell{0.0, 1.0, k, 3}, 0, rootArcs, 0);
    counters.cells += mCellsVisited;

    std::array<double, sh::kMaxOrder * sh::kMaxOrder> local{}, systematic{}, replicate[2]{};
    std::uint32_t state = hash32(seed ^ 0x51ed270bu);
    const float origin[3] = {float(point.x), float(point.y), float(point.z)};
    // Status rays, batched: `statusCount` directions in mDir*, results in mOccluded.
    int statusCount = 0;
    auto statusDirection = [&](const Vec3& d) {
        const Vec3 world = frame.toWorld(d.x, d.y, d.z);
        mDirX[std::size_t(statusCount)] = float(world.x), mDirY[std::size_t(statusCount)] = float(world.y),
        mDirZ[std::size_t(statusCount)] = float(world.z);
        ++statusCount;
    };
    auto traceStatus = [&] {
        mTracer.occluded(origin, std::size_t(statusCount), mDirX.data(), mDirY.data(), mDirZ.data(), 1e30f,
                         mOccluded.data());
        counters.rays += statusCount;
    };

    // Uniform cells: one status ray each, at a jittered point in the cell's middle half.
    for (std::size_t first = 0; first < mUniform.size(); first += kBatch) {
        const std::size_t count = std::min<std::size_t>(kBatch, mUniform.size() - first);
        statusCount = 0;
        for (std::size_t c = first; c < first + count; ++c) {
            const Cell& cell = mUniform[c];
            const double u = cell.u0 + (cell.u1 - cell.u0) * (0.25 + 0.5 * uniform01(state));
            statusDirection(localDirection(u, 0.25 + 0.5 * uniform01(state), cell));
        }
        traceStatus();
        for (std::size_t b = 0; b < count; ++b)
            if (mOccluded[b])
                addCellIntegral(mUniform[first + b], 1.0, local.data());
    }

    // Exact leaves: their two side rays.
    const std::vector<Vec3>& sides = mSides;
    std::vector<std::uint8_t> status(sides.size());
    for (std::size_t first = 0; first < sides.size(); first += kBatch) {
        const std::size_t count = std::min<std::size_t>(kBatch, sides.size() - first);
        statusCount = 0;
        for (std::size_t b = 0; b < count; ++b)
            statusDirection(sides[first + b]);
        traceStatus();
        std::copy_n(mOccluded.data(), count, status.data() + first);
    }
    std::array<double, sh::kMaxOrder * sh::kMaxOrder> side{}, check{};
    for (std::size_t e = 0; e < mExact.size(); ++e) {
        const bool positiveOccluded = status[2 * e] != 0, negativeOccluded = status[2 * e + 1] != 0;
        if (positiveOccluded == negativeOccluded) {
            if (positiveOccluded)
                addCellIntegral(mExact[e].cell, 1.0, local.data());
            continue;
        }
        // The positive side by Gauss in u (kExactPoints per piece; one more for
        // the error estimate), the negative side as the cell minus it.
        const Vec3& normal = mArcs[mExact[e].arc].normal;
        std::fill_n(side.begin(), n, 0.0);
        std::fill_n(check.begin(), n, 0.0);
        sideIntegral(mExact[e].cell, normal, kExactPoints, side.data());
        sideIntegral(mExact[e].cell, normal, kExactPoints + 1, check.data());
        const double sign = positiveOccluded ? 1.0 : -1.0;
        if (negativeOccluded)
            addCellIntegral(mExact[e].cell, 1.0, local.data());
        for (int i = 0; i < n; ++i) {
            local[std::size_t(i)] += sign * side[std::size_t(i)];
            systematic[std::size_t(i)] += sign * (side[std::size_t(i)] - check[std::size_t(i)]);
        }
    }
    counters.exactCells += std::int64_t(mExact.size());

    // Random leaves: raysPerLeaf jittered strata, slabs parallel to the arc
    // that crosses the leaf (a straight boundary then crosses one slab:
    // variance ∝ 1/k² instead of 1/k for slabs across it), two replicates.
    std::vector<std::uint8_t>& alongU = mAlongU;
    alongU.resize(mLeaves.size());
    for (std::size_t l = 0; l < mLeaves.size(); ++l) {
        const Cell& cell = mLeaves[l].cell;
        const Geometry g = geometry(cell, false);
        const double wm = 0.5 * (g.w0 + g.w1), sinM = std::sqrt(std::max(0.0, wm * (2 - wm)));
        if (mLeaves[l].arc != kNoArc && !mArcs[mLeaves[l].arc].point) {
            // The arc's direction at the leaf against the leaf's radial (θ)
            // and tangential (φ) directions.
            const Vec3 centre = localDirection(0.5 * (cell.u0 + cell.u1), 0.5, cell);
            const Vec3 along = cross(mArcs[mLeaves[l].arc].normal, centre);
            const double cosPhi = sinM > 0 ? centre.x / sinM : 1, sinPhi = sinM > 0 ? centre.y / sinM : 0;
            const Vec3 radialDirection{(1 - wm) * cosPhi, (1 - wm) * sinPhi, -sinM};
            const Vec3 tangentialDirection{-sinPhi, cosPhi, 0};
            alongU[l] = std::abs(dot(along, tangentialDirection)) >= std::abs(dot(along, radialDirection));
        } else {
            alongU[l] = g.radial >= g.tangential;
        }
    }
    const std::size_t rays = mLeaves.size() * std::size_t(raysPerLeaf);
    mRayU0.resize(rays), mRayDu.resize(rays), mRayCos0.resize(rays), mRaySin0.resize(rays),
        mRayDphi.resize(rays);
    mRayWeight.resize(rays), mRayAlong.resize(rays), mRayStratum.resize(rays);
    for (std::size_t l = 0; l < mLeaves.size(); ++l) {
        const Cell& cell = mLeaves[l].cell;
        const double dPhi = phiWidth(cell.phiLevel);
        double c0, s0;
        phiOf(cell.phiIndex, cell.phiLevel, c0, s0);
        const float weight = float(mSpan * (cell.u1 - cell.u0) * dPhi / raysPerLeaf);
        for (int k = 0; k < raysPerLeaf; ++k) {
            const std::size_t r = l * std::size_t(raysPerLeaf) + std::size_t(k);
            mRayU0[r] = float(cell.u0), mRayDu[r] = float(cell.u1 - cell.u0);
            mRayCos0[r] = float(c0), mRaySin0[r] = float(s0), mRayDphi[r] = float(dPhi);
            mRayWeight[r] = weight, mRayAlong[r] = alongU[l] ? 1.f : 0.f, mRayStratum[r] = float(k);
        }
    }
    const float span = float(mSpan), inverseK = 1.0f / float(raysPerLeaf);
    const float tx = float(frame.tangent.x), ty = float(frame.tangent.y), tz = float(frame.tangent.z);
    const float bx = float(frame.bitangent.x), by = float(frame.bitangent.y), bz = float(frame.bitangent.z);
    const float ax = float(frame.axis.x), ay = float(frame.axis.y), az = float(frame.axis.z);
    for (int r = 0; r < 2; ++r) {
        const std::uint32_t replicateSeed = hash32(seed + 0x68e31da4u * std::uint32_t(r + 1));
        for (std::size_t first = 0; first < rays; first += kBatch) {
            const int count = int(std::min<std::size_t>(kBatch, rays - first));
            const float* __restrict u0 = mRayU0.data() + first;
            const float* __restrict du = mRayDu.data() + first;
            const float* __restrict cos0 = mRayCos0.data() + first;
            const float* __restrict sin0 = mRaySin0.data() + first;
            const float* __restrict dphi = mRayDphi.data() + first;
            const float* __restrict along = mRayAlong.data() + first;
            const float* __restrict stratum = mRayStratum.data() + first;
            float* __restrict dx = mDirX.data();
            float* __restrict dy = mDirY.data();
            float* __restrict dz = mDirZ.data();
            for (int b = 0; b < count; ++b) {
                // Two counter-based uniforms per ray (lowbias32 of the ray's index).
                std::uint32_t h1 = replicateSeed + 2u * std::uint32_t(first + std::size_t(b)) * 0x9e3779b9u;
                std::uint32_t h2 = h1 + 0x9e3779b9u;
                h1 ^= h1 >> 16, h1 *= 0x7feb352dU, h1 ^= h1 >> 15, h1 *= 0x846ca68bU, h1 ^= h1 >> 16;
                h2 ^= h2 >> 16, h2 *= 0x7feb352dU, h2 ^= h2 >> 15, h2 *= 0x846ca68bU, h2 ^= h2 >> 16;
                const float xa = float(h1 >> 8) * (1.0f / 16777216.0f),
                            xb = float(h2 >> 8) * (1.0f / 16777216.0f);
                const float a = along[b] > 0 ? (stratum[b] + xa) * inverseK : xa;
                const float c = along[b] > 0 ? xb : (stratum[b] + xb) * inverseK;
                const float w = (u0[b] + du[b] * a) * span;
                const float sinTheta = std::sqrt(std::max(0.0f, w * (2 - w)));
                // δ ≤ π/4: sin and cos by their Taylor series to δ⁹ / δ⁸ (float accuracy).
                const float delta = c * dphi[b], d2 = delta * delta;
                const float sd =
                    delta *
                    (1 - d2 * (1.0f / 6) *
                             (1 - d2 * (1.0f / 20) * (1 - d2 * (1.0f / 42) * (1 - d2 * (1.0f / 72)))));
                const float cd =
                    1 - d2 * 0.5f * (1 - d2 * (1.0f / 12) * (1 - d2 * (1.0f / 30) * (1 - d2 * (1.0f / 56))));
                const float x = sinTheta * (cos0[b] * cd - sin0[b] * sd),
                            y = sinTheta * (sin0[b] * cd + cos0[b] * sd);
                const float z = 1 - w;
                dx[b] = tx * x + bx * y + ax * z;
                dy[b] = ty * x + by * y + ay * z;
                dz[b] = tz * x + bz * y + az * z;
            }
            std::copy_n(mRayWeight.data() + first, count, mWeight.data());
            mBatch = count;
            traceBatch(replicate[r].data());
        }
    }
    counters.rays += 2 * std::int64_t(rays);
    // Local-frame integrals to the world frame: the cone frame maps local to
    // world, so the world function is the local one rotated by it.
    Mat3 worldFromLocal;
    for (int row = 0; row < 3; ++row) {
        worldFromLocal.m[std::size_t(row)][0] = frame.tangent[row];
        worldFromLocal.m[std::size_t(row)][1] = frame.bitangent[row];
        worldFromLocal.m[std::size_t(row)][2] = frame.axis[row];
    }
    std::array<double, sh::kMaxOrder * sh::kMaxOrder> world{};
    sh::Rotation(mOrder, worldFromLocal).apply(local.data(), world.data());
    for (int i = 0; i < n; ++i) {
        const double occlusion =
            world[std::size_t(i)] + 0.5 * (replicate[0][std::size_t(i)] + replicate[1][std::size_t(i)]);
        mean[i] = (i == 0 ? sh::kSqrt4Pi : 0.0) - occlusion;
        delta[i] = 0.5 * (replicate[0][std::size_t(i)] - replicate[1][std::size_t(i)]);
    }
    // A rotation keeps every band's norm: the local error's norm is the world one's.
    systematicSquared = 0;
    for (int i = 0; i < n; ++i)
        systematicSquared += systematic[std::size_t(i)] * systematic[std::size_t(i)];
}

} // namespace haze::bake
