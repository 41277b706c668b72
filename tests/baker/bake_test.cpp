// The bake against closed forms and independent quadrature (issue 3).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "bake_fixtures.h"
#include "haze/bake/bake.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/sh.h"
#include "haze/format/version.h"

namespace haze {
namespace {

constexpr double kFourPi = 4 * M_PI;

bake::BakeParameters smallLayout(int rays) {
    bake::BakeParameters p;
    p.nShells = 3;
    p.nTheta = 6;
    p.nPhi = 8;
    p.shOrder = 4;
    p.raysPerSample = rays;
    p.rMin = 1.5;
    p.rMax = 6;
    p.repair = false;
    // Lossless: these tests compare baked coefficients with quadrature to
    // tolerances (4σ + 1e-5) at or below the default quantisation's 1e-3 of
    // each shell's DC, so they must see the bake's values, not the storage's.
    p.storageTolerance = 0;
    return p;
}

Field bakeOne(const scene::Scene& scene, const bake::BakeParameters& p, const std::string& name, FieldKind kind) {
    const std::string dir = test::freshDirectory(name);
    const bake::BakeReport report = bake::bake(scene, p, dir);
    for (const bake::AssetRecord& a : report.jobs.at(0).assets)
        if (a.kind == kind) return readField(a.path);
    ADD_FAILURE() << "no asset of that kind";
    return {};
}

/// Coefficients of the cap of half-angle asin(a/r) toward `axis`, times `scale`.
std::vector<double> capCoefficients(int order, double a, double r, const Vec3& axis) {
    const double s = a / r;
    const sh::ZonalKernel cap = sh::capKernel(order, std::sqrt(1 - s * s));
    std::vector<double> out(order * order);
    sh::kernelCoefficients(order, cap, axis, out.data());
    return out;
}

// Largest |y_i| over the sphere for L = 4 is y_30's 0.7463 at the poles; 0.75 bounds it.
constexpr double kMaxBasisL4 = 0.75;

/// The bake's projection is randomised QMC with two independent replicates;
/// the asset records noise = √(Σ‖Δ‖² / Σ DC²) over samples and channels
/// (Δ: half the replicate difference, an unbiased estimate of the error).
/// The RMS error of one coefficient is then noise · √(mean DC² / N).
double coefficientSigma(const Field& f) {
    double dc2 = 0;
    const std::size_t samples = f.layout.sampleCount();
    for (std::size_t s = 0; s < samples; ++s)
        for (int ch = 0; ch < f.channelCount(); ++ch) {
            const double dc = f.coefficients[(s * f.channelCount() + ch) * f.coefficientCount()];
            dc2 += dc * dc;
        }
    return f.metadata.projectionNoise * std::sqrt(dc2 / (samples * f.channelCount()) / f.coefficientCount());
}

/// Errors against a closed form: every value within the geometric bracket
/// plus kSigmas·σ, scaled by how much of the view the object fills at that
/// shell (errors grow with the bounding cone's solid angle; σ is an average
/// over shells), and the RMS error within 2σ plus the bracket: the recorded
/// noise estimate is honest.
struct ErrorBudget {
    static constexpr double kSigmas = 6;
    double sigma, meanCone;
    double sumSquared = 0, bracketSquared = 0, worst = 0;
    long count = 0;
    ErrorBudget(const Field& f, double coneAtShell0) : sigma(coefficientSigma(f)), meanCone(coneAtShell0) {}
    /// `scale`: this channel's radiance over the RMS radiance of the channels (σ is their average).
    double tolerance(double bracket, double cone, double scale = 1) const {
        return bracket + kSigmas * sigma * scale * std::sqrt(std::max(1.0, cone / meanCone)) + 1e-7;
    }
    void add(double error, double bracket, double cone, double scale = 1) {
        sumSquared += error * error;
        bracketSquared += bracket * bracket;
        worst = std::max(worst, std::abs(error) / tolerance(bracket, cone, scale));
        ++count;
    }
    void checkRms(const char* what) const {
        const double rms = std::sqrt(sumSquared / count), allowed = 2 * sigma + std::sqrt(bracketSquared / count);
        std::printf("%s: RMS error %.3g, recorded-noise sigma %.3g, worst error / tolerance %.3f\n", what, rms, sigma,
                    worst);
        EXPECT_LE(rms, allowed) << what << ": RMS error " << rms << " vs recorded noise sigma " << sigma;
    }
};

/// Mean over shells of the bounding cone's solid angle (sphere of radius R).
double meanConeSolidAngle(const ShellLayout& layout, double R) {
    double sum = 0;
    for (int i = 0; i < layout.nShells; ++i) {
        const double r = layout.shellRadius(i);
        sum += r > R ? 2 * M_PI * (1 - std::sqrt(1 - R * R / (r * r))) : 4 * M_PI;
    }
    return sum / layout.nShells;
}

TEST(BakeOof, SphereOccluderMatchesAnalyticCap) {
    double inradius = 0;
    scene::Scene scene;
    scene.sourcePath = "<sphere occluder>";
    scene.materials = {test::grey()};
    scene.objects = {test::icosphere("Ball", {0.5, -0.25, 1}, 1.0, 4, &inradius)};
    const Field field = bakeOne(scene, smallLayout(4096), "oof-sphere", FieldKind::ObjectOcclusion);
    ASSERT_EQ(field.kind, FieldKind::ObjectOcclusion);
    const int n = field.coefficientCount();
    ErrorBudget budget(field, meanConeSolidAngle(field.layout, 1.0));
    for (int i = 0; i < field.layout.nShells; ++i)
        for (int j = 0; j < field.layout.nTheta; ++j)
            for (int k = 0; k < field.layout.nPhi; ++k) {
                const double r = field.layout.shellRadius(i);
                const Vec3 axis = -field.layout.direction(j, k);
                // The mesh lies between its inscribed and circumscribed spheres;
                // the exact answer lies between their caps.
                const auto outer = capCoefficients(4, 1.0, r, axis);
                const auto inner = capCoefficients(4, inradius, r, axis);
                const double cone = 2 * M_PI * (1 - std::sqrt(1 - 1 / (r * r)));
                const float* got = field.sample(i, j, k);
                for (int c = 0; c < n; ++c) {
                    const double unoccluded = c == 0 ? std::sqrt(kFourPi) : 0.0;
                    const double expected = unoccluded - 0.5 * (outer[c] + inner[c]);
                    const double bracket = 0.5 * std::abs(outer[c] - inner[c]);
                    budget.add(got[c] - expected, bracket, cone);
                    ASSERT_NEAR(got[c], expected, budget.tolerance(bracket, cone))
                        << "sample (" << i << "," << j << "," << k << ") coefficient " << c << " baked: " << got[c]
                        << ", closed form: " << expected;
                }
            }
    budget.checkRms("sphere OOF");
    EXPECT_GT(field.metadata.projectionNoise, 0);
    EXPECT_EQ(field.metadata.farField, FarField::Cap);
    // Far-field sphere radius reproduces the mean occlusion at r_max: ~ the sphere itself.
    EXPECT_NEAR(field.metadata.farFieldRadius, 1.0, 0.01);
}

/// 2π ∫_{cos α}^{1} L e^(−σt·d(t)) P_l(t) dt, d(t) = r t − √(a² − r²(1 − t²)): the
/// attenuated cap's Funk–Hecke eigenvalues, by Gauss–Legendre in the
/// variable s = √(t − cos α), which removes the square-root endpoint.
std::vector<double> attenuatedCapKernel(int order, double a, double r, double sigmaT) {
    const double cosAlpha = std::sqrt(1 - (a / r) * (a / r));
    const sh::QuadratureRule rule = sh::gaussLegendreRule(200, 1); // nodes in z = cos θ on [−1, 1]
    std::vector<double> lambda(order, 0.0);
    const double sMax = std::sqrt(1 - cosAlpha);
    for (std::size_t q = 0; q < rule.directions.size(); ++q) {
        const double x = rule.directions[q].z;       // in [−1, 1]
        const double w = rule.weights[q] / (2 * M_PI); // GL weight in z
        const double s = 0.5 * sMax * (x + 1);
        const double t = cosAlpha + s * s;
        const double dtds = 2 * s;
        const double d = r * t - std::sqrt(std::max(0.0, a * a - r * r * (1 - t * t)));
        const double f = std::exp(-sigmaT * d);
        double legendre[sh::kMaxOrder] = {1, t};
        for (int l = 1; l + 1 < order; ++l)
            legendre[l + 1] = ((2 * l + 1) * t * legendre[l] - l * legendre[l - 1]) / (l + 1);
        for (int l = 0; l < order; ++l) lambda[l] += 2 * M_PI * f * legendre[l] * dtds * 0.5 * sMax * w;
    }
    return lambda;
}

void checkSphereEmitter(double sigmaT) {
    double inradius = 0;
    const Vec3 radiance{2.0, 1.0, 0.5};
    scene::Scene scene;
    scene.sourcePath = "<sphere emitter>";
    scene.materials = {test::emitter(radiance)};
    scene.objects = {test::icosphere("Bulb", {0, 1, 0}, 1.0, 4, &inradius)};
    bake::BakeParameters p = smallLayout(4096);
    p.sigmaT = sigmaT;
    const Field field = bakeOne(scene, p, sigmaT > 0 ? "srf-sphere-fog" : "srf-sphere-clear", FieldKind::SourceRadiance);
    ASSERT_EQ(field.kind, FieldKind::SourceRadiance);
    EXPECT_EQ(field.metadata.sigmaT, sigmaT);
    const int n = field.coefficientCount();
    ErrorBudget budget(field, meanConeSolidAngle(field.layout, 1.0));
    for (int i = 0; i < field.layout.nShells; ++i) {
        const double r = field.layout.shellRadius(i);
        const auto outer = attenuatedCapKernel(4, 1.0, r, sigmaT);
        const auto inner = attenuatedCapKernel(4, inradius, r, sigmaT);
        const double cone = 2 * M_PI * (1 - std::sqrt(1 - 1 / (r * r)));
        for (int j = 0; j < field.layout.nTheta; ++j)
            for (int k = 0; k < field.layout.nPhi; ++k) {
                const Vec3 axis = -field.layout.direction(j, k);
                double yAxis[16];
                sh::evaluateBasis(4, axis, yAxis);
                const float* got = field.sample(i, j, k);
                for (int ch = 0; ch < 3; ++ch) {
                    const double le = radiance[ch];
                    for (int c = 0; c < n; ++c) {
                        const int l = sh::bandOf(c);
                        const double hi = le * outer[l] * yAxis[c], lo = le * inner[l] * yAxis[c];
                        const double expected = 0.5 * (hi + lo);
                        const double bracket = 0.5 * std::abs(hi - lo);
                        const double scale = le / std::sqrt(dot(radiance, radiance) / 3);
                        const double tolerance = budget.tolerance(bracket, cone, scale);
                        budget.add(got[ch * n + c] - expected, bracket, cone, scale);
                        ASSERT_NEAR(got[ch * n + c], expected, tolerance)
                            << "σt " << sigmaT << " sample (" << i << "," << j << "," << k << ") channel " << ch
                            << " coefficient " << c << " baked: " << got[ch * n + c] << ", quadrature: " << expected;
                    }
                }
            }
    }
    budget.checkRms(sigmaT > 0 ? "sphere SRF in fog" : "sphere SRF");
}

TEST(BakeSrf, SphereEmitterInClearMediumMatchesCap) { checkSphereEmitter(0.0); }
TEST(BakeSrf, SphereEmitterInFogMatchesAttenuatedCapQuadrature) { checkSphereEmitter(0.4); }

/// The quadrature SRF of the icosphere against the caps of its inscribed (a)
/// and circumscribed (R = 1) spheres. The icosphere's region I lies between
/// the caps, C_a ⊆ I ⊆ C_R, and along every ray that meets the inner sphere
/// its first hit lies between the spheres', d_R ≤ d_I ≤ d_a, with
/// d_a − d_R ≤ √(R² − a²) (the largest gap, at the inner sphere's grazing
/// ray). So each coefficient differs from the mean of the two attenuated
/// caps by at most L_e·max|y|·(½(Ω_R − Ω_a) + ½σt·√(R² − a²)·Ω_a), plus the
/// quadrature's own error (recorded).
void checkQuadratureSphereEmitter(double sigmaT) {
    double inradius = 0;
    const Vec3 radiance{2.0, 1.0, 0.5};
    scene::Scene scene;
    scene.sourcePath = "<sphere emitter>";
    scene.materials = {test::emitter(radiance)};
    scene.objects = {test::icosphere("Bulb", {0, 1, 0}, 1.0, 4, &inradius)};
    bake::BakeParameters p = smallLayout(0);
    p.sigmaT = sigmaT;
    p.estimator = bake::Estimator::Quadrature;
    p.noiseTarget = 1e-5;
    const Field field = bakeOne(scene, p, sigmaT > 0 ? "srf-sphere-quad-fog" : "srf-sphere-quad-clear",
                                FieldKind::SourceRadiance);
    EXPECT_EQ(field.metadata.raysPerSample, 0); // a convex light never hides itself
    const int n = field.coefficientCount();
    const double sigma = coefficientSigma(field);
    double worst = 0;
    for (int i = 0; i < field.layout.nShells; ++i) {
        const double r = field.layout.shellRadius(i);
        const auto outer = attenuatedCapKernel(4, 1.0, r, sigmaT), inner = attenuatedCapKernel(4, inradius, r, sigmaT);
        const double outerCap = 2 * M_PI * (1 - std::sqrt(1 - 1 / (r * r)));
        const double innerCap = 2 * M_PI * (1 - std::sqrt(1 - inradius * inradius / (r * r)));
        const double geometric =
            kMaxBasisL4 * (0.5 * (outerCap - innerCap) + 0.5 * sigmaT * std::sqrt(1 - inradius * inradius) * innerCap);
        for (int j = 0; j < field.layout.nTheta; ++j)
            for (int k = 0; k < field.layout.nPhi; ++k) {
                double yAxis[16];
                sh::evaluateBasis(4, -field.layout.direction(j, k), yAxis);
                const float* got = field.sample(i, j, k);
                for (int ch = 0; ch < 3; ++ch)
                    for (int c = 0; c < n; ++c) {
                        const int l = sh::bandOf(c);
                        const double expected = radiance[ch] * 0.5 * (outer[std::size_t(l)] + inner[std::size_t(l)]) * yAxis[c];
                        const double allowed = radiance[ch] * geometric + 6 * sigma + 1e-6;
                        worst = std::max(worst, std::abs(got[ch * n + c] - expected) / allowed);
                        ASSERT_NEAR(got[ch * n + c], expected, allowed)
                            << "σt " << sigmaT << " sample (" << i << "," << j << "," << k << ") channel " << ch
                            << " coefficient " << c << " quadrature: " << got[ch * n + c] << ", caps: " << expected;
                    }
            }
    }
    std::printf("quadrature sphere SRF σt %g: worst error / bound %.3f, recorded noise %.3g\n", sigmaT, worst,
                field.metadata.projectionNoise);
    EXPECT_LE(field.metadata.projectionNoise, 1e-5);
}

TEST(BakeSrf, QuadratureSphereEmitterInClearMediumMatchesCaps) { checkQuadratureSphereEmitter(0.0); }
TEST(BakeSrf, QuadratureSphereEmitterInFogMatchesAttenuatedCaps) { checkQuadratureSphereEmitter(0.4); }

TEST(BakeSrf, AttenuatedQuadratureReducesToCapWithoutExtinction) {
    // The test's own quadrature against the closed-form cap.
    const auto lambda = attenuatedCapKernel(4, 1.0, 2.5, 0.0);
    const sh::ZonalKernel cap = sh::capKernel(4, std::sqrt(1 - 1 / 6.25));
    for (int l = 0; l < 4; ++l) EXPECT_NEAR(lambda[l], cap.lambda[l], 1e-9) << "band " << l;
}

/// SH projection of a one-sided unit quad's indicator seen from p, by
/// Gauss–Legendre quadrature over its area: ∫ y(ω(q)) |p_y| / |p − q|³ dA.
std::vector<double> quadProjection(const Vec3& p, double size) {
    const sh::QuadratureRule rule = sh::gaussLegendreRule(64, 1);
    std::vector<double> out(16, 0.0);
    double y[16];
    for (std::size_t a = 0; a < rule.directions.size(); ++a)
        for (std::size_t b = 0; b < rule.directions.size(); ++b) {
            const double x = 0.5 * size * rule.directions[a].z, z = 0.5 * size * rule.directions[b].z;
            const double w = rule.weights[a] / (2 * M_PI) * rule.weights[b] / (2 * M_PI) * 0.25 * size * size;
            const Vec3 toQuad = Vec3{x, 0, z} - p;
            const double d = length(toQuad);
            sh::evaluateBasis(4, toQuad / d, y);
            const double jacobian = std::abs(p.y) / (d * d * d);
            for (int c = 0; c < 16; ++c) out[c] += w * jacobian * y[c];
        }
    return out;
}

void checkQuadLight(bool doubleSided) {
    scene::Scene scene;
    scene.sourcePath = "<quad light>";
    scene.materials = {test::emitter({1, 1, 1}, doubleSided)};
    scene.objects = {test::quad("Panel", 1.0, 0.0, true, 0)};
    bake::BakeParameters p = smallLayout(4096);
    p.sigmaT = 0.0;
    p.rMin = 1.0;
    p.rMax = 3.0;
    p.nTheta = 8;
    const Field field = bakeOne(scene, p, doubleSided ? "srf-quad2" : "srf-quad1", FieldKind::SourceRadiance);
    const int n = field.coefficientCount();
    int behind = 0, front = 0;
    for (int i = 0; i < field.layout.nShells; ++i)
        for (int j = 0; j < field.layout.nTheta; ++j)
            for (int k = 0; k < field.layout.nPhi; ++k) {
                const Vec3 point = field.layout.samplePosition(i, j, k);
                const float* got = field.sample(i, j, k);
                if (point.y < 0 && !doubleSided) {
                    ++behind;
                    for (int c = 0; c < 3 * n; ++c) ASSERT_EQ(got[c], 0.0f) << "behind the light, sample " << i << j << k;
                    continue;
                }
                ++front;
                const auto expected = quadProjection(point, 1.0);
                // Bounding cone of the quad's circumsphere, and the fraction it
                // covers: the Bernoulli variance of a ray hitting it bounds the
                // stratified estimator's error.
                const double r = length(point - field.layout.centre);
                const double R = std::sqrt(0.5);
                const double cone = 2 * M_PI * (1 - std::sqrt(1 - R * R / (r * r)));
                const double hitFraction = std::min(1.0, expected[0] / (0.28209479177387814 * cone));
                const double sigma = cone * std::sqrt(hitFraction * (1 - hitFraction) / 4096) * kMaxBasisL4;
                for (int ch = 0; ch < 3; ++ch)
                    for (int c = 0; c < n; ++c)
                        ASSERT_NEAR(got[ch * n + c], expected[c], 4 * sigma + 1e-5)
                            << "sample (" << i << "," << j << "," << k << ") coefficient " << c << " baked: "
                            << got[ch * n + c] << ", quadrature: " << expected[c];
            }
    EXPECT_GT(front, 0);
    if (!doubleSided) {
        EXPECT_GT(behind, 0);
    }
}

TEST(BakeSrf, OneSidedQuadLightIsDarkBehindAndMatchesQuadratureInFront) { checkQuadLight(false); }
TEST(BakeSrf, DoubleSidedQuadLightEmitsBothWays) { checkQuadLight(true); }

/// The SRF asset of one quad light whose two triangles have materials a and b.
Field bakeQuadLight(const scene::Material& a, const scene::Material& b, bool scalarSrf, const std::string& name,
                    FieldFileInfo& info) {
    scene::Scene scene;
    scene.sourcePath = "<quad light>";
    scene.materials = {a, b};
    scene.objects = {test::quad("Panel", 1.0, 0.0, true, 0)};
    scene.objects[0].triangleMaterials = {0, 1};
    bake::BakeParameters p = smallLayout(256);
    p.sigmaT = 0.1;
    p.scalarSrf = scalarSrf;
    const std::string dir = test::freshDirectory(name);
    const bake::BakeReport report = bake::bake(scene, p, dir);
    for (const bake::AssetRecord& asset : report.jobs.at(0).assets)
        if (asset.kind == FieldKind::SourceRadiance) {
            info = readFieldInfo(asset.path);
            return readField(asset.path);
        }
    ADD_FAILURE() << "no SRF";
    return {};
}

TEST(BakeSrf, OneColourLightIsStoredAsColourTimesScalar) {
    const scene::Material warm = test::emitter({2.0, 1.0, 0.5});
    FieldFileInfo info;
    const Field field = bakeQuadLight(warm, warm, true, "srf-one-colour", info);
    EXPECT_EQ(info.versionMajor, kFieldFormatMajorScalarSrf);
    ASSERT_TRUE(field.metadata.srfColour);
    const std::array<float, 3> colour = {1.f, 0.5f, 0.25f};
    EXPECT_EQ(*field.metadata.srfColour, colour);
    for (const GridInfo& g : info.grids) EXPECT_EQ(g.valueType, "float");
    const int n = field.coefficientCount();
    double dc = 0;
    for (std::size_t s = 0; s < field.layout.sampleCount(); ++s) {
        const float* v = field.coefficients.data() + s * 3 * std::size_t(n);
        for (int k = 0; k < n; ++k) {
            ASSERT_EQ(v[n + k], 0.5f * v[k]);
            ASSERT_EQ(v[2 * n + k], 0.25f * v[k]);
        }
        dc += v[0];
    }
    EXPECT_GT(dc, 0);
    // The 1.0 layout holds the same values in RGB grids (lossless storage here).
    FieldFileInfo rgbInfo;
    const Field rgb = bakeQuadLight(warm, warm, false, "srf-one-colour-rgb", rgbInfo);
    EXPECT_EQ(rgbInfo.versionMajor, kFieldFormatMajorInitial);
    for (const GridInfo& g : rgbInfo.grids) EXPECT_EQ(g.valueType, "vec3s");
    EXPECT_FALSE(rgb.metadata.srfColour);
    EXPECT_EQ(rgb.coefficients, field.coefficients);
}

TEST(BakeSrf, LightOfTwoColoursStaysRgb) {
    FieldFileInfo info;
    const Field field =
        bakeQuadLight(test::emitter({1.0, 1.0, 1.0}), test::emitter({1.0, 0.2, 0.2}), true, "srf-two-colours", info);
    EXPECT_EQ(info.versionMajor, kFieldFormatMajorInitial);
    EXPECT_FALSE(field.metadata.srfColour);
    for (const GridInfo& g : info.grids) EXPECT_EQ(g.valueType, "vec3s");
    // Green and blue see only the white triangle: not proportional to red.
    const int n = field.coefficientCount();
    double red = 0, green = 0;
    for (std::size_t s = 0; s < field.layout.sampleCount(); ++s) {
        red += field.coefficients[s * 3 * std::size_t(n)];
        green += field.coefficients[(s * 3 + 1) * std::size_t(n)];
    }
    EXPECT_GT(red, 0);
    EXPECT_NEAR(green / red, 0.6 / 1.0, 0.15);
}

TEST(BakeRepair, SoupBakesLikeTheCleanMeshAndCountsTheFixes) {
    scene::Scene clean;
    clean.sourcePath = "<clean>";
    clean.materials = {test::grey()};
    clean.objects = {test::icosphere("Ball", {0, 0, 0}, 1.0, 2, nullptr)};
    const scene::Object& ball = clean.objects[0];

    scene::Scene soup = clean;
    soup.sourcePath = "<soup>";
    scene::Object& broken = soup.objects[0];
    broken.positions.clear();
    broken.triangles.clear();
    broken.triangleMaterials.clear();
    const std::size_t faces = ball.triangles.size();
    for (std::size_t f = 0; f < faces; ++f) {
        // duplicate points: every face gets its own three vertices
        auto tri = ball.triangles[f];
        if (f % 16 == 3) std::swap(tri[1], tri[2]); // flipped face
        const auto base = std::uint32_t(broken.positions.size());
        for (std::uint32_t v : tri) broken.positions.push_back(ball.positions[v]);
        broken.triangles.push_back({base, base + 1, base + 2});
        broken.triangleMaterials.push_back(0);
    }
    broken.triangles.push_back({0, 0, 1}); // degenerate face (repeated index)
    broken.triangleMaterials.push_back(0);
    std::int64_t flipped = 0;
    for (std::size_t f = 0; f < faces; ++f) flipped += f % 16 == 3;

    bake::BakeParameters p = smallLayout(1024);
    p.repair = true;
    const std::string dirClean = test::freshDirectory("repair-clean"), dirSoup = test::freshDirectory("repair-soup");
    const bake::BakeReport cleanReport = bake::bake(clean, p, dirClean);
    const bake::BakeReport soupReport = bake::bake(soup, p, dirSoup);
    const scene::RepairReport& r = soupReport.jobs.at(0).assets.at(0).repair;
    EXPECT_EQ(r.mergedVertices, std::int64_t(3 * faces - ball.positions.size()));
    EXPECT_EQ(r.removedDegenerateFaces, 1);
    EXPECT_EQ(r.flippedFaces, flipped);
    EXPECT_TRUE(r.closed);
    EXPECT_FALSE(cleanReport.jobs.at(0).assets.at(0).repair.anyChange());

    const Field a = readField(cleanReport.jobs.at(0).assets.at(0).path),
                b = readField(soupReport.jobs.at(0).assets.at(0).path);
    ASSERT_EQ(a.coefficients.size(), b.coefficients.size());
    // Same surface, but repair may reorder triangles, so the surface strategy
    // draws other points: two independent estimates, each with the recorded
    // noise σ, differ by √2·σ (RMS) and 6·√2·σ at most.
    const double sigma = std::max(coefficientSigma(a), coefficientSigma(b));
    double sumSquared = 0;
    for (std::size_t c = 0; c < a.coefficients.size(); ++c) {
        const double d = a.coefficients[c] - b.coefficients[c];
        sumSquared += d * d;
        ASSERT_NEAR(a.coefficients[c], b.coefficients[c], 6 * std::sqrt(2.0) * sigma) << "coefficient " << c;
    }
    EXPECT_LE(std::sqrt(sumSquared / a.coefficients.size()), 2 * std::sqrt(2.0) * sigma);

    std::ifstream manifest(soupReport.manifestPath);
    std::stringstream text;
    text << manifest.rdbuf();
    EXPECT_NE(text.str().find("\"removed_degenerate_faces\": 1"), std::string::npos) << text.str();
}

std::string fileBytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
}

TEST(BakeDeterminism, OneAndTwoThreadsGiveByteIdenticalAssets) {
    scene::Scene scene;
    scene.sourcePath = "<determinism>";
    scene.materials = {test::emitter({3, 2, 1}), test::grey()};
    scene.objects = {test::icosphere("Bulb", {0, 2, 0}, 0.5, 2, nullptr, 0), test::quad("Floor", 4, 0, true, 1)};
    bake::BakeParameters p = smallLayout(256);
    p.rMin.reset();
    p.rMax.reset();
    p.sigmaT = 0.2;
    bake::RunOptions options;
    options.threads = 1;
    const auto one = bake::bake(scene, p, test::freshDirectory("det-1"), options).jobs.at(0).assets;
    options.threads = 2;
    const auto two = bake::bake(scene, p, test::freshDirectory("det-2"), options).jobs.at(0).assets;
    ASSERT_EQ(one.size(), 3u); // Bulb SRF + OOF, Floor OOF
    ASSERT_EQ(one.size(), two.size());
    for (std::size_t a = 0; a < one.size(); ++a) {
        EXPECT_EQ(one[a].fileSha256, two[a].fileSha256) << one[a].path;
        const std::string x = fileBytes(one[a].path), y = fileBytes(two[a].path);
        std::size_t firstDifference = 0;
        while (firstDifference < std::min(x.size(), y.size()) && x[firstDifference] == y[firstDifference])
            ++firstDifference;
        EXPECT_TRUE(x == y) << one[a].path << ": sizes " << x.size() << " and " << y.size()
                            << ", first difference at byte " << firstDifference;
    }
}

TEST(BakeDeterminism, AutomaticEstimatorsGiveByteIdenticalAssetsForAnyThreadCount) {
    // The pilots, the choice and the quadrature estimators' work all follow
    // the sample order, never the schedule.
    scene::Scene scene;
    scene.sourcePath = "<determinism>";
    scene.materials = {test::emitter({3, 2, 1}), test::grey()};
    scene.objects = {test::quad("Lamp", 1, 2, false, 0), test::icosphere("Ball", {0.3, 1, 0}, 0.5, 2, nullptr, 1),
                     test::quad("Floor", 4, 0, true, 1)};
    bake::BakeParameters p = smallLayout(0);
    p.rMin.reset();
    p.rMax.reset();
    p.sigmaT = 0.2;
    std::vector<std::vector<bake::AssetRecord>> runs;
    for (const int threads : {1, 2, 3}) {
        bake::RunOptions options;
        options.threads = threads;
        runs.push_back(bake::bake(scene, p, test::freshDirectory("det-auto-" + std::to_string(threads)), options).jobs.at(0).assets);
    }
    ASSERT_EQ(runs[0].size(), 4u); // Lamp SRF + OOF, Ball OOF, Floor OOF
    for (const bake::AssetRecord& a : runs[0]) {
        const auto parameters = nlohmann::json::parse(a.parametersJson);
        EXPECT_EQ(parameters["estimator"], a.kind == FieldKind::SourceRadiance ? "quadrature" : "silhouette-cells") << a.path;
    }
    for (std::size_t run = 1; run < runs.size(); ++run)
        for (std::size_t a = 0; a < runs[0].size(); ++a)
            EXPECT_TRUE(fileBytes(runs[0][a].path) == fileBytes(runs[run][a].path))
                << runs[0][a].path << " differs with " << run + 1 << " threads";
}

TEST(BakeOof, AutomaticEstimatorDoesNotPilotCellsThatCannotWin) {
    // 81920 faces: the silhouette cells' per-sample edge loop alone is more
    // work than Monte Carlo at the target, so only Monte Carlo is piloted.
    scene::Scene scene;
    scene.sourcePath = "<large occluder>";
    scene.materials = {test::grey()};
    scene.objects = {test::icosphere("Ball", {0, 0, 0}, 1.0, 6, nullptr)};
    bake::BakeParameters p = smallLayout(0);
    p.nShells = 2, p.nTheta = 4, p.nPhi = 4;
    std::string log;
    bake::BakeCallbacks callbacks;
    callbacks.log = [&](bake::LogLevel, const std::string& message) { log += message + "\n"; };
    const auto assets = bake::bake(scene, p, test::freshDirectory("oof-large"), {}, callbacks).jobs.at(0).assets;
    ASSERT_EQ(assets.size(), 1u);
    EXPECT_EQ(nlohmann::json::parse(assets[0].parametersJson)["estimator"], "monte-carlo-cone");
    EXPECT_NE(log.find("quadrature not piloted: its edge loop alone is work"), std::string::npos) << log;
}

/// Per shell √(Σ‖a − b‖² / Σ DC_a²) over samples and channels, the largest
/// shell: the relative difference of two bakes of one asset.
double worstShellDifference(const Field& a, const Field& b) {
    const std::size_t perShell = std::size_t(a.layout.nTheta) * a.layout.nPhi;
    const std::size_t stride = std::size_t(a.sampleStride()), n = std::size_t(a.coefficientCount());
    double worst = 0;
    for (int i = 0; i < a.layout.nShells; ++i) {
        double difference = 0, dc = 0;
        for (std::size_t s = std::size_t(i) * perShell; s < std::size_t(i + 1) * perShell; ++s) {
            for (std::size_t c = 0; c < stride; ++c)
                difference += std::pow(double(a.coefficients[s * stride + c]) - b.coefficients[s * stride + c], 2);
            for (std::size_t ch = 0; ch < std::size_t(a.channelCount()); ++ch)
                dc += std::pow(double(a.coefficients[s * stride + ch * n]), 2);
        }
        if (dc > 0) worst = std::max(worst, std::sqrt(difference / dc));
    }
    return worst;
}

TEST(BakeSeed, AnotherSeedIsAnIndependentEstimateWithItsOwnCacheKey) {
    scene::Scene scene;
    scene.sourcePath = "<seed>";
    scene.materials = {test::emitter({3, 2, 1}), test::grey()};
    scene.objects = {test::quad("Lamp", 1, 2, false, 0), test::icosphere("Ball", {0.3, 1, 0}, 0.5, 2, nullptr, 1)};
    bake::BakeParameters p = smallLayout(1024); // shells 1.5-6 m: outside both objects
    p.estimator = bake::Estimator::MonteCarlo;
    p.sigmaT = 0.2;
    auto run = [&](const bake::BakeParameters& parameters, const std::string& name) {
        return bake::bake(scene, parameters, test::freshDirectory(name)).jobs.at(0).assets;
    };
    const auto unset = run(p, "seed-unset");
    bake::BakeParameters zero = p, one = p;
    zero.seed = 0;
    one.seed = 1;
    const auto seed0 = run(zero, "seed-0"), seed1 = run(one, "seed-1");
    ASSERT_EQ(unset.size(), 3u); // Lamp SRF + OOF, Ball OOF
    for (std::size_t a = 0; a < unset.size(); ++a) {
        EXPECT_EQ(unset[a].fileSha256, seed0[a].fileSha256) << unset[a].path << ": the default seed is 0";
        EXPECT_EQ(unset[a].cacheKey, seed0[a].cacheKey) << unset[a].path;
        EXPECT_NE(seed0[a].cacheKey, seed1[a].cacheKey) << seed1[a].path;
        EXPECT_EQ(nlohmann::json::parse(seed1[a].parametersJson)["seed"], 1) << seed1[a].path;
        // Independent replicates: their difference is their two errors added
        // in quadrature, ‖x₀ − x₁‖² ≈ e₀² + e₁² per shell. The recorded noise
        // n estimates the worst shell's e within a factor 2 (the suite's
        // honesty bound, projection_noise_test.cpp), so the worst shell's
        // difference lies between max(n₀, n₁)/2 and 2·√(n₀² + n₁²); the same
        // random streams (a seed that changed nothing) would give 0.
        const double n0 = seed0[a].projectionNoise, n1 = seed1[a].projectionNoise;
        const double difference = worstShellDifference(readField(seed0[a].path), readField(seed1[a].path));
        std::printf("%s: seeds 0 and 1 differ by %.3g of DC (worst shell); recorded noise %.3g and %.3g\n",
                    seed1[a].path.c_str(), difference, n0, n1);
        EXPECT_GE(difference, 0.5 * std::max(n0, n1)) << seed1[a].path << ": noises " << n0 << ", " << n1;
        EXPECT_LE(difference, 2 * std::hypot(n0, n1)) << seed1[a].path << ": noises " << n0 << ", " << n1;
    }
    // The quadrature SRF has no randomisation: the same coefficients for any
    // seed. The silhouette cells' random leaves follow the seed.
    bake::BakeParameters quadrature = p, quadratureSeeded = p;
    quadrature.raysPerSample = quadratureSeeded.raysPerSample = 0;
    quadrature.estimator = quadratureSeeded.estimator = bake::Estimator::Quadrature;
    quadratureSeeded.seed = 7;
    const auto q0 = run(quadrature, "seed-quadrature-0"), q7 = run(quadratureSeeded, "seed-quadrature-7");
    ASSERT_EQ(q0.size(), 3u);
    for (std::size_t a = 0; a < q0.size(); ++a) {
        const Field f0 = readField(q0[a].path), f7 = readField(q7[a].path);
        if (q0[a].kind == FieldKind::SourceRadiance)
            EXPECT_TRUE(f0.coefficients == f7.coefficients) << q0[a].path;
        else
            EXPECT_FALSE(f0.coefficients == f7.coefficients) << q0[a].path << ": the random leaves ignored the seed";
    }
}

TEST(BakeErrors, RefusesBadParametersAndScenesBeforeWriting) {
    scene::Scene scene;
    scene.sourcePath = "lamp.gltf";
    scene.materials = {test::emitter({1, 1, 1})};
    scene.objects = {test::quad("Panel", 1.0, 0.0, true, 0)};
    const std::string dir = test::freshDirectory("bake-errors");
    bake::BakeParameters p = smallLayout(64);
    auto expectError = [&](const bake::BakeParameters& params, const scene::Scene& s, const std::string& text) {
        try {
            bake::bake(s, params, dir);
            ADD_FAILURE() << "no error, expected: " << text;
        } catch (const Error& e) {
            EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
        }
        EXPECT_TRUE(std::filesystem::is_empty(dir));
    };
    expectError(p, scene, "lamp.gltf: no extinction for the lights' SRFs");
    p.sigmaT = 0.1;
    bake::BakeParameters bad = p;
    bad.shOrder = 9;
    expectError(bad, scene, "bake parameters.sh_order: must be 1..8 (got 9)");
    bad = p;
    bad.nShells = 1;
    expectError(bad, scene, "n_shells: must be 2..1024 (got 1)");
    bad = p;
    bad.only = {"Nope"};
    expectError(bad, scene, "--only Nope: no such object (objects: Panel)");
    scene::Scene flat = scene;
    for (Vec3& v : flat.objects[0].positions) v.z = 0; // every triangle collapses onto a line
    expectError(p, flat, "lamp.gltf: object \"Panel\": emitter has zero area");
    scene::Scene empty = scene;
    empty.objects.clear();
    expectError(p, empty, "lamp.gltf: no objects to bake");
    bad = p;
    bad.estimator = bake::Estimator::Quadrature;
    expectError(bad, scene, "bake parameters.rays_per_sample: must be 0 with estimator quadrature");
}

} // namespace
} // namespace haze
