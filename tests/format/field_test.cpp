#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <cstring>
#include <limits>

#include "format/field_fixtures.h"
#include "haze/format/error.h"
#include "haze/format/field.h"
#include "haze/format/sh.h"

namespace haze {
namespace {

using testing::latticePoint;
using testing::makeField;
using testing::wiggle;

constexpr double kPi = 3.14159265358979323846;

bool sameBits(float a, float b) { return std::memcmp(&a, &b, sizeof a) == 0; }

TEST(FieldKind, NamesRoundTrip) {
    EXPECT_EQ(toString(FieldKind::SourceRadiance), "srf");
    EXPECT_EQ(toString(FieldKind::ObjectOcclusion), "oof");
    EXPECT_EQ(parseFieldKind("srf", "x"), FieldKind::SourceRadiance);
    EXPECT_EQ(parseFieldKind("oof", "x"), FieldKind::ObjectOcclusion);
    try {
        parseFieldKind("OOF", "a.vdb: metadata haze:kind");
        FAIL();
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "a.vdb: metadata haze:kind: unknown field kind \"OOF\" (expected \"srf\" or \"oof\")");
    }
}

TEST(ShellLayout, RadiiAndDirectionsFollowTheSpec) {
    ShellLayout g;
    g.centre = Vec3(1, 2, 3);
    g.nShells = 5;
    g.nTheta = 4;
    g.nPhi = 8;
    g.rMin = 0.5;
    g.rMax = 8;
    EXPECT_EQ(g.shellRadius(0), 0.5);
    EXPECT_EQ(g.shellRadius(4), 8.0);
    EXPECT_NEAR(g.shellRadius(1), 1.0, 1e-15);
    EXPECT_NEAR(g.shellRadius(2), 2.0, 1e-15);
    // θ_0 = π/8 from +Y; φ_0 = π/8 from +Z toward +X.
    const Vec3 d = g.direction(0, 0);
    EXPECT_NEAR(d.y, std::cos(kPi / 8), 1e-15);
    EXPECT_NEAR(d.x, std::sin(kPi / 8) * std::sin(kPi / 8), 1e-15);
    EXPECT_NEAR(d.z, std::sin(kPi / 8) * std::cos(kPi / 8), 1e-15);
    // φ_2 = 5π/8: past +X (x > 0, z < 0).
    EXPECT_GT(g.direction(1, 2).x, 0);
    EXPECT_LT(g.direction(1, 2).z, 0);
    const Vec3 p = g.samplePosition(2, 1, 3);
    EXPECT_NEAR(length(p - g.centre), 2.0, 1e-14);
    EXPECT_EQ(g.sampleCount(), 160u);
    EXPECT_EQ(g.sampleIndex(1, 2, 3), (1u * 4 + 2) * 8 + 3);
    EXPECT_NO_THROW(g.check("t"));
}

TEST(ShellLayout, CheckRejectsBadNumbers) {
    auto expectMessage = [](ShellLayout g, const std::string& fragment) {
        try {
            g.check("f.oof.vdb");
            ADD_FAILURE() << "accepted, expected: " << fragment;
        } catch (const Error& e) {
            EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
            EXPECT_EQ(std::string(e.what()).rfind("f.oof.vdb: ", 0), 0u) << e.what();
        }
    };
    const ShellLayout ok = haze::test::shellLayout(Vec3(), 0, 2, 1, 1, 1, 2);
    EXPECT_NO_THROW(ok.check("x"));
    const double inf = std::numeric_limits<double>::infinity();
    const std::pair<std::function<void(ShellLayout&)>, const char*> cases[] = {
        {[](ShellLayout& g) { g.nShells = 1; }, "n_shells = 1 outside [2, 1024]"},
        {[](ShellLayout& g) { g.nShells = 1025; }, "n_shells = 1025"},
        {[](ShellLayout& g) { g.nTheta = 0; }, "n_theta = 0 outside [1, 1024]"},
        {[](ShellLayout& g) { g.nPhi = 2049; }, "n_phi = 2049 outside [1, 2048]"},
        {[](ShellLayout& g) { g.rMin = 0; }, "r_min"},
        {[](ShellLayout& g) { g.rMax = 1; }, "r_max"},
        {[inf](ShellLayout& g) { g.rMax = inf; }, "r_max"},
        {[](ShellLayout& g) { g.centre.x = std::nan(""); }, "centre"},
        {[](ShellLayout& g) { g.boundingRadius = -1; }, "bounding_radius"},
    };
    for (const auto& [change, fragment] : cases) {
        ShellLayout g = ok;
        change(g);
        expectMessage(g, fragment);
    }
}

TEST(FieldEvaluate, SamplePointsReturnStoredValuesExactly) {
    for (FieldKind kind : {FieldKind::SourceRadiance, FieldKind::ObjectOcclusion}) {
        const Field f = makeField(kind, 3, 4, 5, 7, wiggle);
        std::vector<float> out(std::size_t(f.sampleStride()));
        for (int i = 0; i < 4; ++i)
            for (int j = 0; j < 5; ++j)
                for (int k = 0; k < 7; ++k) {
                    const auto region = f.evaluate(f.layout.samplePosition(i, j, k), out.data());
                    EXPECT_EQ(region, Field::Region::Shells);
                    const float* stored = f.sample(i, j, k);
                    for (int n = 0; n < f.sampleStride(); ++n)
                        ASSERT_TRUE(sameBits(out[n], stored[n]))
                            << "sample (" << i << "," << j << "," << k << ") float " << n << ": " << out[n]
                            << " vs stored " << stored[n];
                }
    }
}

/// A multilinear function of the lattice coordinates (s, u, v) is reproduced
/// exactly by trilinear interpolation, so any point between samples checks the
/// weights along every axis.
double multilinear(double s, double u, double v, int c, int n) {
    return 1 + 0.5 * s + 0.25 * u - 0.125 * v + 0.0625 * s * u - 0.03 * u * v + 0.01 * s * u * v + c + 0.1 * n;
}

TEST(FieldEvaluate, InterpolatesLinearlyInLogRadiusThetaAndPhi) {
    const Field f = makeField(FieldKind::SourceRadiance, 2, 4, 6, 8, [](int i, int j, int k, int c, int n) {
        return float(multilinear(i, j, k, c, n));
    });
    std::vector<float> out(std::size_t(f.sampleStride()));
    const double coords[][3] = {{0.5, 0.5, 0.5}, {1.25, 2.75, 3.1}, {2.9, 4.99, 6.5}, {0.01, 0.3, 0.0},
                                {3.0, 1.5, 6.99}, {1.7, 0, 2.2}};
    for (const auto& c3 : coords) {
        const Vec3 p = latticePoint(f.layout, c3[0], c3[1], c3[2]);
        ASSERT_EQ(f.evaluate(p, out.data()), Field::Region::Shells);
        for (int c = 0; c < 3; ++c)
            for (int n = 0; n < 4; ++n)
                EXPECT_NEAR(out[c * 4 + n], multilinear(c3[0], c3[1], c3[2], c, n), 2e-6)
                    << "at (s,u,v) = (" << c3[0] << "," << c3[1] << "," << c3[2] << ") channel " << c;
    }
}

TEST(FieldEvaluate, PhiWrapsBetweenLastAndFirstColumn) {
    const int nPhi = 8;
    const Field f = makeField(FieldKind::ObjectOcclusion, 1, 3, 4, nPhi,
                              [](int i, int j, int k, int, int) { return float(10 * k + j + 100 * i); });
    float out = 0;
    // v = 7.25: a quarter of the way from column 7 to column 0.
    f.evaluate(latticePoint(f.layout, 1, 2, 7.25), &out);
    EXPECT_NEAR(out, 0.75 * (70 + 2 + 100) + 0.25 * (0 + 2 + 100), 1e-4);
    // v = −0.25 is the same azimuth as v = 7.75.
    f.evaluate(latticePoint(f.layout, 1, 2, -0.25), &out);
    EXPECT_NEAR(out, 0.25 * (70 + 2 + 100) + 0.75 * (0 + 2 + 100), 1e-4);
}

TEST(FieldEvaluate, ThetaClampsAtThePoles) {
    const Field f = makeField(FieldKind::ObjectOcclusion, 1, 3, 4, 8,
                              [](int i, int j, int k, int, int) { return float(10 * j + k + 100 * i); });
    float out = 0;
    // u < 0 (closer to +Y than row 0) and u > nTheta − 1 read the first / last row.
    f.evaluate(latticePoint(f.layout, 1, -0.4, 3), &out);
    EXPECT_NEAR(out, 100 + 0 + 3, 1e-4);
    f.evaluate(latticePoint(f.layout, 1, 3.45, 5), &out);
    EXPECT_NEAR(out, 100 + 30 + 5, 1e-4);
    // Exactly on the +Y axis: row 0, φ = 0 lies halfway between columns 7 and 0.
    f.evaluate(f.layout.centre + Vec3(0, f.layout.shellRadius(1), 0), &out);
    EXPECT_NEAR(out, 100 + 0.5 * 7 + 0.5 * 0, 1e-4);
}

TEST(FieldEvaluate, InsideRMinClampsToShellZero) {
    const Field f = makeField(FieldKind::SourceRadiance, 2, 3, 4, 6, wiggle);
    std::vector<float> inner(12), shell0(12);
    const Vec3 onShell0 = f.layout.samplePosition(0, 2, 3);
    const Vec3 inside = f.layout.centre + (onShell0 - f.layout.centre) * 0.3;
    EXPECT_EQ(f.evaluate(inside, inner.data()), Field::Region::InsideRMin);
    f.evaluate(onShell0, shell0.data());
    for (int n = 0; n < 12; ++n) EXPECT_TRUE(sameBits(inner[n], shell0[n])) << n;
    // The centre itself has no direction but must give finite values.
    EXPECT_EQ(f.evaluate(f.layout.centre, inner.data()), Field::Region::InsideRMin);
    for (float x : inner) EXPECT_TRUE(std::isfinite(x));
}

TEST(FieldEvaluate, OutsideRMaxSrfIsZeroAndOofUnoccluded) {
    const Field srf = makeField(FieldKind::SourceRadiance, 3, 3, 4, 6, wiggle);
    const Field oof = makeField(FieldKind::ObjectOcclusion, 3, 3, 4, 6, wiggle);
    const Vec3 far = srf.layout.centre + Vec3(0.3, -0.2, 1).operator*(srf.layout.rMax);
    std::vector<float> out(27, 1.0f);
    EXPECT_EQ(srf.evaluate(far, out.data()), Field::Region::OutsideRMax);
    for (float x : out) EXPECT_EQ(x, 0.0f);
    EXPECT_EQ(oof.evaluate(far, out.data()), Field::Region::OutsideRMax);
    EXPECT_FLOAT_EQ(out[0], 3.5449077f);
    for (int n = 1; n < 9; ++n) EXPECT_EQ(out[n], 0.0f);
}

/// λ_l = 2π ∫_{cos α}^{1} P_l(t) dt by 20-point Gauss–Legendre quadrature (exact
/// for the polynomial P_l, l < 40): an independent route to the closed form.
double capEigenvalue(int l, double cosAlpha) {
    static const double x[10] = {0.0765265211334973, 0.2277858511416451, 0.3737060887154195, 0.5108670019508271,
                                 0.6360536807265150, 0.7463319064601508, 0.8391169718222188, 0.9122344282513258,
                                 0.9639719272779138, 0.9931285991850949};
    static const double w[10] = {0.1527533871307258, 0.1491729864726037, 0.1420961093183819, 0.1316886384491765,
                                 0.1181945319615182, 0.1019301198172403, 0.0832767415767047, 0.0626720483341094,
                                 0.0406014298003862, 0.0176140071391533};
    auto legendre = [](int l, double t) {
        double p0 = 1, p1 = t;
        if (l == 0) return p0;
        for (int k = 1; k < l; ++k) {
            const double p2 = ((2 * k + 1) * t * p1 - k * p0) / (k + 1);
            p0 = p1;
            p1 = p2;
        }
        return p1;
    };
    const double half = (1 - cosAlpha) / 2, mid = (1 + cosAlpha) / 2;
    double sum = 0;
    for (int q = 0; q < 10; ++q)
        sum += w[q] * (legendre(l, mid + half * x[q]) + legendre(l, mid - half * x[q]));
    return 2 * kPi * half * sum;
}

TEST(FieldEvaluate, FarFieldCapMatchesTheAnalyticSphere) {
    const int order = 5;
    Field oof = makeField(FieldKind::ObjectOcclusion, order, 3, 4, 6, wiggle);
    oof.metadata.farField = FarField::Cap;
    oof.metadata.farFieldRadius = 2.0;
    ASSERT_TRUE(validate(oof).empty());
    const Vec3 offset = normalize(Vec3(0.6, 0.3, -0.74)) * 20.0;
    const Vec3 point = oof.layout.centre + offset;
    std::vector<float> out(25);
    ASSERT_EQ(oof.evaluate(point, out.data()), Field::Region::OutsideRMax);

    const double sinAlpha = 2.0 / 20.0, cosAlpha = std::sqrt(1 - sinAlpha * sinAlpha);
    const Vec3 axis = normalize(-offset); // toward the centre
    // Bands 0 and 1 in closed form with the constants of format/SPEC.md §3:
    // c0 = √(4π) − √π(1 − cos α), c_1m = −π sin²α · y_1m(axis).
    EXPECT_NEAR(out[0], std::sqrt(4 * kPi) - std::sqrt(kPi) * (1 - cosAlpha), 1e-6);
    const double c1 = 0.48860251 * kPi * sinAlpha * sinAlpha;
    EXPECT_NEAR(out[1], -(-c1 * axis.y), 1e-6);
    EXPECT_NEAR(out[2], -(c1 * axis.z), 1e-6);
    EXPECT_NEAR(out[3], -(-c1 * axis.x), 1e-6);
    // Every band against quadrature of λ_l times the basis.
    double y[25];
    sh::evaluateBasis(order, axis.x, axis.y, axis.z, y);
    for (int l = 0; l < order; ++l)
        for (int m = -l; m <= l; ++m) {
            const int i = l * (l + 1) + m;
            const double expected = (i == 0 ? std::sqrt(4 * kPi) : 0.0) - capEigenvalue(l, cosAlpha) * y[i];
            EXPECT_NEAR(out[i], expected, 2e-6) << "l=" << l << " m=" << m << " quadrature: " << expected
                                                << ", evaluate: " << out[i];
        }
}

TEST(Validate, AcceptsAGoodField) {
    EXPECT_TRUE(validate(makeField(FieldKind::SourceRadiance, 4, 3, 2, 4, wiggle)).empty());
    EXPECT_TRUE(validate(makeField(FieldKind::ObjectOcclusion, 1, 2, 1, 1, wiggle)).empty());
}

TEST(Validate, ReportsNonFiniteCoefficientsWithTheirSample) {
    Field f = makeField(FieldKind::SourceRadiance, 2, 3, 2, 4, wiggle);
    f.sample(2, 1, 3)[1 * 4 + 2] = std::nanf(""); // channel 1 (green), coefficient 2
    const auto issues = validate(f);
    ASSERT_EQ(issues.size(), 1u);
    EXPECT_EQ(issues[0].where, "sample (2,1,3) channel 1 coefficient 2");
    EXPECT_EQ(issues[0].message, "non-finite coefficient (NaN)");
    // Many bad values: the first five, then a total.
    for (float& x : f.coefficients) x = std::numeric_limits<float>::infinity();
    const auto many = validate(f);
    ASSERT_EQ(many.size(), 6u);
    EXPECT_EQ(many[0].where, "sample (0,0,0) channel 0 coefficient 0");
    EXPECT_EQ(many[0].message, "non-finite coefficient (inf)");
    EXPECT_EQ(many[5].message, std::to_string(f.coefficients.size()) + " non-finite coefficients in total");
}

TEST(Validate, ReportsWrongSizesAndOrders) {
    Field f = makeField(FieldKind::ObjectOcclusion, 2, 3, 2, 4, wiggle);
    f.coefficients.pop_back();
    auto issues = validate(f);
    ASSERT_EQ(issues.size(), 1u);
    EXPECT_EQ(issues[0].where, "coefficients");
    EXPECT_EQ(issues[0].message, "holds 95 floats, layout needs 96 (24 samples × 4)");
    f = makeField(FieldKind::ObjectOcclusion, 2, 3, 2, 4, wiggle);
    f.shOrder = 9;
    issues = validate(f);
    ASSERT_FALSE(issues.empty());
    EXPECT_EQ(issues[0].where, "metadata haze:sh_order");
    f = makeField(FieldKind::ObjectOcclusion, 2, 3, 2, 4, wiggle);
    f.layout.rMax = 0.1;
    issues = validate(f);
    ASSERT_EQ(issues.size(), 1u);
    EXPECT_EQ(issues[0].where, "layout");
}

TEST(Validate, ReportsMissingAndBadMetadata) {
    Field f = makeField(FieldKind::ObjectOcclusion, 2, 3, 2, 4, wiggle);
    f.metadata.generator.clear();
    f.metadata.nodeName.clear();
    f.metadata.sourceMeshHash.clear();
    f.metadata.sigmaT = 0.1; // an OOF has no σt
    f.metadata.worldFromObject.translation.y = std::nan("");
    const auto issues = validate(f);
    std::vector<std::string> where;
    for (const auto& i : issues) where.push_back(i.where);
    // In the order of the metadata key table (format/src/metadata_keys.cpp).
    EXPECT_EQ(where, (std::vector<std::string>{"metadata haze:generator", "metadata haze:node_name",
                                               "metadata haze:source_mesh_hash", "metadata haze:world_from_object",
                                               "metadata haze:sigma_t"}));
    Field s = makeField(FieldKind::SourceRadiance, 2, 3, 2, 4, wiggle);
    s.metadata.sigmaT = -1;
    ASSERT_EQ(validate(s).size(), 1u);
    EXPECT_EQ(validate(s)[0].where, "metadata haze:sigma_t");
    s.metadata.sigmaT = 0.2;
    s.metadata.farField = FarField::Cap; // SRFs have no far-field model
    s.metadata.farFieldRadius = 1;
    ASSERT_EQ(validate(s).size(), 1u);
    EXPECT_EQ(validate(s)[0].where, "metadata haze:far_field");
}

} // namespace
} // namespace haze
