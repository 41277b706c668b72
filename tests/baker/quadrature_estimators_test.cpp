// The quadrature estimators (baker/src/bake/silhouette_cells.h,
// srf_quadrature.h) against independent answers: the exact projection of a
// planar or convex occluder (a disjoint union of projected triangles), the
// cap's closed form, and quadrature over the light's area written in the
// test (estimator_oracles.h).

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "bake_fixtures.h"
#include "estimator_oracles.h"
#include "haze/format/sh.h"
#include "silhouette_cells.h"
#include "srf_quadrature.h"

namespace haze::bake {
namespace {

using test::OwnedTarget;

/// ∫ over the cell of the local basis by Gauss–Legendre in θ (sin θ dθ: a
/// trigonometric polynomial, no endpoint singularity) and φ.
std::vector<double> cellByQuadrature(int order, double span, double u0, double u1, double phi0, double phi1) {
    const GaussRule01& g = gaussRule01(16);
    const double theta0 = std::acos(1 - u0 * span), theta1 = std::acos(1 - u1 * span);
    std::vector<double> out(std::size_t(order * order), 0.0);
    std::array<double, sh::kMaxOrder * sh::kMaxOrder> y{};
    for (int panel = 0; panel < 4; ++panel)
        for (int i = 0; i < 16; ++i) {
            const double theta = theta0 + (theta1 - theta0) * (panel + g.nodes[std::size_t(i)]) / 4;
            const double wt = (theta1 - theta0) * g.weights[std::size_t(i)] / 4 * std::sin(theta);
            for (int j = 0; j < 16; ++j) {
                const double phi = phi0 + (phi1 - phi0) * g.nodes[std::size_t(j)];
                const double w = wt * (phi1 - phi0) * g.weights[std::size_t(j)];
                sh::evaluateBasis(
                    order,
                    Vec3{std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta)},
                    y.data());
                for (int k = 0; k < order * order; ++k)
                    out[std::size_t(k)] += w * y[std::size_t(k)];
            }
        }
    return out;
}

TEST(SilhouetteCells, CellIntegralMatchesQuadratureAndTheCap) {
    struct CellCase {
        double span, u0, u1, phi0, phi1;
    };
    for (const CellCase& c : {CellCase{0.3, 0.1, 0.4, 0.2, 0.9}, CellCase{2.0, 0.0, 0.25, 0.0, M_PI / 4},
                              CellCase{2.0, 0.6, 1.0, 1.0, 1.5}, CellCase{1e-3, 0.2, 0.3, 3.0, 3.5}}) {
        std::vector<double> exact(64, 0.0);
        SilhouetteCells::cellIntegral(8, c.span, c.u0, c.u1, c.phi0, c.phi1, exact.data());
        const auto reference = cellByQuadrature(8, c.span, c.u0, c.u1, c.phi0, c.phi1);
        // 4 × 16 Gauss points in θ and 16 in φ resolve degree-7 trigonometric
        // polynomials over these cells to rounding; the antiderivatives round
        // at ~1e-15 of the coefficients of P_l^m (up to 1e3 for l = 7).
        const double area = c.span * (c.u1 - c.u0) * (c.phi1 - c.phi0);
        for (int k = 0; k < 64; ++k)
            EXPECT_NEAR(exact[std::size_t(k)], reference[std::size_t(k)], 1e-12 * std::max(area, 1e-3))
                << "span " << c.span << " cell coefficient " << k
                << " antiderivatives: " << exact[std::size_t(k)]
                << ", quadrature: " << reference[std::size_t(k)];
    }
    // The whole cone is the cap about +z: λ_l · y_l0(+z), nothing else.
    for (const double span : {1e-4, 0.3, 1.2, 2.0}) {
        std::vector<double> cone(16, 0.0), cap(16);
        SilhouetteCells::cellIntegral(4, span, 0, 1, 0, 2 * M_PI, cone.data());
        sh::kernelCoefficients(4, sh::capKernel(4, 1 - span), Vec3{0, 0, 1}, cap.data());
        for (int k = 0; k < 16; ++k)
            EXPECT_NEAR(cone[std::size_t(k)], cap[std::size_t(k)], 1e-13)
                << "span " << span << " coefficient " << k;
    }
}

/// The cells estimator on an occluder with an exact answer: true error per
/// shell (the recorded quantity's definition) against the recorded noise.
void checkCellsAgainstExact(const OwnedTarget& object, bool convexClosed, double leafSize,
                            double expectedBelow, const char* what) {
    Field field = test::makeField(object.target, FieldKind::ObjectOcclusion, 4, 12, 16,
                                  0.2 * object.target.radius, 8 * object.target.radius);
    ProjectionPlan plan;
    plan.method = ProjectionPlan::Method::Quadrature;
    plan.shellLeafSize.assign(4, leafSize);
    ProjectionStatistics statistics;
    ASSERT_TRUE(projectField(field, object.target, plan, 0.0, 2, {}, nullptr, statistics));
    const ShellLayout& layout = field.layout;
    std::vector<double> reference(field.coefficients.size());
    for (int i = 0; i < layout.nShells; ++i)
        for (int j = 0; j < layout.nTheta; ++j)
            for (int k = 0; k < layout.nPhi; ++k) {
                const auto v = test::exactOof(object.target, layout.samplePosition(i, j, k), 4, convexClosed);
                std::copy(v.begin(), v.end(),
                          reference.begin() + std::ptrdiff_t(layout.sampleIndex(i, j, k) * 16));
            }
    const auto truth = test::shellErrors(field, reference);
    for (int i = 0; i < layout.nShells; ++i) {
        std::printf("%s shell %d: recorded noise %.3g, true error %.3g\n", what, i,
                    statistics.shellNoise[std::size_t(i)], truth[std::size_t(i)]);
        // Both within a factor 2 of each other (format/SPEC.md
        // haze:projection_noise), where the error is above float rounding.
        if (truth[std::size_t(i)] < 1e-6)
            continue;
        EXPECT_LE(statistics.shellNoise[std::size_t(i)], 2 * truth[std::size_t(i)]) << what << " shell " << i;
        EXPECT_GE(statistics.shellNoise[std::size_t(i)], 0.5 * truth[std::size_t(i)])
            << what << " shell " << i;
    }
    EXPECT_GT(statistics.exactCells, 0) << what;
    EXPECT_LT(test::largest(truth), expectedBelow) << what;
}

TEST(SilhouetteCells, SquareOccluderMatchesItsExactProjection) {
    OwnedTarget square({{-0.5, -0.5, 0}, {0.5, -0.5, 0}, {0.5, 0.5, 0}, {-0.5, 0.5, 0}},
                       {{0, 1, 2}, {0, 2, 3}}, {}, false);
    // The random leaves' error falls like their area (the silhouette's
    // corners): 16 times from 0.2 to 0.05 (measured 0.0084 and 0.00049).
    checkCellsAgainstExact(square, false, 0.05, 1e-3, "square, leaves 0.05");
    checkCellsAgainstExact(square, false, 0.2, 2e-2, "square, leaves 0.2");
}

TEST(SilhouetteCells, PointOnTheMeshIsSampledEverywhereAtACoarseLeafSize) {
    // A sample at a vertex and one on an edge of the square: every cell may
    // straddle, so the whole cone gets random leaves, at 0.1 rad however
    // small the requested leaf size (1e-4 rad would be 1e9 cells). What the
    // rays report from a point on the surface is the tracer's convention
    // (a hit at t ≈ 0, as for the Monte Carlo estimator); only the bound and
    // finiteness are asserted.
    OwnedTarget square({{-0.5, -0.5, 0}, {0.5, -0.5, 0}, {0.5, 0.5, 0}, {-0.5, 0.5, 0}}, {{0, 1, 2}, {0, 2, 3}}, {},
                       false);
    const SilhouetteMesh mesh(square.target.positions, square.target.triangles);
    SilhouetteCells cells(mesh, square.tracer, 4);
    for (const Vec3& x : {Vec3{0.5, 0.5, 0}, Vec3{0.5, 0.1, 0}}) {
        const Cone cone = boundingCone(x, square.target.centre, square.target.radius * (1 + 1e-4) + 1e-6);
        double mean[16], delta[16], systematic = 0;
        CellCounters counters;
        cells.project(x, cone, Frame(cone.axis), 1e-4, 2, 7, mean, delta, systematic, counters);
        EXPECT_LT(counters.cells, 20000) << "x = (" << x.x << ", " << x.y << "): the leaf size was not coarsened";
        for (int i = 0; i < 16; ++i) EXPECT_TRUE(std::isfinite(mean[i]) && std::isfinite(delta[i]));
    }
}

TEST(SilhouetteCells, ConvexOccluderMatchesItsExactProjection) {
    const scene::Object ball = haze::test::icosphere("Ball", {0.2, -0.1, 0.3}, 1.0, 2, nullptr);
    std::vector<Vec3> positions;
    for (const Vec3& p : ball.positions)
        positions.push_back(p + ball.worldFromObject.translation);
    OwnedTarget sphere(positions, ball.triangles, {}, false);
    checkCellsAgainstExact(sphere, true, 0.05, 1e-3, "icosphere (320 faces), leaves 0.05");
}

TEST(QuadratureSrf, EmitterSelfOcclusionIsFoundOnlyWhereItCanHappen) {
    const scene::Object panel = haze::test::quad("Panel", 1.0, 0.0, true, 0);
    const EmitterFaces planar(OwnedTarget(panel.positions, panel.triangles, {1, 1, 1}, true).target);
    EXPECT_FALSE(planar.mayOccludeItself);
    const scene::Object ball = haze::test::icosphere("Bulb", {0, 0, 0}, 1.0, 2, nullptr);
    const EmitterFaces convex(OwnedTarget(ball.positions, ball.triangles, {1, 1, 1}, false).target);
    EXPECT_FALSE(convex.mayOccludeItself);
    // Two unit squares folded at 90° along x = 0: each hides part of the other.
    const EmitterFaces folded(OwnedTarget({{0, 0, 0}, {0, 0, 1}, {1, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0, 1, 1}},
                                          {{0, 1, 2}, {0, 2, 3}, {0, 4, 5}, {0, 5, 1}}, {1, 1, 1}, true)
                                  .target);
    EXPECT_TRUE(folded.mayOccludeItself);
}

/// The quadrature SRF of a quad light, sample by sample, against quadrature
/// over its area: each coefficient within twice its own error estimate (the
/// (n+1)-point rule's error is smaller than the n-point rule's for these
/// analytic integrands) plus the reference's.
void checkQuadLight(double sigmaT, bool doubleSided, double tolerance) {
    const scene::Object panel = haze::test::quad("Panel", 1.0, 0.0, true, 0);
    OwnedTarget light(panel.positions, panel.triangles, {2.0, 1.0, 0.5}, doubleSided);
    const EmitterFaces faces(light.target);
    SrfQuadrature quadrature(faces, light.tracer, 4, sigmaT);
    ShellLayout layout;
    layout.centre = {0, 0, 0};
    layout.nShells = 4, layout.nTheta = 7, layout.nPhi = 8, layout.rMin = 0.6, layout.rMax = 4;
    double errorSquared = 0, estimateSquared = 0;
    int behind = 0;
    for (int i = 0; i < layout.nShells; ++i)
        for (int j = 0; j < layout.nTheta; ++j)
            for (int k = 0; k < layout.nPhi; ++k) {
                const Vec3 x = layout.samplePosition(i, j, k);
                std::array<double, 48> got{}, estimate{};
                QuadratureCounters counters;
                quadrature.project(x, tolerance, got.data(), estimate.data(), counters);
                EXPECT_EQ(counters.rays, 0); // a planar light never hides itself
                const auto fine = test::areaSrf(light.target, x, sigmaT, 4, 12),
                           coarse = test::areaSrf(light.target, x, sigmaT, 4, 6);
                if (x.y < 0 && !doubleSided)
                    ++behind;
                double sampleError = 0, sampleEstimate = 0, referenceError = 0;
                for (int c = 0; c < 48; ++c) {
                    const double d = got[std::size_t(c)] - fine[std::size_t(c)];
                    sampleError += d * d;
                    sampleEstimate += estimate[std::size_t(c)] * estimate[std::size_t(c)];
                    referenceError += std::pow(fine[std::size_t(c)] - coarse[std::size_t(c)], 2);
                }
                errorSquared += sampleError;
                estimateSquared += sampleEstimate;
                // The sample's error vector within twice its estimate (the
                // (n+1)-point rule's error is at most the n-point rule's for
                // these analytic integrands) plus four times the reference's
                // own convergence and rounding.
                const double allowed = 2 * std::sqrt(sampleEstimate) + 4 * std::sqrt(referenceError) + 1e-12;
                EXPECT_LE(std::sqrt(sampleError), allowed)
                    << "σt " << sigmaT << " sample (" << i << "," << j << "," << k << "): error "
                    << std::sqrt(sampleError) << ", estimate " << std::sqrt(sampleEstimate)
                    << ", reference error " << std::sqrt(referenceError) << ", DC " << got[0] << " vs "
                    << fine[0];
            }
    std::printf("quad light σt %g tolerance %g: RMS error %.3g, RMS estimate %.3g\n", sigmaT, tolerance,
                std::sqrt(errorSquared), std::sqrt(estimateSquared));
    if (!doubleSided) {
        EXPECT_GT(behind, 0);
    }
    // Where the error is above the reference's, the estimate measures it.
    if (estimateSquared > 1e-16) {
        EXPECT_LE(std::sqrt(estimateSquared), 2 * std::sqrt(errorSquared));
        EXPECT_GE(std::sqrt(estimateSquared), 0.5 * std::sqrt(errorSquared));
    }
}

TEST(QuadratureSrf, FoldedLightTracesItsSelfOcclusionAndAgreesWithMonteCarlo) {
    // Two unit squares folded at 90°, emitting on both sides: seen from
    // outside the fold each face hides part of the other's inner side.
    OwnedTarget folded({{0, 0, 0}, {0, 0, 1}, {1, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0, 1, 1}},
                       {{0, 1, 2}, {0, 2, 3}, {0, 4, 5}, {0, 5, 1}}, {1.0, 0.8, 0.6}, true);
    const Field layout = test::makeField(folded.target, FieldKind::SourceRadiance, 3, 8, 12, 0.6, 4);
    Field quadrature = layout, monteCarlo = layout;
    ProjectionPlan plan;
    plan.method = ProjectionPlan::Method::Quadrature;
    plan.shellTolerance.assign(3, 1e-4);
    ProjectionStatistics q, m;
    ASSERT_TRUE(projectField(quadrature, folded.target, plan, 0.3, 2, {}, nullptr, q));
    ASSERT_TRUE(projectField(monteCarlo, folded.target, 65536, 0.3, 2, {}, nullptr, m));
    EXPECT_GT(q.raysTraced, 0); // self-occlusion rays at the hidden faces' nodes
    // The two estimates differ by both errors: per shell, their RMS
    // difference within twice the two recorded noises in quadrature.
    std::vector<double> reference(monteCarlo.coefficients.begin(), monteCarlo.coefficients.end());
    const auto difference = test::shellErrors(quadrature, reference);
    for (std::size_t i = 0; i < difference.size(); ++i) {
        const double combined = std::hypot(q.shellNoise[i], m.shellNoise[i]);
        std::printf(
            "folded light shell %zu: quadrature noise %.3g, Monte Carlo noise %.3g, difference %.3g\n", i,
            q.shellNoise[i], m.shellNoise[i], difference[i]);
        EXPECT_LE(difference[i], 2 * combined) << "shell " << i;
    }
}

TEST(QuadratureSrf, QuadLightMatchesAreaQuadrature) {
    checkQuadLight(0.0, false, 1e-6); // the exact part alone: no remainder
    checkQuadLight(0.4, false, 1e-3);
    checkQuadLight(0.4, true, 1e-9);
    checkQuadLight(2.0, true, 1e-4);
}

} // namespace
} // namespace haze::bake
