// Tests for sh_rotation.cpp: SH rotation by the Ivanic–Ruedenberg recurrence.
#include <gtest/gtest.h>

#include <cfloat>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/sh.h"
#include "sh_test_util.h"

namespace haze::sh {
namespace {

// Rodrigues' formula: rotation by `angle` (radians, right-handed) about `axis`.
Mat3 axisAngle(Vec3 axis, double angle) {
    axis = normalize(axis);
    const double c = std::cos(angle), s = std::sin(angle), t = 1 - c;
    Mat3 r;
    r.m = {{{t * axis.x * axis.x + c, t * axis.x * axis.y - s * axis.z, t * axis.x * axis.z + s * axis.y},
            {t * axis.x * axis.y + s * axis.z, t * axis.y * axis.y + c, t * axis.y * axis.z - s * axis.x},
            {t * axis.x * axis.z - s * axis.y, t * axis.y * axis.z + s * axis.x, t * axis.z * axis.z + c}}};
    return r;
}

Mat3 randomRotation(std::mt19937& rng) {
    std::normal_distribution<double> normal;
    std::uniform_real_distribution<double> angle(-3.14159, 3.14159);
    return axisAngle(Vec3(normal(rng), normal(rng), normal(rng)), angle(rng));
}

using test::randomCoefficients;

std::vector<Mat3> testRotations() {
    std::mt19937 rng(11);
    return {axisAngle({1, 0, 0}, 0.7),  axisAngle({0, 1, 0}, -1.3), axisAngle({0, 0, 1}, 2.1),
            axisAngle({1, 2, 3}, 0.9),  axisAngle({0, 0, 1}, 3.14159265358979), randomRotation(rng),
            randomRotation(rng),        randomRotation(rng)};
}

TEST(ShRotation, MatchesReprojectionOfRotatedFunction) {
    // g(ω) = f(Rᵀω) is band-limited like f; g·y_i has degree ≤ 14 at L = 8,
    // so the GL rule (9, 16) projects it exactly (rounding only).
    const int order = kMaxOrder, count = coefficientCount(order);
    const std::vector<double> f = randomCoefficients(order, 21);
    const QuadratureRule rule = gaussLegendreRule(9, 16);
    int which = 0;
    for (const Mat3& r : testRotations()) {
        const Mat3 inverse = r.transposed();
        const std::vector<double> expected =
            project(order, rule, [&](const Vec3& d) { return reconstruct(order, f.data(), inverse * d); });
        std::vector<double> actual(static_cast<size_t>(count));
        Rotation(order, r).apply(f.data(), actual.data());
        for (int i = 0; i < count; ++i)
            EXPECT_NEAR(actual[static_cast<size_t>(i)], expected[static_cast<size_t>(i)], 1e-10)
                << "rotation " << which << " i " << i << " quadrature: " << expected[static_cast<size_t>(i)]
                << ", rotated: " << actual[static_cast<size_t>(i)];
        ++which;
    }
}

TEST(ShRotation, EveryOrderMatchesPointEvaluation) {
    // g(ω) = f(Rᵀω) pointwise, for every order (checks the truncated builds).
    std::mt19937 rng(12);
    for (int order = 1; order <= kMaxOrder; ++order) {
        const std::vector<double> f = randomCoefficients(order, 30 + order);
        const Mat3 r = randomRotation(rng);
        std::vector<double> g(f.size());
        Rotation(order, r).apply(f.data(), g.data());
        for (const Vec3& d : {normalize(Vec3(1, 2, 3)), normalize(Vec3(-2, 0.5, 1)), Vec3(0, 0, 1)}) {
            const double expected = reconstruct(order, f.data(), r.transposed() * d);
            const double actual = reconstruct(order, g.data(), d);
            EXPECT_NEAR(actual, expected, 1e-12) << "order " << order << " f(R^T w): " << expected
                                                 << ", rotated coefficients: " << actual;
        }
    }
}

TEST(ShRotation, BandOneIsSignedPermutationOfR) {
    // (y1, y2, y3) = c (−y, z, −x) ⇒ M = P R Pᵀ (derivation in sh_rotation.cpp).
    std::mt19937 rng(13);
    const Mat3 r = randomRotation(rng);
    const auto& m = r.m;
    const double expected[9] = {m[1][1], -m[1][2], m[1][0], -m[2][1], m[2][2], -m[2][0], m[0][1], -m[0][2], m[0][0]};
    const Rotation rotation(2, r);
    const auto band = rotation.bandMatrix(1);
    ASSERT_EQ(band.size(), 9u);
    for (size_t i = 0; i < 9; ++i) EXPECT_EQ(band[i], expected[i]) << "entry " << i;
}

TEST(ShRotation, PreservesBandEnergy) {
    std::mt19937 rng(14);
    const std::vector<double> f = randomCoefficients(kMaxOrder, 22);
    const std::vector<double> before = bandEnergy(kMaxOrder, f.data());
    for (int n = 0; n < 10; ++n) {
        std::vector<double> g(f.size());
        Rotation(kMaxOrder, randomRotation(rng)).apply(f.data(), g.data());
        const std::vector<double> after = bandEnergy(kMaxOrder, g.data());
        for (int l = 0; l < kMaxOrder; ++l)
            EXPECT_NEAR(after[static_cast<size_t>(l)], before[static_cast<size_t>(l)], 1e-12)
                << "band " << l << " before: " << before[static_cast<size_t>(l)]
                << ", after: " << after[static_cast<size_t>(l)];
    }
}

TEST(ShRotation, BandMatricesAreOrthogonal) {
    std::mt19937 rng(15);
    const Rotation rotation(kMaxOrder, randomRotation(rng));
    for (int l = 0; l < kMaxOrder; ++l) {
        const auto m = rotation.bandMatrix(l);
        const int size = 2 * l + 1;
        ASSERT_EQ(m.size(), static_cast<size_t>(size * size));
        for (int i = 0; i < size; ++i)
            for (int j = 0; j < size; ++j) {
                double dotIJ = 0;
                for (int k = 0; k < size; ++k) dotIJ += m[static_cast<size_t>(k * size + i)] * m[static_cast<size_t>(k * size + j)];
                EXPECT_NEAR(dotIJ, i == j ? 1.0 : 0.0, 1e-12) << "band " << l << " (" << i << ", " << j << ")";
            }
    }
}

TEST(ShRotation, CompositionMatchesSequentialApplication) {
    // f∘(R1 R2)⁻¹ = (f∘R2⁻¹)∘R1⁻¹: rotate by R2, then by R1.
    std::mt19937 rng(16);
    const std::vector<double> f = randomCoefficients(kMaxOrder, 23);
    for (int n = 0; n < 5; ++n) {
        const Mat3 r1 = randomRotation(rng), r2 = randomRotation(rng);
        std::vector<double> once(f.size()), step(f.size()), twice(f.size());
        Rotation(kMaxOrder, r1 * r2).apply(f.data(), once.data());
        Rotation(kMaxOrder, r2).apply(f.data(), step.data());
        Rotation(kMaxOrder, r1).apply(step.data(), twice.data());
        for (size_t i = 0; i < f.size(); ++i)
            EXPECT_NEAR(once[i], twice[i], 1e-12) << "i " << i << " composed: " << once[i] << ", sequential: " << twice[i];
    }
}

TEST(ShRotation, IdentityIsIdentity) {
    const Rotation rotation(kMaxOrder, Mat3::identity());
    for (int l = 0; l < kMaxOrder; ++l) {
        const auto m = rotation.bandMatrix(l);
        const int size = 2 * l + 1;
        for (int i = 0; i < size; ++i)
            for (int j = 0; j < size; ++j)
                EXPECT_NEAR(m[static_cast<size_t>(i * size + j)], i == j ? 1.0 : 0.0, 1e-15)
                    << "band " << l << " (" << i << ", " << j << ")";
    }
    const std::vector<double> f = randomCoefficients(kMaxOrder, 24);
    std::vector<double> g(f.size());
    rotation.apply(f.data(), g.data());
    for (size_t i = 0; i < f.size(); ++i) EXPECT_NEAR(g[i], f[i], 1e-15);
}

TEST(ShRotation, FloatApplyMatchesDouble) {
    // The float path widens its input and runs the same double sums, then
    // rounds once: |error| ≤ (ε_float/2) |out|.
    std::mt19937 rng(17);
    const Rotation rotation(kMaxOrder, randomRotation(rng));
    const std::vector<double> f = randomCoefficients(kMaxOrder, 25);
    std::vector<float> ff(f.begin(), f.end()), gf(f.size());
    const std::vector<double> fw(ff.begin(), ff.end());
    std::vector<double> g(f.size());
    rotation.apply(ff.data(), gf.data());
    rotation.apply(fw.data(), g.data());
    for (size_t i = 0; i < f.size(); ++i) EXPECT_NEAR(gf[i], g[i], 0.5 * FLT_EPSILON * std::abs(g[i])) << "i " << i;
}

TEST(ShRotation, RejectsNonRotations) {
    Mat3 scaled;
    scaled.m = {{{2, 0, 0}, {0, 2, 0}, {0, 0, 2}}};
    Mat3 reflection;
    reflection.m = {{{1, 0, 0}, {0, 1, 0}, {0, 0, -1}}};
    Mat3 shear;
    shear.m = {{{1, 0.1, 0}, {0, 1, 0}, {0, 0, 1}}};
    Mat3 notFinite;
    notFinite.m[1][2] = std::nan("");
    Mat3 slightlyOff = axisAngle({1, 1, 0}, 0.4);
    slightlyOff.m[0][0] += 1e-5;

    for (const Mat3& bad : {scaled, reflection, shear, notFinite, slightlyOff}) {
        try {
            Rotation(4, bad);
            ADD_FAILURE() << "expected haze::Error";
        } catch (const Error& e) {
            EXPECT_EQ(std::string(e.what()).rfind("sh::Rotation: ", 0), 0u) << e.what();
        }
    }
    try {
        Rotation(4, reflection);
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "sh::Rotation: matrix has determinant -1 (a reflection, not a proper rotation)");
    }
    try {
        Rotation(4, scaled);
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "sh::Rotation: matrix is not orthonormal (max |R^T R - I| = 3, tolerance 1e-06)");
    }
    // Within the 1e-6 tolerance: accepted.
    Mat3 nearlyOrthonormal = axisAngle({1, 1, 0}, 0.4);
    nearlyOrthonormal.m[0][0] += 1e-7;
    EXPECT_NO_THROW(Rotation(4, nearlyOrthonormal));
    EXPECT_THROW(Rotation(9, Mat3::identity()), Error);
}

TEST(ShRotation, BandMatrixRejectsOutOfRangeBand) {
    const Rotation rotation(3, Mat3::identity());
    EXPECT_EQ(rotation.order(), 3);
    EXPECT_EQ(rotation.bandMatrix(2).size(), 25u);
    try {
        (void)rotation.bandMatrix(3);
        FAIL() << "expected haze::Error";
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "sh::Rotation::bandMatrix: band 3 out of range 0..2");
    }
    EXPECT_THROW((void)rotation.bandMatrix(-1), Error);
}

} // namespace
} // namespace haze::sh
