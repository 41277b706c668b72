// Tests for light_integral.cpp: the HG edge form, its tables, the hybrid lobe
// (guard, cubature, table), the sphere cap, Lambert's polygon irradiance.
// Every tolerance is derived in the comment beside it; failures print both values.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <random>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/light_integral.h"

namespace haze::lobe {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kU = 0x1p-24; // float unit roundoff
// The exact lobe's error: each arc integral is converged to ≲ 1e-15 of its
// magnitude (≤ 1), over at most 8 edges, plus the fan's atan2 rounding.
constexpr double kExactError = 1e-14;

// ---------------------------------------------------------------------------
// Independent brute-force quadrature over spherical triangles: the Duffy map
// r(u, w) = A + u(B − A) + uw(C − B) of the unit square, dω = |r·(r_u × r_w)|/|r|³,
// tensor Gauss–Legendre 8×8, adaptive bisection until a cell and its four
// children agree. Returns the integral; `error` accumulates |parent − children|
// over accepted cells (the children's error is far smaller at 16th order, so
// this sum bounds the result's error).
// 8-point Gauss–Legendre nodes and weights on [−1, 1], computed here by
// Newton's method on P_8 (independent of the library's tabulated rules).
struct GaussLegendre8 {
    std::array<double, 8> x{}, w{};
    GaussLegendre8() {
        for (int i = 0; i < 8; ++i) {
            double t = std::cos(3.14159265358979323846 * (i + 0.75) / 8.5), dp = 0;
            for (int iteration = 0; iteration < 100; ++iteration) {
                double p0 = 1, p1 = t;
                for (int k = 2; k <= 8; ++k) {
                    const double p2 = ((2 * k - 1) * t * p1 - (k - 1) * p0) / k;
                    p0 = p1, p1 = p2;
                }
                dp = 8 * (t * p1 - p0) / (t * t - 1);
                const double step = p1 / dp;
                t -= step;
                if (std::abs(step) < 1e-16) break;
            }
            x[std::size_t(7 - i)] = t;
            w[std::size_t(7 - i)] = 2 / ((1 - t * t) * dp * dp);
        }
    }
};
const GaussLegendre8 kGl;
const std::array<double, 8>& kGlX = kGl.x;
const std::array<double, 8>& kGlW = kGl.w;

using DirectionFunction = std::function<double(const Vec3&)>;

double duffyCell(const Vec3& A, const Vec3& B, const Vec3& C, const DirectionFunction& f, double u0,
                 double u1, double w0, double w1) {
    double sum = 0;
    for (std::size_t i = 0; i < 8; ++i) {
        const double u = (u0 + u1) / 2 + (u1 - u0) / 2 * kGlX[i];
        for (std::size_t j = 0; j < 8; ++j) {
            const double w = (w0 + w1) / 2 + (w1 - w0) / 2 * kGlX[j];
            const Vec3 r = A + (B - A) * u + (C - B) * (u * w);
            const Vec3 ru = (B - A) + (C - B) * w, rw = (C - B) * u;
            const double l = length(r);
            sum += kGlW[i] * kGlW[j] * std::abs(dot(r, cross(ru, rw))) / (l * l * l) * f(r / l);
        }
    }
    return sum * (u1 - u0) * (w1 - w0) / 4;
}

double duffyAdaptive(const Vec3& A, const Vec3& B, const Vec3& C, const DirectionFunction& f, double u0,
                     double u1, double w0, double w1, double whole, double tolerance, int depth,
                     double& error) {
    const double um = (u0 + u1) / 2, wm = (w0 + w1) / 2;
    const double q00 = duffyCell(A, B, C, f, u0, um, w0, wm), q01 = duffyCell(A, B, C, f, u0, um, wm, w1);
    const double q10 = duffyCell(A, B, C, f, um, u1, w0, wm), q11 = duffyCell(A, B, C, f, um, u1, wm, w1);
    const double parts = q00 + q01 + q10 + q11;
    if (std::abs(parts - whole) <= tolerance || depth == 0) {
        error += std::abs(parts - whole);
        return parts;
    }
    return duffyAdaptive(A, B, C, f, u0, um, w0, wm, q00, tolerance / 2, depth - 1, error) +
           duffyAdaptive(A, B, C, f, u0, um, wm, w1, q01, tolerance / 2, depth - 1, error) +
           duffyAdaptive(A, B, C, f, um, u1, w0, wm, q10, tolerance / 2, depth - 1, error) +
           duffyAdaptive(A, B, C, f, um, u1, wm, w1, q11, tolerance / 2, depth - 1, error);
}

// ∫_P f dω over a convex spherical polygon (fan of triangles).
double bruteForce(const SphericalPolygon& p, const DirectionFunction& f, double tolerance, double& error) {
    double sum = 0;
    for (int i = 1; i + 1 < p.count; ++i) {
        const Vec3 &A = p.dirs[0], &B = p.dirs[std::size_t(i)], &C = p.dirs[std::size_t(i + 1)];
        const double whole = duffyCell(A, B, C, f, 0, 1, 0, 1);
        sum += duffyAdaptive(A, B, C, f, 0, 1, 0, 1, whole, tolerance, 14, error);
    }
    return sum;
}

// ---------------------------------------------------------------------------
// Random convex polygons.

Vec3 randomUnit(std::mt19937& rng) {
    std::normal_distribution<double> n;
    return normalize(Vec3(n(rng), n(rng), n(rng)));
}

// A convex planar polygon of 3..8 vertices on an ellipse of radii `size`·[0.3, 1.3]
// at distance 1 from the origin in direction `dir`, facing the origin, vertices
// counter-clockwise about its front normal.
LightPolygon randomLight(std::mt19937& rng, const Vec3& dir, double size, bool twoSided = false) {
    std::uniform_real_distribution<double> u(0, 1);
    for (;;) {
        const int n = 3 + int(u(rng) * 6);
        std::vector<double> angles;
        for (int i = 0; i < n; ++i)
            angles.push_back(u(rng) * 2 * kPi);
        std::sort(angles.begin(), angles.end());
        Vec3 normal = randomUnit(rng);
        if (dot(normal, dir) > -0.2)
            normal = normalize(normal - dir * (dot(normal, dir) + 0.6)); // roughly facing x
        if (dot(normal, dir) > 0)
            normal = -normal;
        const Vec3 e1 = normalize(cross(normal, std::abs(normal.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0)));
        const Vec3 e2 = cross(normal, e1);
        const double ax = size * (0.3 + u(rng)), ay = size * (0.3 + u(rng));
        std::vector<Vec3> v;
        for (double a : angles)
            v.push_back(dir + e1 * (ax * std::cos(a)) + e2 * (ay * std::sin(a)));
        try {
            return makeLightPolygon(v, twoSided, "random light");
        } catch (const Error&) { // nearly repeated angles: draw again
        }
    }
}

// ---------------------------------------------------------------------------

TEST(LightIntegral, FastAtan2) {
    // A&S 4.4.49 bounds the polynomial's error by 2e-8; evaluating its 9
    // Horner steps in float adds ≤ 9u relative to |atan| ≤ π/4 before the
    // octant fix-up, whose two subtractions from ≤ π add ≤ 2u·π each: in all
    // ≤ 2e-8 + (9·π/4 + 4π)·u ≈ 2e-8 + 19.6u.
    const double bound = 2e-8 + 19.6 * kU;
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> u(-1, 1);
    double worst = 0;
    for (int i = 0; i < 200000; ++i) {
        const float y = u(rng) * std::pow(10.0f, u(rng) * 3), x = u(rng) * std::pow(10.0f, u(rng) * 3);
        const double e = std::abs(double(fastAtan2(y, x)) - std::atan2(double(y), double(x)));
        worst = std::max(worst, e);
        ASSERT_LE(e, bound) << "y " << y << " x " << x << " fast " << fastAtan2(y, x) << " atan2 "
                            << std::atan2(double(y), double(x));
    }
    EXPECT_EQ(fastAtan2(0.0f, 1.0f), 0.0f);
    EXPECT_NEAR(fastAtan2(0.0f, -1.0f), kPi, 4 * kU);
    EXPECT_NEAR(fastAtan2(1.0f, 0.0f), kPi / 2, 4 * kU);
    EXPECT_NEAR(fastAtan2(-1.0f, 0.0f), -kPi / 2, 4 * kU);
    RecordProperty("max_error", std::to_string(worst));
}

TEST(LightIntegral, EdgeKernelIsThePotentialOverOneMinusMuSquared) {
    // w(μ)(1 − μ²) = G(μ) − (1 − μ)/(4π), G(μ) = ∫_0^θ p(cos φ) sin φ dφ by
    // 8-point GL on panels halving toward both ends (p's peak, of width
    // ~1 − |g|, sits at φ = 0 for g > 0 and at φ = π for g < 0, possibly the
    // far end): each panel [a, 2a] sees p vary on a scale ≥ its length, where
    // 8 nodes leave < 1e-15 relative; the tolerance is rounding, 1e-13 of p's peak.
    for (double g : {-0.5, 0.3, 0.6, 0.9, 0.95}) {
        for (double mu : {-0.999, -0.5, 0.0, 0.5, 0.9, 0.99, 0.9999}) {
            // G(μ) = ∫_0^θ p(cos φ) sin φ dφ, θ = acos μ, by GL in φ.
            const double theta = std::acos(mu);
            double G = 0; // 8-point GL on 60 panels halving toward φ = 0 and 60 toward φ = θ
            for (int side = 0; side < 2; ++side) {
                double lo = 0;
                for (int panel = 0; panel < 60; ++panel) {
                    const double hi = theta / 2 * std::pow(2.0, panel - 59);
                    for (std::size_t i = 0; i < 8; ++i) {
                        const double x = (lo + hi) / 2 + (hi - lo) / 2 * kGlX[i];
                        const double phi = side == 0 ? x : theta - x;
                        G += kGlW[i] * (hi - lo) / 2 * hgPhase(g, std::cos(phi)) * std::sin(phi);
                    }
                    lo = hi;
                }
            }
            const double lhs = hgEdgeKernel(g, mu) * (1 - mu * mu);
            const double rhs = G - (1 - mu) / (4 * kPi);
            EXPECT_NEAR(lhs, rhs, 1e-13 * hgPhase(std::abs(g), 1)) << "g " << g << " mu " << mu;
        }
    }
}

TEST(LightIntegral, EdgePrimitiveExactAgainstIndependentQuadrature) {
    // J(c, t) = ∫_0^t w(√(1−c²) cos τ) dτ by 2000-panel composite Simpson on a
    // grid graded toward τ = 0: the integrand's fourth derivative is at most
    // ~w_peak/σ⁴ over the first panels, whose widths are ≤ σ/400, so Simpson's
    // h⁴/180 error is ≤ 1e-10·w_peak·σ summed; tolerance 1e-9 relative to J's scale.
    for (double g : {-0.5, 0.3, 0.9, 0.95}) {
        const double sigma = 1 - std::abs(g);
        for (double c : {0.0, 0.01, 0.1, 0.5, 0.99}) {
            for (double t : {0.01, 0.3, 1.5, 3.0}) {
                const double s = std::sqrt(1 - c * c);
                auto f = [&](double tau) { return hgEdgeKernel(g, s * std::cos(tau)); };
                const int n = 4000;      // even
                auto node = [&](int k) { // graded: τ = t·(k/n)^2 near 0, for g > 0's peak
                    const double x = double(k) / n;
                    return g > 0 ? t * x * x : t * x;
                };
                double sum = 0;
                for (int k = 0; k < n; k += 2) {
                    const double a = node(k), b = node(k + 2), m = node(k + 1);
                    // Simpson on the non-uniform triple (a, m, b): exact for quadratics.
                    const double h0 = m - a, h1 = b - m, h = b - a;
                    sum += h / 6 * ((2 - h1 / h0) * f(a) + h * h / (h0 * h1) * f(m) + (2 - h0 / h1) * f(b));
                }
                const double exact = hgEdgePrimitiveExact(g, c, t);
                const double scale =
                    std::abs(g) / (2 * kPi * sigma * sigma) * std::min(t, sigma) + std::abs(exact);
                EXPECT_NEAR(exact, sum, 1e-9 * scale) << "g " << g << " c " << c << " t " << t;
            }
        }
    }
}

// The bilinear interpolation error of a C² function on a cell of sides h_z, h_t
// is ≤ (h_z²/8)·max|f_zz| + (h_t²/8)·max|f_tt|. f'' is sampled by second
// differences of step h/4, D = (h/4)² f''(ξ), at a quarter, half and three
// quarters of the cell along five lines across it, and max|D| + 2(max|D| −
// min|D|) bounds its maximum over the cell (its ends lie within one sample
// spacing of a sample, where f'' moves by at most twice the variation seen
// across the samples while f''' keeps one sign). Plus float storage of the
// four node values (≤ u|f| each).
template <class F> double cellBound(const F& f, double z0, double z1, double t0, double t1) {
    const double hz = z1 - z0, ht = t1 - t0;
    double dzMax = 0, dzMin = 1e300, dtMax = 0, dtMin = 1e300, fMax = 0;
    for (int line = 0; line <= 4; ++line) { // five lines across the cell in each direction
        const double t = t0 + ht * line / 4, z = z0 + hz * line / 4;
        for (int k = 1; k <= 3; ++k) { // second differences of step h/4 at h/4, h/2, 3h/4
            const double zk = z0 + hz * k / 4, tk = t0 + ht * k / 4;
            const double dz = std::abs(f(zk - hz / 4, t) - 2 * f(zk, t) + f(zk + hz / 4, t));
            const double dt = std::abs(f(z, tk - ht / 4) - 2 * f(z, tk) + f(z, tk + ht / 4));
            dzMax = std::max(dzMax, dz);
            dzMin = std::min(dzMin, dz);
            dtMax = std::max(dtMax, dt);
            dtMin = std::min(dtMin, dt);
        }
        fMax = std::max({fMax, std::abs(f(z, t0)), std::abs(f(z, t1))});
    }
    // (h²/8)·|f''| = (h²/8)·16|D|/h² = 2|D| for a step of h/4.
    return 2 * (dzMax + 2 * (dzMax - dzMin)) + 2 * (dtMax + 2 * (dtMax - dtMin)) + 2 * kU * fMax;
}

// c = sin δ from the row coordinate z = tan(δ/2).
double cOfZ(double z) {
    return 2 * z / (1 + z * z);
}

// The far primitive W(c, t) = ∫_π^t w_F exactly: w_F = 1/(4π(1 − μ)) − w_H and
// ∫ dτ/(1 − s cos τ) = (2/|c|)·atan(((1 + s)/|c|)·tan(τ/2)).
double farExactZ(double g, double z, double t) {
    z = std::max(z, 1e-9); // W is continuous at c = 0 (t > 0); the closed form's 0/0 is not
    const double c = cOfZ(z), s = (1 - z * z) / (1 + z * z);
    const double closed =
        (std::atan2((1 + s) * std::sin(t / 2), c * std::cos(t / 2)) - kPi / 2) / (2 * kPi * c);
    return closed - (hgEdgePrimitiveExact(g, c, t) - hgEdgePrimitiveExact(g, c, kPi));
}

TEST(LightIntegral, EdgeTablesWithinTheirCellBounds) {
    // Both tables against the exact primitives at random points, within the
    // bilinear bound of the cell the lookup used (cellBound above). The far
    // table only where the hybrid uses it: points at chord ≥ kNearPeak·θ_s
    // from the peak (its kernel is singular at the peak itself).
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(0, 1);
    int checkedFar = 0;
    for (double g : {0.3, 0.6, 0.9, 0.95}) {
        const HgEdgeTable table(g);
        auto nearExact = [&](double z, double t) { return hgEdgePrimitiveExact(g, cOfZ(z), t); };
        // W(c, t) = ∫_π^t w_F: w_F = 1/(4π(1 − μ)) − w_H, whose first term integrates
        // to (2/|c|)·atan(((1+s)/|c|)·tan(τ/2))/(4π).
        auto farExact = [&](double z, double t) { return farExactZ(g, z, t); };
        const double d0 = kNearPeak * table.singularityDistance();
        for (int k = 0; k < 200; ++k) {
            const double c = std::pow(u(rng), 2), t = kPi * u(rng);
            int ic, it;
            table.cell(float(c), float(t), ic, it);
            const auto zn = table.cNodes(), tn = table.tNodes();
            const double bound = cellBound(nearExact, zn[std::size_t(ic)], zn[std::size_t(ic) + 1],
                                           tn[std::size_t(it)], tn[std::size_t(it) + 1]);
            const double exact = hgEdgePrimitiveExact(g, c, t);
            EXPECT_NEAR(table.primitive(float(c), float(t)), exact, bound)
                << "near table g " << g << " c " << c << " t " << t;
            const double s = std::sqrt(1 - c * c);
            const double chord = std::sqrt(2 * (1 - s * std::cos(t)));
            if (chord >= d0 && c > 1e-3) {
                ++checkedFar;
                const double farBound = cellBound(farExact, zn[std::size_t(ic)], zn[std::size_t(ic) + 1],
                                                  tn[std::size_t(it)], tn[std::size_t(it) + 1]);
                const double z = c / (1 + s);
                EXPECT_NEAR(table.primitiveFar(float(c), float(t)), farExact(z, t), farBound)
                    << "far table g " << g << " c " << c << " t " << t;
            }
        }
    }
    EXPECT_GT(checkedFar, 150);
}

// The exact lobe against brute-force quadrature, and the g = 0 identity.
TEST(LightIntegral, ExactLobeAgainstBruteForce) {
    std::mt19937 rng(11);
    for (double g : {-0.5, 0.0, 0.3, 0.6, 0.9, 0.95}) {
        for (int k = 0; k < 4; ++k) {
            const Vec3 dir = randomUnit(rng);
            const LightPolygon light = randomLight(rng, dir, k < 2 ? 0.4 : 0.1);
            const SphericalPolygon p = sphericalPolygon(light, Vec3());
            ASSERT_GE(p.count, 3);
            // Half the cases look at the light (the lobe's peak inside or near it).
            const Vec3 v = k % 2 == 0 ? normalize(dir + randomUnit(rng) * 0.1) : randomUnit(rng);
            double error = 0;
            const double tolerance = 1e-11;
            const double brute = bruteForce(
                p, [&](const Vec3& w) { return hgPhase(g, dot(w, v)); }, tolerance, error);
            const Lobe exact = polygonLobeExact(light, Vec3(), v, g);
            // Brute force: its accumulated estimate; the exact form: GK tolerance
            // 1e-15 per piece times ≤ 10³ pieces per edge, ×8 edges.
            EXPECT_NEAR(exact.integral, brute, error + 1e-11 * std::max(1.0, brute) + 1e-11)
                << "g " << g << " exact " << exact.integral << " brute " << brute;
            if (g == 0) {
                EXPECT_NEAR(exact.integral, exact.solidAngle / (4 * kPi), 1e-15);
            }
            double omegaError = 0;
            const double omega = bruteForce(
                p, [](const Vec3&) { return 1.0; }, 1e-12, omegaError);
            EXPECT_NEAR(exact.solidAngle, omega, omegaError + 1e-13) << "Van Oosterom–Strackee vs quadrature";
        }
    }
}

// A cube around x: its six faces, each facing inward (x in front of every
// one-sided face), cover the sphere once, so Σ I = 1 and Σ Ω = 4π.
TEST(LightIntegral, ClosedSurfaceGivesOne) {
    const Vec3 x(0.1, -0.2, 0.15);
    std::vector<LightPolygon> faces;
    for (int axis = 0; axis < 3; ++axis) {
        for (double sign : {-1.0, 1.0}) {
            // Face at coordinate `sign` on `axis`, normal −sign·e_axis (inward).
            Vec3 n;
            n[axis] = -sign;
            Vec3 a, b;
            a[(axis + 1) % 3] = 1;
            b[(axis + 2) % 3] = 1;
            if (dot(cross(a, b), n) < 0)
                std::swap(a, b); // counter-clockwise about the inward normal
            Vec3 c;
            c[axis] = sign;
            const std::vector<Vec3> v = {c - a - b, c + a - b, c + a + b, c - a + b};
            faces.push_back(makeLightPolygon(v, false, "cube face"));
        }
    }
    for (double g : {-0.5, 0.0, 0.3, 0.9, 0.95}) {
        const HgEdgeTable& table = HgEdgeTable::get(g);
        for (const Vec3& v : {Vec3(0, 0, 1), normalize(Vec3(1, 1, 1)), normalize(Vec3(0.3, -0.9, 0.1))}) {
            double exact = 0, tabled = 0, omega = 0;
            double tableBound = 0;
            for (const LightPolygon& f : faces) {
                const Lobe e = polygonLobeExact(f, x, v, g);
                const LobeParts parts = polygonLobeParts(f, x, v, table);
                exact += e.integral;
                omega += e.solidAngle;
                tabled += polygonLobe(f, x, v, table).integral;
                // Each face's hybrid error is bounded by LobeParts vs exact below
                // (PolygonLobeHybridAgainstExact); here: their absolute differences.
                tableBound +=
                    std::abs(parts.weights.guard * parts.guard + parts.weights.cubature * parts.cubature +
                             parts.weights.table * parts.table - e.integral);
            }
            EXPECT_NEAR(omega, 4 * kPi, 1e-13);
            EXPECT_NEAR(exact, 1.0, 1e-11) << "g " << g;
            EXPECT_NEAR(tabled, 1.0, tableBound + 1e-12) << "g " << g;
            // Each face is within a few ×θ_s of the peak or far from it: the hybrid
            // stays within 1e-3 of the exact sum (the table's absolute error per
            // lookup is ≤ ~1e-4, 4 edges × 6 faces × 2 lookups × |c| ≤ 1 → 5e-3 at most).
            EXPECT_NEAR(tabled, 1.0, 5e-3) << "g " << g;
        }
    }
}

// Bounds on the hybrid's parts, against the exact lobe:
//  - guard: |Ω p(a·v) − I| ≤ Ω·ρ²·M, M = max over the polygon's angular
//    range of |p_θθ| and |p_θ cot θ| (the Hessian's eigenvalues of a zonal
//    function): the Taylor remainder ½ρ²M plus the same again for the
//    first-order term left by the fan-weighted centroid (O(ρ³)|∇p| ≤ ½ρ²M for ρ ≤ R);
//  - cubature: |Q₁ − Q₄|/(1 − 2⁻⁶)·2, Q₄ the same rule on the 4-way subdivided
//    triangles (error ∝ h⁶; the factor 2 covers the pre-asymptotic range);
//  - table: per edge |c|·(bound at t_a + bound at t_b) with the cell bounds
//    above, for the form(s) the edge used.
// These are evaluated by the test's own copy of the documented per-edge math.
struct EdgeGeometry {
    double c, ta, tb, chord;
};
EdgeGeometry edgeGeometry(const Vec3& a, const Vec3& b, const Vec3& peak) {
    const Vec3 m = cross(a, b);
    const double len = length(m);
    EdgeGeometry e;
    e.c = dot(m, peak) / len;
    e.ta = std::atan2(dot(peak, cross(a, m)) / len, dot(a, peak));
    e.tb = e.ta + std::atan2(len, dot(a, b));
    const double s = std::sqrt(std::max(0.0, 1 - e.c * e.c));
    const double muNear = (e.ta < 0 && e.tb > 0) ? s : std::max(dot(a, peak), dot(b, peak));
    e.chord = std::sqrt(std::max(0.0, 2 * (1 - muNear)));
    return e;
}

double phaseHessianBound(double g, double thetaLo, double thetaHi) {
    double m = 0;
    for (int k = 0; k <= 200; ++k) {
        const double th = std::clamp(thetaLo + (thetaHi - thetaLo) * k / 200, 1e-6, kPi - 1e-6);
        const double h = 1e-4;
        const double p0 = hgPhase(g, std::cos(th)), pp = hgPhase(g, std::cos(th + h)),
                     pm = hgPhase(g, std::cos(th - h));
        m = std::max({m, std::abs(pp - 2 * p0 + pm) / (h * h), std::abs((pp - pm) / (2 * h) / std::tan(th))});
    }
    return m;
}

double radonOn(const Vec3& A, const Vec3& B, const Vec3& C, double g, const Vec3& v) {
    static const double r = std::sqrt(15.0);
    static const double a1 = (6 - r) / 21, b1 = (9 + 2 * r) / 21, w1 = (155 - r) / 1200;
    static const double a2 = (6 + r) / 21, b2 = (9 - 2 * r) / 21, w2 = (155 + r) / 1200;
    const std::array<std::array<double, 4>, 7> rule = {{{1 / 3.0, 1 / 3.0, 1 / 3.0, 9 / 40.0},
                                                        {a1, a1, b1, w1},
                                                        {a1, b1, a1, w1},
                                                        {b1, a1, a1, w1},
                                                        {a2, a2, b2, w2},
                                                        {a2, b2, a2, w2},
                                                        {b2, a2, a2, w2}}};
    const Vec3 mh = normalize(A + B + C);
    const Vec3 ta = A / dot(A, mh), tb = B / dot(B, mh), tc = C / dot(C, mh);
    // The ratio estimator, as the library: Ω·Σ w p/|u|³ / Σ w/|u|³, Ω by Van Oosterom–Strackee.
    const double omega = 2 * std::atan2(dot(A, cross(B, C)), 1 + dot(A, B) + dot(B, C) + dot(C, A));
    double sum = 0, jacobian = 0;
    for (const auto& n : rule) {
        const Vec3 u = ta * n[0] + tb * n[1] + tc * n[2];
        const double l = length(u);
        sum += n[3] * hgPhase(g, dot(u, v) / l) / (l * l * l);
        jacobian += n[3] / (l * l * l);
    }
    return omega * sum / jacobian;
}

double radonSubdivided(const Vec3& A, const Vec3& B, const Vec3& C, double g, const Vec3& v) {
    const Vec3 ab = normalize(A + B), bc = normalize(B + C), ca = normalize(C + A);
    return radonOn(A, ab, ca, g, v) + radonOn(ab, B, bc, g, v) + radonOn(ca, bc, C, g, v) +
           radonOn(ab, bc, ca, g, v);
}

TEST(LightIntegral, PolygonLobeHybridAgainstExact) {
    std::mt19937 rng(21);
    std::uniform_real_distribution<double> u(0, 1);
    int counts[3] = {0, 0, 0};
    for (double g : {-0.5, 0.0, 0.3, 0.6, 0.9, 0.95}) {
        const HgEdgeTable& table = HgEdgeTable::get(g);
        const double d0 = kNearPeak * table.singularityDistance();
        for (int k = 0; k < 60; ++k) {
            const Vec3 dir = randomUnit(rng);
            const double size = std::pow(10.0, -2.5 + 2.3 * u(rng));
            const LightPolygon light = randomLight(rng, dir, size);
            const Vec3 v = k % 3 == 0 ? normalize(dir + randomUnit(rng) * size) : randomUnit(rng);
            const Lobe exact = polygonLobeExact(light, Vec3(), v, g);
            const LobeParts parts = polygonLobeParts(light, Vec3(), v, table);
            const Lobe hybrid = polygonLobe(light, Vec3(), v, table);
            const SphericalPolygon p = sphericalPolygon(light, Vec3());
            ASSERT_NEAR(hybrid.solidAngle, exact.solidAngle, 1e-14 * std::max(1.0, exact.solidAngle));
            // Geometry of the polygon seen from x.
            Vec3 a;
            for (int i = 0; i < p.count; ++i)
                a += p.dirs[std::size_t(i)];
            a = normalize(a);
            const Vec3 peak = g < 0 ? -v : v;
            double rho = 0;
            for (int i = 0; i < p.count; ++i)
                rho = std::max(rho, std::acos(std::min(1.0, dot(a, p.dirs[std::size_t(i)]))));
            const double theta = std::acos(std::clamp(dot(a, v), -1.0, 1.0));
            double bound = 0;
            if (parts.weights.guard > 0) {
                ++counts[0];
                const double b =
                    exact.solidAngle * rho * rho * phaseHessianBound(g, theta - rho, theta + rho) +
                    kExactError;
                EXPECT_NEAR(parts.guard, exact.integral, b) << "guard g " << g << " size " << size;
                bound += parts.weights.guard * b;
            }
            if (parts.weights.cubature > 0) {
                ++counts[1];
                // Q₄, Q₁₆: the same rule on 4-way and 16-way subdivisions. With the observed
                // contraction κ = |Q₄ − Q₁₆|/|Q₁ − Q₄| (2⁻⁶ in the asymptotic range),
                // |Q₁ − I| ≤ |Q₁ − Q₄| + |Q₄ − I| and |Q₄ − I| ≤ |Q₄ − Q₁₆|/(1 − κ) (the tail
                // of a geometric series), doubled for the unknown sign of its remainder;
                // κ ≥ ½ would mean no convergence (then 2|Q₁ − Q₁₆|).
                double q4 = 0, q16 = 0;
                for (int i = 1; i + 1 < p.count; ++i) {
                    const Vec3 &A = p.dirs[0], &B = p.dirs[std::size_t(i)], &C = p.dirs[std::size_t(i + 1)];
                    q4 += radonSubdivided(A, B, C, g, v);
                    const Vec3 ab = normalize(A + B), bc = normalize(B + C), ca = normalize(C + A);
                    q16 += radonSubdivided(A, ab, ca, g, v) + radonSubdivided(ab, B, bc, g, v) +
                           radonSubdivided(ca, bc, C, g, v) + radonSubdivided(ab, bc, ca, g, v);
                }
                const double d1 = std::abs(parts.cubature - q4), d2 = std::abs(q4 - q16);
                const double kappa = d1 > 0 ? d2 / d1 : 0;
                // + the exact form's own error: each arc integral converged to ≲ 1e-15
                // of its size ≤ 1, over ≤ 8 edges.
                const double b =
                    (kappa < 0.5 ? d1 + 2 * d2 / (1 - kappa) : 2 * std::abs(parts.cubature - q16)) +
                    kExactError;
                EXPECT_NEAR(parts.cubature, exact.integral, b) << "cubature g " << g << " size " << size;
                bound += parts.weights.cubature * b;
            }
            if (parts.weights.table > 0) {
                ++counts[2];
                double b = 0;
                const auto zn = table.cNodes(), tn = table.tNodes();
                const double ag = std::abs(g);
                auto nearF = [&](double z, double t) { return hgEdgePrimitiveExact(ag, cOfZ(z), t); };
                for (int i = 0; i < p.count; ++i) {
                    const EdgeGeometry e =
                        edgeGeometry(p.dirs[std::size_t(i)], p.dirs[std::size_t((i + 1) % p.count)], peak);
                    const double beta =
                        1 - std::clamp((e.chord * e.chord - d0 * d0) / (3 * d0 * d0), 0.0, 1.0);
                    auto farF = [&](double z, double t) { return farExactZ(ag, z, t); };
                    auto boundAt = [&](double t, bool far) {
                        double tt = std::abs(t);
                        if (tt > kPi)
                            tt = 2 * kPi - tt;
                        int ic, it;
                        table.cell(float(e.c), float(tt), ic, it);
                        const double z0 = zn[std::size_t(ic)], z1 = zn[std::size_t(ic) + 1];
                        const double t0 = tn[std::size_t(it)], t1 = tn[std::size_t(it) + 1];
                        return far ? cellBound(farF, z0, z1, t0, t1) : cellBound(nearF, z0, z1, t0, t1);
                    };
                    double edgeBound = 0;
                    if (beta > 0)
                        edgeBound += beta * (boundAt(e.ta, false) + boundAt(e.tb, false));
                    if (beta < 1) {
                        double far = boundAt(e.ta, true) + boundAt(e.tb, true);
                        if (e.ta < 0 && e.tb > 0)
                            far += 2 * boundAt(0, true); // W(0) enters twice
                        edgeBound += (1 - beta) * far;
                    }
                    b += std::abs(e.c) * edgeBound;
                }
                b += kExactError;
                EXPECT_NEAR(parts.table, exact.integral, b) << "table g " << g << " size " << size;
                bound += parts.weights.table * b;
            }
            EXPECT_NEAR(hybrid.integral, exact.integral, bound + 1e-15)
                << "hybrid g " << g << " size " << size << " weights " << parts.weights.guard << "/"
                << parts.weights.cubature << "/" << parts.weights.table;
        }
    }
    EXPECT_GT(counts[0], 10);
    EXPECT_GT(counts[1], 50);
    EXPECT_GT(counts[2], 15);
}

TEST(LightIntegral, FloatLobeAgainstDouble) {
    // The float kernel repeats the double one's operations: inputs rounded to
    // float (|δx|, |δv| ≤ u relative), ~30 operations per term each adding ≤ u,
    // atan2 within 2e-8 + 20u. Terms: Ω/(4π), the edge terms (≤ |c|(|J_a| + |J_b|)
    // each, bounded by Σ over edges of the table's J scale ≤ 2|c|·max|J|), the
    // cubature's 7 positive nodes per triangle (relative u each). The input
    // rounding moves I by ≤ |∂I/∂v|·u ≤ I·3|g|/(1 − |g|)·u (p's log-derivative).
    // Bound: 64u·(|I| + w_table·(Ω/(4π) + Σ_e 2|c_e|·max|J|)) + I·3|g|/(1−|g|)·4u,
    // plus the float rounding of the light's vertices (below).
    std::mt19937 rng(31);
    std::uniform_real_distribution<double> u(0, 1);
    for (double g : {-0.5, 0.3, 0.6, 0.9, 0.95}) {
        const HgEdgeTable& table = HgEdgeTable::get(g);
        double jMax = 0;
        for (std::size_t i = 0; i < table.cNodes().size(); ++i)
            for (std::size_t j = 0; j < table.tNodes().size(); ++j)
                jMax = std::max(jMax, double(std::abs(table.value(int(i), int(j)))));
        for (int k = 0; k < 200; ++k) {
            const Vec3 dir = randomUnit(rng);
            const double size = std::pow(10.0, -2 + 1.8 * u(rng));
            const LightPolygon light = randomLight(rng, dir, size);
            // x away from the origin so that the float differences P − x matter.
            const Vec3 shift = randomUnit(rng) * 3.0;
            LightPolygon moved = light;
            std::vector<Vec3> verts;
            for (int i = 0; i < light.count; ++i)
                verts.push_back(light.vertices[std::size_t(i)] + shift);
            moved = makeLightPolygon(verts, false, "moved");
            const Vec3 v = k % 2 == 0 ? normalize(dir + randomUnit(rng) * size) : randomUnit(rng);
            const Vec3f vf(v), xf(shift);
            const LobeParts parts = polygonLobeParts(moved, toDouble(xf), toDouble(vf), table);
            const Lobe d = polygonLobe(moved, toDouble(xf), toDouble(vf), table);
            const LobeF f = polygonLobe(toFloat(moved), xf, vf, table);
            const SphericalPolygon p = sphericalPolygon(moved, toDouble(xf));
            double edges = 0;
            for (int i = 0; i < p.count; ++i) {
                const Vec3 m = cross(p.dirs[std::size_t(i)], p.dirs[std::size_t((i + 1) % p.count)]);
                edges += 2 * std::abs(dot(m, v)) / length(m) * jMax;
            }
            // The light itself stored in float: each vertex moves by ≤ √3·u·|P|, which
            // changes Ω by ≤ that times perimeter/area relative, and moves the lobe's
            // argument by ≤ that over the distance |q| ≥ 1 − size.
            double perimeter = 0, pMax = 0;
            for (int i = 0; i < moved.count; ++i) {
                perimeter += length(moved.edges[std::size_t(i)]);
                pMax = std::max(pMax, length(moved.vertices[std::size_t(i)]));
            }
            const double shapeShift = std::sqrt(3.0) * kU * pMax;
            const double bound =
                64 * kU * (std::abs(d.integral) + parts.weights.table * (d.solidAngle / (4 * kPi) + edges)) +
                d.integral * 3 * std::abs(g) / (1 - std::abs(g)) * (4 * kU + shapeShift) +
                d.integral * shapeShift * perimeter / moved.area * 2;
            EXPECT_NEAR(f.integral, d.integral, bound)
                << "g " << g << " size " << size << " double " << d.integral << " float " << f.integral;
            EXPECT_NEAR(f.solidAngle, d.solidAngle, 64 * kU * d.solidAngle + 1e-12);
        }
    }
}

TEST(LightIntegral, OneAndTwoSided) {
    const std::vector<Vec3> quad = {{-1, -1, 2}, {-1, 1, 2}, {1, 1, 2}, {1, -1, 2}}; // front normal −z
    const LightPolygon one = makeLightPolygon(quad, false, "quad");
    const LightPolygon two = makeLightPolygon(quad, true, "quad");
    EXPECT_NEAR(one.normal.z, -1, 1e-15);
    const Vec3 v(0, 0, 1);
    EXPECT_GT(polygonLobeExact(one, Vec3(), v, 0.6).integral, 0);
    EXPECT_EQ(polygonLobeExact(one, Vec3(0, 0, 4), v, 0.6).integral, 0); // behind
    EXPECT_EQ(solidAngle(one, Vec3(0, 0, 4)), 0);
    // Two-sided: from behind, the mirror image of the front view (v mirrored too).
    const double front = polygonLobeExact(two, Vec3(0, 0, 0), v, 0.6).integral;
    const double back = polygonLobeExact(two, Vec3(0, 0, 4), -v, 0.6).integral;
    EXPECT_NEAR(front, back, 1e-12);
    const HgEdgeTable& table = HgEdgeTable::get(0.6);
    EXPECT_NEAR(polygonLobe(two, Vec3(0, 0, 4), -v, table).integral,
                polygonLobe(two, Vec3(), v, table).integral, 1e-6);
}

TEST(LightIntegral, ValidationMessages) {
    auto message = [](std::vector<Vec3> v) {
        try {
            makeLightPolygon(v, false, "lamp.srf.vdb: haze:light_proxy");
        } catch (const Error& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    EXPECT_EQ(message({{0, 0, 0}, {1, 0, 0}}),
              "lamp.srf.vdb: haze:light_proxy: light polygon has 2 vertices (3..8 supported)");
    EXPECT_NE(message({{0, 0, 0}, {1, 0, 0}, {1, 1, 0.1}, {0, 1, 0}}).find("not planar"), std::string::npos);
    EXPECT_NE(message({{0, 0, 0}, {2, 0, 0}, {1, 0.2, 0}, {2, 2, 0}, {0, 2, 0}}).find("not convex"),
              std::string::npos);
    EXPECT_NE(message({{0, 0, 0}, {1, 0, 0}, {1, 0, 0}, {0, 1, 0}}).find("repeats vertex"),
              std::string::npos);
    EXPECT_THROW(HgEdgeTable(0.995), Error);
    EXPECT_THROW(hgEdgePrimitiveExact(1.0, 0.1, 0.1), Error);
}

TEST(LightIntegral, TablesAreSharedAndBuildFast) {
    const HgEdgeTable& a = HgEdgeTable::get(0.8);
    const HgEdgeTable& b = HgEdgeTable::get(0.8);
    EXPECT_EQ(&a, &b);
    EXPECT_NE(&HgEdgeTable::get(-0.8), &a);
    EXPECT_EQ(HgEdgeTable::get(-0.8).viewSign(), -1.0f);
}

// ---------------------------------------------------------------------------
// Sphere proxies.

// The cap average by the zonal form about v: ∫_cap p dω = ∫ p(μ)·L(μ) dμ, L(μ)
// the azimuthal length of the latitude circle μ inside the cap (independent of
// the boundary-circle form the library uses). L has square-root end points at
// μ = cos(γ ± α): GL in θ (μ = cos θ) on graded panels toward both.
double capAverageZonal(double g, double alpha, double gamma) {
    const double lo = std::max(0.0, gamma - alpha), hi = std::min(kPi, gamma + alpha);
    auto L = [&](double th) {
        if (gamma < alpha && th <= alpha - gamma)
            return 2 * kPi; // the pole of v inside the cap
        if (gamma + alpha > kPi && th >= 2 * kPi - gamma - alpha)
            return 2 * kPi;
        const double x =
            (std::cos(alpha) - std::cos(th) * std::cos(gamma)) / (std::sin(th) * std::sin(gamma));
        return 2 * std::acos(std::clamp(x, -1.0, 1.0));
    };
    double sum = 0;
    std::vector<double> cuts = {lo, hi};
    if (gamma < alpha)
        cuts.push_back(alpha - gamma);
    if (gamma + alpha > kPi)
        cuts.push_back(2 * kPi - gamma - alpha);
    cuts.push_back(std::clamp(gamma - alpha, lo, hi));
    std::sort(cuts.begin(), cuts.end());
    for (std::size_t c = 0; c + 1 < cuts.size(); ++c) {
        const double a = cuts[c], b = cuts[c + 1];
        if (b <= a)
            continue;
        // Graded panels toward both ends (square-root behaviour and the HG peak).
        for (int side = 0; side < 2; ++side) {
            const double mid = (a + b) / 2;
            double p0 = side == 0 ? a : b;
            for (int panel = 0; panel < 40; ++panel) {
                const double f0 = std::pow(0.5, 40 - panel), f1 = std::pow(0.5, 39 - panel);
                const double x0 = p0 + (mid - p0) * (panel == 0 ? 0 : f0), x1 = p0 + (mid - p0) * f1;
                for (std::size_t i = 0; i < 8; ++i) {
                    const double th = (x0 + x1) / 2 + (x1 - x0) / 2 * kGlX[i];
                    sum += kGlW[i] * std::abs(x1 - x0) / 2 * hgPhase(g, std::cos(th)) * L(th) * std::sin(th);
                }
            }
        }
    }
    return sum / (4 * kPi * std::sin(alpha / 2) * std::sin(alpha / 2));
}

TEST(LightIntegral, CapAverageExactAgainstZonalQuadrature) {
    // Two independent formulations; the zonal one's graded panels resolve the
    // √ end points to ~1e-10 relative (40 halvings, 8 nodes each).
    for (double g : {-0.5, 0.3, 0.9, 0.95}) {
        for (double alpha : {0.01, 0.2, 0.8, 1.5}) {
            for (double gamma : {0.0005, 0.05, 0.3, 1.0, 2.5}) {
                const double exact = hgCapAverageExact(g, alpha, gamma);
                const double zonal = capAverageZonal(g, alpha, gamma);
                EXPECT_NEAR(exact, zonal, 1e-8 * std::max(exact, 1e-3))
                    << "g " << g << " alpha " << alpha << " gamma " << gamma;
            }
        }
    }
}

TEST(LightIntegral, CapTableWithinItsCellBounds) {
    std::mt19937 rng(41);
    std::uniform_real_distribution<double> u(0, 1);
    for (double g : {0.3, 0.6, 0.9, 0.95}) {
        const HgCapTable table(g);
        auto f = [&](double alpha, double uu) {
            double gamma = std::abs(alpha + uu);
            if (gamma > kPi)
                gamma = 2 * kPi - gamma;
            return alpha <= 0 ? hgPhase(g, std::cos(gamma)) : hgCapAverageExact(g, alpha, gamma);
        };
        for (int k = 0; k < 200; ++k) {
            const double alpha = kPi / 2 * std::pow(u(rng), 2), gamma = kPi * u(rng);
            int ia, iu;
            table.cell(float(alpha), float(gamma), ia, iu);
            const auto an = table.alphaNodes(), un = table.uNodes();
            const double bound = cellBound(f, an[std::size_t(ia)], an[std::size_t(ia) + 1],
                                           un[std::size_t(iu)], un[std::size_t(iu) + 1]);
            EXPECT_NEAR(table.average(float(alpha), float(gamma)), hgCapAverageExact(g, alpha, gamma), bound)
                << "g " << g << " alpha " << alpha << " gamma " << gamma;
        }
    }
}

TEST(LightIntegral, SphereLobe) {
    for (double g : {-0.5, 0.0, 0.6, 0.9, 0.95}) {
        const HgCapTable& table = HgCapTable::get(g);
        for (double radius : {0.001, 0.05, 0.5, 1.5}) {
            for (const Vec3& v :
                 {Vec3(0, 0, 1), normalize(Vec3(0.1, 0, 1)), normalize(Vec3(1, 0.2, 0.1)), Vec3(0, 0, -1)}) {
                const Vec3 center(0, 0, 2);
                const Lobe exact = sphereLobeExact(center, radius, Vec3(), v, g);
                const double alpha = std::asin(radius / 2);
                EXPECT_NEAR(exact.solidAngle, 2 * kPi * (1 - std::cos(alpha)), 1e-14);
                if (g == 0) {
                    EXPECT_NEAR(exact.integral, exact.solidAngle / (4 * kPi), 1e-15);
                }
                const Lobe tabled = sphereLobe(center, radius, Vec3(), v, table);
                const LobeF f = sphereLobe(Vec3f(center), float(radius), Vec3f(), Vec3f(v), table);
                // Table: its cell bound (CapTableWithinItsCellBounds) is ≤ 2e-3 relative
                // on these; the guard (α/R < 0.02) ≤ α²·M/p ≤ 4e-4·… relative. Float:
                // ~20 operations on the lookup coordinates, γ's sensitivity p'/p ≤ 3g/σ.
                EXPECT_NEAR(tabled.integral, exact.integral, 3e-3 * exact.integral + 1e-15)
                    << "g " << g << " radius " << radius;
                EXPECT_NEAR(f.integral, tabled.integral,
                            64 * kU * tabled.integral * (1 + 3 * std::abs(g) / (1 - std::abs(g))))
                    << "g " << g << " radius " << radius;
            }
        }
        // From inside: the whole sphere.
        EXPECT_EQ(sphereLobe(Vec3(0, 0, 0.5), 1.0, Vec3(), Vec3(0, 0, 1), table).integral, 1.0);
    }
}

// ---------------------------------------------------------------------------
// Lambert.

TEST(LightIntegral, LambertAgainstQuadrature) {
    std::mt19937 rng(51);
    std::uniform_real_distribution<double> u(0, 1);
    int straddling = 0;
    for (int k = 0; k < 40; ++k) {
        const Vec3 dir = randomUnit(rng);
        const LightPolygon light = randomLight(rng, dir, 0.2 + u(rng));
        // Normals near the horizon of the light's direction half the time.
        const Vec3 n = k % 2 == 0 ? normalize(cross(dir, randomUnit(rng)) + dir * (0.4 * (u(rng) - 0.5)))
                                  : randomUnit(rng);
        const SphericalPolygon p = sphericalPolygon(light, Vec3());
        bool above = false, below = false;
        for (int i = 0; i < p.count; ++i)
            (dot(p.dirs[std::size_t(i)], n) >= 0 ? above : below) = true;
        straddling += above && below;
        double error = 0;
        // Quadrature of the cosine over the part above the horizon (clipped by
        // clipToHalfSpace, tested in SphericalClipKeepsTheHalfSpace): the kink of the
        // clamped cosine would defeat the adaptive rule's error estimate.
        const SphericalPolygon upper = clipToHalfSpace(p, n);
        const double brute = upper.count >= 3
                                 ? bruteForce(
                                       upper, [&](const Vec3& w) { return dot(w, n); }, 1e-12, error)
                                 : 0.0;
        const double e = polygonIrradiance(light, Vec3(), n);
        EXPECT_NEAR(e, brute, error + 1e-12) << "irradiance " << e << " quadrature " << brute;
        // Float: ~20 operations per edge term, atan2 ≤ 2e-8 + 20u; terms ≤ Δ_e/2.
        const float ef = polygonIrradiance(toFloat(light), Vec3f(), Vec3f(n));
        double terms = 0;
        for (int i = 0; i < p.count; ++i)
            terms += std::acos(
                std::clamp(dot(p.dirs[std::size_t(i)], p.dirs[std::size_t((i + 1) % p.count)]), -1.0, 1.0));
        EXPECT_NEAR(ef, e, (64 * kU + 2e-8) * terms) << "float " << ef << " double " << e;
    }
    EXPECT_GT(straddling, 5);
    // A square of half-size 10⁴ at height 1 above the surface: E = π less at
    // most π/(1 + 10⁸) for the directions beyond its inscribed disc.
    const std::vector<Vec3> big = {{-1e4, -1e4, 1}, {1e4, -1e4, 1}, {1e4, 1e4, 1}, {-1e4, 1e4, 1}};
    const LightPolygon ceiling = makeLightPolygon(big, true, "ceiling");
    EXPECT_NEAR(polygonIrradiance(ceiling, Vec3(), Vec3(0, 0, 1)), kPi, 1e-7);
}

TEST(LightIntegral, SphericalClipKeepsTheHalfSpace) {
    // Every output vertex is in the closed half-space (new ones on its plane to
    // rounding), the output is convex and positively oriented, and its solid
    // angle plus that of the complementary clip is the input's.
    std::mt19937 rng(61);
    for (int k = 0; k < 200; ++k) {
        const Vec3 dir = randomUnit(rng);
        const SphericalPolygon p = sphericalPolygon(randomLight(rng, dir, 0.5), Vec3());
        const Vec3 m = normalize(cross(dir, randomUnit(rng)) +
                                 dir * 0.3 * (std::uniform_real_distribution<double>(-1, 1)(rng)));
        const SphericalPolygon a = clipToHalfSpace(p, m), b = clipToHalfSpace(p, -m);
        for (int i = 0; i < a.count; ++i)
            EXPECT_GE(dot(a.dirs[std::size_t(i)], m), -1e-15);
        for (int i = 0; i < a.count; ++i) {
            const Vec3 e = cross(a.dirs[std::size_t(i)], a.dirs[std::size_t((i + 1) % a.count)]);
            for (int j = 0; j < a.count; ++j)
                EXPECT_GE(dot(e, a.dirs[std::size_t(j)]), -1e-14);
        }
        EXPECT_NEAR(solidAngle(a) + solidAngle(b), solidAngle(p), 1e-13);
    }
}

} // namespace
} // namespace haze::lobe
