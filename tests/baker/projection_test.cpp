// The per-sample projection (baker/src/bake/projection.h) on an analytic
// occluder: a unit square, whose solid angle from any point is closed form.

#include "projection.h"

#include <gtest/gtest.h>

#include <cmath>

#include "haze/format/field.h"
#include "haze/format/sh.h"
#include "haze/scene/ray_tracer.h"

namespace haze::bake {
namespace {

constexpr double kSqrtFourPi = haze::sh::kSqrt4Pi;

/// Solid angle of triangle (a, b, c) seen from the origin (Van Oosterom and
/// Strackee 1983, eq. 8).
double triangleSolidAngle(const Vec3& a, const Vec3& b, const Vec3& c) {
    const double la = length(a), lb = length(b), lc = length(c);
    const double numerator = std::abs(dot(a, cross(b, c)));
    const double denominator = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
    return 2 * std::atan2(numerator, denominator);
}

struct SquareOof {
    scene::RayTracer tracer;
    ProjectionTarget target;
    Field field;

    SquareOof() {
        // The square [-0.5, 0.5]² in z = 0, two triangles.
        target.positions = {{-0.5, -0.5, 0}, {0.5, -0.5, 0}, {0.5, 0.5, 0}, {-0.5, 0.5, 0}};
        target.triangles = {{0, 1, 2}, {0, 2, 3}};
        target.triangleEmission.assign(2, Vec3{});
        target.triangleDoubleSided.assign(2, 0);
        target.centre = {0, 0, 0};
        target.radius = std::sqrt(0.5);
        tracer.addMesh(0, target.positions, target.triangles);
        tracer.commit();
        target.tracer = &tracer;
        field.kind = FieldKind::ObjectOcclusion;
        field.shOrder = 4;
        field.layout.centre = target.centre;
        field.layout.boundingRadius = target.radius;
        field.layout.nShells = 3, field.layout.nTheta = 5, field.layout.nPhi = 4;
        field.layout.rMin = 0.9, field.layout.rMax = 4;
        field.allocate();
    }

    /// DC of V = 1 − occlusion at sample (i, j, k): √(4π) − Ω / √(4π).
    double exactDc(int i, int j, int k) const {
        const Vec3 point = field.layout.samplePosition(i, j, k);
        const Vec3* v = target.positions.data();
        const double solidAngle = triangleSolidAngle(v[0] - point, v[1] - point, v[2] - point) +
                                  triangleSolidAngle(v[0] - point, v[2] - point, v[3] - point);
        return kSqrtFourPi - solidAngle / kSqrtFourPi;
    }
};

void checkEstimator(OofEstimator estimator, const char* name) {
    SquareOof square;
    ProjectionStatistics statistics;
    ASSERT_TRUE(projectField(square.field, square.target, 4096, 0.0, 2, {}, nullptr, statistics, 1, estimator));
    const ShellLayout& layout = square.field.layout;
    double dcSquared = 0;
    for (int i = 0; i < layout.nShells; ++i)
        for (int j = 0; j < layout.nTheta; ++j)
            for (int k = 0; k < layout.nPhi; ++k) dcSquared += std::pow(square.field.sample(i, j, k)[0], 2);
    // The recorded noise is the RMS over all coefficients of all samples
    // relative to the RMS DC: a per-coefficient 1σ bound on average.
    const double sigma = statistics.relativeNoise * std::sqrt(dcSquared / double(layout.sampleCount()));
    EXPECT_GT(statistics.relativeNoise, 0) << name;
    for (int i = 0; i < layout.nShells; ++i)
        for (int j = 0; j < layout.nTheta; ++j)
            for (int k = 0; k < layout.nPhi; ++k) {
                const double got = square.field.sample(i, j, k)[0], exact = square.exactDc(i, j, k);
                EXPECT_NEAR(got, exact, 6 * sigma + 1e-6)
                    << name << " sample (" << i << "," << j << "," << k << ") qmc: " << got << ", closed-form: " << exact;
            }
}

TEST(Projection, ConeOcclusionOofMatchesSquareSolidAngle) { checkEstimator(OofEstimator::ConeOcclusion, "cone"); }
TEST(Projection, MisOofMatchesSquareSolidAngle) { checkEstimator(OofEstimator::Mis, "mis"); }

TEST(Projection, OofEstimatorsAgreeWithinTheirNoise) {
    SquareOof a, b;
    ProjectionStatistics sa, sb;
    ASSERT_TRUE(projectField(a.field, a.target, 4096, 0.0, 1, {}, nullptr, sa, 1, OofEstimator::ConeOcclusion));
    ASSERT_TRUE(projectField(b.field, b.target, 4096, 0.0, 1, {}, nullptr, sb, 1, OofEstimator::Mis));
    double dcSquared = 0;
    for (std::size_t s = 0; s < a.field.layout.sampleCount(); ++s)
        dcSquared += std::pow(a.field.coefficients[s * std::size_t(a.field.sampleStride())], 2);
    const double rmsDc = std::sqrt(dcSquared / double(a.field.layout.sampleCount()));
    const double sigma = std::hypot(sa.relativeNoise, sb.relativeNoise) * rmsDc;
    for (std::size_t c = 0; c < a.field.coefficients.size(); ++c)
        ASSERT_NEAR(a.field.coefficients[c], b.field.coefficients[c], 6 * sigma + 1e-6)
            << "coefficient " << c << " cone: " << a.field.coefficients[c] << ", mis: " << b.field.coefficients[c];
}

} // namespace
} // namespace haze::bake
