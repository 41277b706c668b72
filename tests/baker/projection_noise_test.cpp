// haze:projection_noise means the same for every estimator (format/SPEC.md
// §6.2): the recorded estimate of the worst shell's RMS projection error
// over its RMS DC term is within a factor 2 of the true one, measured
// against a reference far more accurate than the estimators: exact
// projections (planar and convex occluders), quadrature over the emitters'
// areas written in the test, or, for the example's table, silhouette cells
// at leaves 50 times smaller (whose own agreement with Monte Carlo is part
// of the check).

#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "bake_fixtures.h"
#include "estimator_oracles.h"
#include "estimator_plan.h"
#include "haze/format/error.h"
#include "haze/scene/repair.h"
#include "srf_quadrature.h"

namespace haze::bake {
namespace {

using test::OwnedTarget;

struct Candidate {
    std::string name;
    ProjectionPlan plan;
};

ProjectionPlan monteCarlo(int rays, OofEstimator oof = OofEstimator::ConeOcclusion) {
    ProjectionPlan p;
    p.raysPerSample = rays;
    p.oofEstimator = oof;
    return p;
}

/// The quadrature estimator's plan as the automatic mode chooses it for `target`.
ProjectionPlan quadraturePlan(Field field, const ProjectionTarget& target, double sigmaT,
                              double noiseTarget) {
    BakeParameters p;
    p.estimator = Estimator::Quadrature;
    p.noiseTarget = noiseTarget;
    return planProjection(field, target, p, sigmaT, 2, nullptr, "test").plan;
}

void checkRecordedNoise(const Field& layoutOf, const ProjectionTarget& target, double sigmaT,
                        const std::vector<double>& reference, const std::vector<Candidate>& candidates,
                        const std::string& what) {
    for (const Candidate& c : candidates) {
        Field field = layoutOf;
        ProjectionStatistics statistics;
        ASSERT_TRUE(projectField(field, target, c.plan, sigmaT, 2, {}, nullptr, statistics));
        const auto truth = test::shellErrors(field, reference);
        std::printf("%s, %s: recorded noise %.3g, true error %.3g (per shell recorded/true:", what.c_str(),
                    c.name.c_str(), statistics.relativeNoise, test::largest(truth));
        for (std::size_t i = 0; i < truth.size(); ++i)
            std::printf(" %.2g/%.2g", statistics.shellNoise[i], truth[i]);
        std::printf(")\n");
        EXPECT_LE(statistics.relativeNoise, 2 * test::largest(truth)) << what << ", " << c.name;
        EXPECT_GE(statistics.relativeNoise, 0.5 * test::largest(truth)) << what << ", " << c.name;
    }
}

OwnedTarget icosphereTarget(int level, Vec3 emission) {
    const scene::Object ball = haze::test::icosphere("Ball", {0.3, 1.0, -0.2}, 1.0, level, nullptr);
    std::vector<Vec3> positions;
    for (const Vec3& p : ball.positions)
        positions.push_back(p + ball.worldFromObject.translation);
    return OwnedTarget(positions, ball.triangles, emission, false);
}

TEST(ProjectionNoise, SphereOccluderEveryEstimatorRecordsItsTrueError) {
    const OwnedTarget sphere = icosphereTarget(3, {});
    const Field layout = test::makeField(sphere.target, FieldKind::ObjectOcclusion, 4, 12, 16, 1.5, 6);
    std::vector<double> reference(layout.coefficients.size());
    for (std::size_t s = 0; s < layout.layout.sampleCount(); ++s) {
        const int k = int(s % 16), j = int(s / 16 % 12), i = int(s / 192);
        const auto v = test::exactOof(sphere.target, layout.layout.samplePosition(i, j, k), 4, true);
        std::copy(v.begin(), v.end(), reference.begin() + std::ptrdiff_t(s * 16));
    }
    checkRecordedNoise(layout, sphere.target, 0.0, reference,
                       {{"monte-carlo-cone 2048", monteCarlo(2048)},
                        {"monte-carlo-mis 2048", monteCarlo(2048, OofEstimator::Mis)},
                        {"silhouette-cells at 1e-3", quadraturePlan(layout, sphere.target, 0.0, 1e-3)},
                        {"silhouette-cells at 1e-4", quadraturePlan(layout, sphere.target, 0.0, 1e-4)}},
                       "sphere OOF");
}

void checkSphereEmitter(double sigmaT) {
    const OwnedTarget sphere = icosphereTarget(2, {2.0, 1.0, 0.5});
    const Field layout = test::makeField(sphere.target, FieldKind::SourceRadiance, 4, 12, 16, 1.5, 6);
    // The reference: quadrature over every front face's area (16 × 16
    // points per face, 1e-10 of DC against 8 × 8 at these distances).
    std::vector<double> reference(layout.coefficients.size());
    for (std::size_t s = 0; s < layout.layout.sampleCount(); ++s) {
        const int k = int(s % 16), j = int(s / 16 % 12), i = int(s / 192);
        const auto v = test::areaSrf(sphere.target, layout.layout.samplePosition(i, j, k), sigmaT, 4, 2);
        std::copy(v.begin(), v.end(), reference.begin() + std::ptrdiff_t(s * 48));
    }
    checkRecordedNoise(layout, sphere.target, sigmaT, reference,
                       {{"monte-carlo-mis 2048", monteCarlo(2048)},
                        {"quadrature at 1e-3", quadraturePlan(layout, sphere.target, sigmaT, 1e-3)},
                        {"quadrature at 1e-5", quadraturePlan(layout, sphere.target, sigmaT, 1e-5)}},
                       "sphere SRF, σt " + std::to_string(sigmaT));
}

TEST(ProjectionNoise, SphereEmitterInFogEveryEstimatorRecordsItsTrueError) {
    checkSphereEmitter(0.4);
}
TEST(ProjectionNoise, SphereEmitterInClearMediumEveryEstimatorRecordsItsTrueError) {
    checkSphereEmitter(0.0);
}

/// One object of the example scene, repaired and in world space as the bake prepares it.
OwnedTarget exampleObject(const scene::Scene& scene, const std::string& name) {
    for (const scene::Object& o : scene.objects) {
        if (o.name != name)
            continue;
        scene::Object repaired = o;
        scene::repairObject(repaired, scene.sourcePath);
        const std::uint32_t material = repaired.triangleMaterials.at(0);
        return OwnedTarget(scene::worldPositions(repaired), repaired.triangles,
                           scene.materials.at(material).emission, scene.materials.at(material).doubleSided);
    }
    throw Error("no object " + name);
}

TEST(ProjectionNoise, ExampleSceneEveryEstimatorRecordsItsTrueError) {
    const scene::Scene scene = scene::loadScene(std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf");
    const double sigmaT = *scene.medium.sigmaT;
    for (const std::string name : {"Floor", "Table", "AreaLight"}) {
        const OwnedTarget object = exampleObject(scene, name);
        const ProjectionTarget& target = object.target;
        const Field oof = test::makeField(target, FieldKind::ObjectOcclusion, 4, 12, 16, 0.2 * target.radius,
                                          8 * target.radius);
        std::vector<double> reference(oof.coefficients.size());
        if (name == "Table") {
            // Not planar or convex: silhouette cells with leaves of 1e-3 rad
            // (recorded noise ~3e-7, below every estimator here by 1e3).
            Field fine = oof;
            ProjectionPlan plan;
            plan.method = ProjectionPlan::Method::Quadrature;
            plan.shellLeafSize.assign(4, 1e-3);
            ProjectionStatistics statistics;
            ASSERT_TRUE(projectField(fine, target, plan, 0.0, 2, {}, nullptr, statistics));
            ASSERT_LT(statistics.relativeNoise, 1e-5);
            reference.assign(fine.coefficients.begin(), fine.coefficients.end());
        } else {
            for (std::size_t s = 0; s < oof.layout.sampleCount(); ++s) {
                const int k = int(s % 16), j = int(s / 16 % 12), i = int(s / 192);
                const auto v = test::exactOof(target, oof.layout.samplePosition(i, j, k), 4, false);
                std::copy(v.begin(), v.end(), reference.begin() + std::ptrdiff_t(s * 16));
            }
        }
        checkRecordedNoise(oof, target, 0.0, reference,
                           {{"monte-carlo-cone 2048", monteCarlo(2048)},
                            {"silhouette-cells at 1e-3", quadraturePlan(oof, target, 0.0, 1e-3)}},
                           "example " + name + " OOF");
        if (name != "AreaLight")
            continue;
        // The light's SRF (shells from 0.2 R, the near field of the panel):
        // the reference is the quadrature at its highest order, whose
        // agreement with quadrature over the area is checked where that
        // converges (quadrature_estimators_test.cpp).
        const Field srf =
            test::makeField(target, FieldKind::SourceRadiance, 4, 12, 16, 0.2 * target.radius, 6);
        const EmitterFaces faces(target);
        SrfQuadrature exact(faces, object.tracer, 4, sigmaT, 2.0, kMaxGaussPoints);
        std::vector<double> srfReference(srf.coefficients.size());
        for (std::size_t s = 0; s < srf.layout.sampleCount(); ++s) {
            const int k = int(s % 16), j = int(s / 16 % 12), i = int(s / 192);
            std::array<double, 48> values{}, error{};
            QuadratureCounters counters;
            exact.project(srf.layout.samplePosition(i, j, k), 0.0, values.data(), error.data(), counters);
            std::copy(values.begin(), values.end(), srfReference.begin() + std::ptrdiff_t(s * 48));
        }
        checkRecordedNoise(srf, target, sigmaT, srfReference,
                           {{"monte-carlo-mis 2048", monteCarlo(2048)},
                            {"quadrature at 1e-3", quadraturePlan(srf, target, sigmaT, 1e-3)}},
                           "example AreaLight SRF");
    }
}

} // namespace
} // namespace haze::bake
