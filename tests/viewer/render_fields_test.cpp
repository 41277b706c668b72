// The fields method (docs/method.md §4) against the reference (docs/method.md §5) on
// scenes whose assets are exact SH projections of spheres (analytic_fields.h):
// what remains is the method's own error (band limit, interpolation between
// shells, sample planes), to be compared with the floors of docs/method.md §6.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "analytic_fields.h"
#include "haze/view/render.h"

namespace haze::view {
namespace {

constexpr double kLampRadius = 0.4, kOccluderRadius = 0.4;
const Vec3 kLampCentre(0, 2.5, 0);
constexpr double kSigmaT = 0.25, kSigmaS = 0.2;

// A spherical lamp, optionally a spherical occluder under it and a floor.
scene::Scene lampScene(double g, bool occluder, bool floor, const Affine& occluderPose = test::translation({0, 1.4, 0})) {
    scene::Scene s = test::baseScene({5, 4, 3});
    s.objects.push_back(test::uvSphere("Lamp", kLampRadius, 48, 96, 1, test::translation(kLampCentre)));
    if (occluder) s.objects.push_back(test::uvSphere("Ball", kOccluderRadius, 48, 96, 0, occluderPose));
    if (floor) s.objects.push_back(test::floorQuad("Floor", 0, 6, 0));
    s.cameras.push_back(test::lookAt("cam", {0, 1.3, 5.5}, {0, 1.3, 0}, 0.9));
    s.medium.sigmaT = kSigmaT;
    s.medium.sigmaS = kSigmaS;
    s.medium.g = g;
    return s;
}

std::vector<NamedField> analyticFields(const scene::Scene& s, int order) {
    std::vector<NamedField> out;
    for (std::size_t o = 0; o < s.objects.size(); ++o) {
        const std::string& name = s.objects[o].name;
        if (name == "Lamp") {
            test::LayoutSpec spec;
            spec.rMax = 16;
            out.push_back({name + ".srf.vdb",
                           test::makeSphereField(FieldKind::SourceRadiance, s, o, kLampRadius, kSigmaT, order, spec)});
        }
        if (name == "Floor") {
            out.push_back({name + ".oof.vdb", test::makeUnoccludedField(s, o, order)});
        } else {
            test::LayoutSpec spec;
            spec.rMax = 8;
            const double radius = name == "Lamp" ? kLampRadius : kOccluderRadius;
            out.push_back({name + ".oof.vdb",
                           test::makeSphereField(FieldKind::ObjectOcclusion, s, o, radius, 0, order, spec)});
        }
    }
    return out;
}

FieldSet fieldSet(const scene::Scene& s, std::vector<NamedField> fields) {
    FieldSet::Options options;
    options.sigmaT = kSigmaT;
    return FieldSet::fromFields(s, std::move(fields), options);
}

RenderSettings smallSettings() {
    RenderSettings r;
    r.width = 48;
    r.height = 36;
    r.planes = 256;
    r.latticeWidth = 48;
    r.latticeHeight = 36;
    r.spp = 512;
    r.seed = 1;
    r.threads = 2;
    return r;
}

double relativeRmse(const Image& a, const Image& b, const char* layer) {
    const std::vector<float>& x = a.find(layer)->pixels;
    const std::vector<float>& y = b.find(layer)->pixels;
    double num = 0, den = 0;
    for (std::size_t i = 0; i < x.size(); ++i) {
        num += (double(x[i]) - y[i]) * (double(x[i]) - y[i]);
        den += double(y[i]) * y[i];
    }
    return std::sqrt(num / den);
}

// Mean of the red airlight over a 3×3 block around the pixel that sees p.
double blockMean(const Image& image, const PinholeCamera& camera, const scene::Camera& cam, const Vec3& p) {
    const Vec3 d = p - camera.origin();
    const Mat3 cameraFromWorld = cam.worldFromCamera.linear.transposed();
    const Vec3 c = cameraFromWorld * d;
    const double tanHalf = std::tan(0.5 * cam.yfov), aspect = double(image.width) / image.height;
    const double sx = (c.x / -c.z) / (tanHalf * aspect), sy = (c.y / -c.z) / tanHalf;
    const int px = int((sx + 1) * 0.5 * image.width), py = int((1 - sy) * 0.5 * image.height);
    double sum = 0;
    for (int y = py - 1; y <= py + 1; ++y)
        for (int x = px - 1; x <= px + 1; ++x)
            sum += image.find("airlight")->pixels[(std::size_t(y) * image.width + std::size_t(x)) * 3];
    return sum / 9;
}

// L_in at single points against direct quadrature of docs/method.md §2's inner
// integral; pins the phase convention (μ = ω·v, g > 0 forward) and the
// SH chain. At L = 8 the HG band limit at g = 0.5 is 0.5^8 ≈ 0.4%; linear
// interpolation of the high bands of a 10° cap between 5.6° cells adds ~2%.
// Flipping the sign of μ would change the first case by a factor of 30.
TEST(RenderFields, InScatteringMatchesQuadratureAtPoints) {
    const double g = 0.5;
    const scene::Scene s = lampScene(g, false, false);
    const FieldSet fields = fieldSet(s, analyticFields(s, 8));
    Medium medium{kSigmaT, kSigmaS, g};
    struct Case {
        Vec3 x, v;
    };
    const std::vector<Case> cases = {
        {{0, 1.0, 2.0}, normalize(kLampCentre - Vec3(0, 1.0, 2.0))}, // looking at the lamp: forward peak
        {{0, 1.0, 2.0}, normalize(Vec3(0, 1.0, 2.0) - kLampCentre)}, // looking away
        {{1.5, 2.0, 0.5}, normalize(Vec3(1, 0, -1))},
        {{0.3, 3.6, -0.9}, normalize(Vec3(0, -1, 0.2))},
    };
    const double peak = 5 * kSigmaS * test::capIntegral(cases[0].x, kLampCentre, kLampRadius, cases[0].v, kSigmaT, g);
    for (const Case& c : cases) {
        const Vec3 got = fields.evaluator().inScattering(c.x, c.v, medium.sigmaS, medium.g);
        const double expected = 5 * kSigmaS * test::capIntegral(c.x, kLampCentre, kLampRadius, c.v, kSigmaT, g);
        std::printf("x (%.1f,%.1f,%.1f): fields %.6g, quadrature %.6g (%.2f%%)\n", c.x.x, c.x.y, c.x.z, got.x, expected,
                    100 * (got.x / expected - 1));
        EXPECT_NEAR(got.x, expected, std::max(0.04 * expected, 0.01 * peak));
        EXPECT_NEAR(got.z / got.x, 3.0 / 5.0, 1e-5);
    }
}

// The order sweep, with the paper's layout (32 shells × 32 × 32) and, to show
// what is left once interpolation between samples is small, a 64³ layout.
std::vector<double> orderSweep(double g, const std::vector<int>& orders, int resolution) {
    const scene::Scene s = lampScene(g, false, false);
    RenderSettings settings = smallSettings();
    settings.method = RenderMethod::Reference;
    const Image reference = renderReference(s, settings);
    settings.method = RenderMethod::Fields;
    std::vector<double> errors;
    for (int order : orders) {
        std::vector<NamedField> fields = analyticFields(s, order);
        if (resolution != 32) {
            test::LayoutSpec spec;
            spec.nShells = spec.nTheta = spec.nPhi = resolution;
            spec.rMax = 16;
            fields[0].field = test::makeSphereField(FieldKind::SourceRadiance, s, 0, kLampRadius, kSigmaT, order, spec);
        }
        const Image image = renderFields(s, fieldSet(s, std::move(fields)), settings);
        errors.push_back(relativeRmse(image, reference, "airlight"));
        std::printf("sphere light, g = %.1f, L = %d, %d³ layout: airlight relative RMSE %.2f%% (256 planes)\n", g,
                    order, resolution, 100 * errors.back());
    }
    return errors;
}

TEST(RenderFields, ErrorAgainstReferenceFallsWithOrder) {
    // g = 0.3: docs/method.md §6 (area light, exact projections): 3.5% at L = 2, 1.6% at L = 4.
    const std::vector<double> e = orderSweep(0.3, {2, 4, 6}, 32);
    EXPECT_LT(e[1], 0.03);
    EXPECT_GT(e[0], e[1]);
    // From L = 4 on, the band limit at g = 0.3 (≈ 0.3^4) is below the
    // interpolation floor of the 32³ layout: L = 6 is no worse.
    EXPECT_LT(e[2], e[1] + 0.003);
    // g = 0.6: the band limit dominates, the error falls strictly with L.
    const std::vector<double> f = orderSweep(0.6, {2, 4, 6}, 32);
    EXPECT_GT(f[0], f[1]);
    EXPECT_GT(f[1], f[2]);
    // A finer layout lowers the floor (diagnostic, printed).
    orderSweep(0.3, {4, 6}, 64);
    // The default plane count costs little on top.
    const scene::Scene s = lampScene(0.3, false, false);
    RenderSettings settings = smallSettings();
    settings.method = RenderMethod::Reference;
    const Image reference = renderReference(s, settings);
    RenderSettings defaults = smallSettings();
    defaults.planes = RenderSettings{}.planes;
    const Image coarse = renderFields(s, fieldSet(s, analyticFields(s, 4)), defaults);
    const double err = relativeRmse(coarse, reference, "airlight");
    std::printf("sphere light, g = 0.3, L = 4, %d planes: airlight relative RMSE %.2f%%\n", defaults.planes, 100 * err);
    EXPECT_LT(err, 0.04);
}

TEST(RenderFields, ErrorAgainstReferenceVersusG) {
    std::vector<double> errors;
    for (double g : {0.0, 0.3, 0.6, 0.9}) {
        const scene::Scene s = lampScene(g, false, false);
        RenderSettings settings = smallSettings();
        settings.method = RenderMethod::Reference;
        const Image reference = renderReference(s, settings);
        const Image image = renderFields(s, fieldSet(s, analyticFields(s, 4)), settings);
        errors.push_back(relativeRmse(image, reference, "airlight"));
        std::printf("sphere light, L = 4, g = %.1f: airlight relative RMSE %.2f%%\n", g, 100 * errors.back());
    }
    // The band limit of light × phase grows with g (docs/method.md §6: 41% at g = 0.9 for an area light).
    EXPECT_LT(errors[0], 0.03);
    EXPECT_GT(errors[3], errors[1]);
}

// The airlight through the shadow shaft under the ball, relative to the same
// pixel without the ball, against the same ratio beside the shaft: the
// fields must give the reference's darkening factor.
TEST(RenderFields, ShadowShaftFactorMatchesReference) {
    const scene::Scene s = lampScene(0.3, true, true);
    scene::Scene open = s;
    open.objects.erase(open.objects.begin() + 1); // no ball
    RenderSettings settings = smallSettings();
    settings.method = RenderMethod::Reference;
    const Image reference = renderReference(s, settings), referenceOpen = renderReference(open, settings);
    const Image image = renderFields(s, fieldSet(s, analyticFields(s, 4)), settings);
    const Image imageOpen = renderFields(open, fieldSet(open, analyticFields(open, 4)), settings);
    const PinholeCamera camera(s.cameras[0], settings.width, settings.height);
    const scene::Camera& cam = s.cameras[0];
    const Vec3 inShaft(0, 0.6, 0), beside(1.3, 0.6, 0);
    auto factor = [&](const Image& with, const Image& without, const Vec3& p) {
        return blockMean(with, camera, cam, p) / blockMean(without, camera, cam, p);
    };
    const double refShaft = factor(reference, referenceOpen, inShaft), refBeside = factor(reference, referenceOpen, beside);
    const double fShaft = factor(image, imageOpen, inShaft), fBeside = factor(image, imageOpen, beside);
    std::printf("shadow shaft: airlight with/without the ball, in the shaft %.3f (fields) vs %.3f (reference); "
                "beside %.3f vs %.3f\n",
                fShaft, refShaft, fBeside, refBeside);
    std::printf("shadow scene, L = 4: airlight relative RMSE %.2f%%, surface %.2f%%, combined %.2f%%\n",
                100 * relativeRmse(image, reference, "airlight"), 100 * relativeRmse(image, reference, "surface"),
                100 * relativeRmse(image, reference, "combined"));
    EXPECT_LT(refShaft, refBeside - 0.05); // the test has teeth: the shaft is darker than beside it
    EXPECT_LT(fShaft, fBeside - 0.05);
    // The shaft's darkening relative to beside it. At L = 4 the ball's
    // shadow is band-limited: the fields spread part of it beside the shaft
    // (fBeside < 1), so the absolute factors differ more than their ratio.
    const double refRatio = refShaft / refBeside, fRatio = fShaft / fBeside;
    std::printf("shadow shaft: in/beside darkening %.3f (fields) vs %.3f (reference)\n", fRatio, refRatio);
    EXPECT_NEAR(fRatio, refRatio, 0.06 * refRatio);
    EXPECT_NEAR(fShaft, refShaft, 0.08 * refShaft);
    EXPECT_LT(relativeRmse(image, reference, "airlight"), 0.08);
}

// Rigid motion without rebaking: the ball baked in pose A, rendered in pose
// B through M = T_B·T_A⁻¹ and SH rotation, against the ball baked in pose B.
TEST(RenderFields, RigidlyMovedOccluderMatchesRebake) {
    Affine poseA = test::translation({-0.5, 1.2, 0.4});
    poseA.linear = test::rotationAbout({0, 0, 1}, -0.4);
    Affine poseB = test::translation({0.2, 1.4, 0.1});
    poseB.linear = test::rotationAbout({1, 1, 0}, 0.7);
    const scene::Scene sceneA = lampScene(0.3, true, true, poseA);
    const scene::Scene sceneB = lampScene(0.3, true, true, poseB);
    RenderSettings settings = smallSettings();
    const Image moved = renderFields(sceneB, fieldSet(sceneB, analyticFields(sceneA, 4)), settings);
    const Image rebaked = renderFields(sceneB, fieldSet(sceneB, analyticFields(sceneB, 4)), settings);
    const Image stayed = renderFields(sceneA, fieldSet(sceneA, analyticFields(sceneA, 4)), settings);
    const double e = relativeRmse(moved, rebaked, "combined");
    const double eAir = relativeRmse(moved, rebaked, "airlight");
    const double apart = relativeRmse(stayed, rebaked, "airlight");
    std::printf("moved vs rebaked: combined relative RMSE %.3f%%, airlight %.3f%% (airlight pose A vs B: %.1f%%)\n", 100 * e,
                100 * eAir, 100 * apart);
    EXPECT_LT(e, 0.002);
    EXPECT_LT(eAir, 0.002);
    EXPECT_GT(apart, 10 * eAir); // the move matters
}

TEST(RenderFields, DeterministicForAnyThreadCount) {
    const scene::Scene s = lampScene(0.3, true, true);
    const FieldSet fields = fieldSet(s, analyticFields(s, 4));
    RenderSettings settings = smallSettings();
    settings.planes = 32;
    settings.latticeWidth = 20;
    settings.latticeHeight = 16;
    settings.threads = 1;
    const Image a = renderFields(s, fields, settings);
    settings.threads = 3;
    const Image b = renderFields(s, fields, settings);
    EXPECT_EQ(a.find("combined")->pixels, b.find("combined")->pixels);
    EXPECT_EQ(a.find("depth")->pixels, b.find("depth")->pixels);
}

// An occluder beyond the light (the ball above the lamp, seen from below)
// never lies between a point under the lamp and the lamp: its OOF is skipped
// there, so the lower half of the image equals the render without the ball
// bit for bit. The plain product of every OOF (paper eq. (4)) would darken
// it: from below, the ball hides behind the lamp in the lamp's directions.
TEST(RenderFields, OccluderBeyondTheLightDoesNotDarkenIt) {
    const scene::Scene withBall = lampScene(0.3, true, false, test::translation({0, 4.0, 0}));
    const scene::Scene without = lampScene(0.3, false, false);
    RenderSettings settings = smallSettings();
    settings.planes = 64;
    const Image a = renderFields(withBall, fieldSet(withBall, analyticFields(withBall, 4)), settings);
    const Image b = renderFields(without, fieldSet(without, analyticFields(without, 4)), settings);
    // Rows from the middle down look downward from the eye at y = 1.3, below the lamp's bounds (y ≥ 2.1).
    const std::vector<float>& x = a.find("airlight")->pixels;
    const std::vector<float>& y = b.find("airlight")->pixels;
    const std::size_t firstLower = std::size_t(settings.height / 2) * std::size_t(settings.width) * 3;
    double sum = 0;
    for (std::size_t i = firstLower; i < x.size(); ++i) {
        ASSERT_EQ(x[i], y[i]) << "at value " << i;
        sum += y[i];
    }
    EXPECT_GT(sum, 0); // there is light to darken
    // The same scene's reference agrees: the ball does not matter below the lamp.
    settings.method = RenderMethod::Reference;
    settings.spp = 64;
    const Image ra = renderReference(withBall, settings), rb = renderReference(without, settings);
    double num = 0, den = 0;
    for (std::size_t i = firstLower; i < x.size(); ++i) {
        const double d = double(ra.find("airlight")->pixels[i]) - rb.find("airlight")->pixels[i];
        num += d * d;
        den += double(rb.find("airlight")->pixels[i]) * rb.find("airlight")->pixels[i];
    }
    EXPECT_LT(std::sqrt(num / den), 1e-6);
}

// Surface irradiance at every 4th pixel, interpolated where the surface is
// smooth, against every pixel evaluated: node pixels are exact, silhouettes
// fall back to per-pixel evaluation, and what interpolation adds elsewhere
// is a small fraction of the method's own surface error against the
// reference (0.8% on this scene at L = 4, ShadowShaftFactorMatchesReference).
TEST(RenderFields, SurfaceInterpolationMatchesPerPixelIrradiance) {
    const scene::Scene s = lampScene(0.3, true, true);
    const FieldSet fields = fieldSet(s, analyticFields(s, 4));
    RenderSettings settings = smallSettings();
    settings.width = 192;
    settings.height = 144;
    settings.latticeWidth = 48;
    settings.latticeHeight = 36;
    settings.planes = 32;
    FieldsRenderer renderer(s, fields);
    settings.surfaceSpacing = 1;
    const Image exact = renderer.render(settings);
    const FieldsRenderer::FrameStatistics perPixel = renderer.lastFrameStatistics();
    settings.surfaceSpacing = 0; // the lattice spacing: 4
    const Image interpolated = renderer.render(settings);
    const FieldsRenderer::FrameStatistics nodes = renderer.lastFrameStatistics();
    const std::vector<float>& e = exact.find("surface")->pixels;
    const std::vector<float>& v = interpolated.find("surface")->pixels;
    for (int py = 0; py < settings.height; py += 4)
        for (int px = 0; px < settings.width; px += 4)
            for (int c = 0; c < 3; ++c) {
                const std::size_t i = (std::size_t(py) * settings.width + px) * 3 + c;
                ASSERT_EQ(v[i], e[i]) << "node pixel " << px << ", " << py;
            }
    const double error = relativeRmse(interpolated, exact, "surface");
    std::printf("surface nodes every 4 pixels: %lld nodes, %lld pixels evaluated at the pixel (of %lld surface pixels); "
                "surface relative RMSE against every pixel %.4f%%\n",
                (long long)nodes.surfaceNodes, (long long)nodes.surfaceFallbacks, (long long)perPixel.surfaceNodes,
                100 * error);
    EXPECT_LT(error, 0.002);
    EXPECT_GT(nodes.surfaceFallbacks, 0);                        // the ball's silhouette and the horizon
    EXPECT_LT(nodes.surfaceFallbacks, perPixel.surfaceNodes / 4); // most pixels are interpolated
    EXPECT_EQ(exact.find("airlight")->pixels, interpolated.find("airlight")->pixels);
}

// One renderer for many frames: changing size and camera between frames and
// back gives exactly the image of a fresh render.
TEST(RenderFields, RendererReusedAcrossFramesMatchesFreshRender) {
    scene::Scene s = lampScene(0.3, true, true);
    s.cameras.push_back(test::lookAt("side", {4, 2, 3}, {0, 1.5, 0}, 0.7));
    const FieldSet fields = fieldSet(s, analyticFields(s, 4));
    RenderSettings first = smallSettings();
    first.planes = 32;
    first.latticeWidth = 16;
    first.latticeHeight = 12;
    RenderSettings other = first;
    other.camera = "side";
    other.width = 40;
    other.height = 50;
    other.planes = 20;
    FieldsRenderer renderer(s, fields);
    Image image;
    renderer.render(first, image);
    renderer.render(other, image);
    EXPECT_EQ(image.width, 40);
    EXPECT_EQ(image.find("combined")->pixels, renderFields(s, fields, other).find("combined")->pixels);
    renderer.render(first, image);
    const Image fresh = renderFields(s, fields, first);
    for (const char* layer : {"airlight", "surface", "combined", "depth"})
        EXPECT_EQ(image.find(layer)->pixels, fresh.find(layer)->pixels) << layer;
}

// Beside the line of sight: where the cones of directions toward the lamp
// and toward the ball do not overlap, the ball's OOF is skipped and L_in is
// exactly the lamp's alone; in the ball's shadow it is not.
TEST(RenderFields, OccluderOutsideTheConeToTheLightIsSkipped) {
    const scene::Scene withBall = lampScene(0.3, true, false, test::translation({1.5, 1.5, 0}));
    const scene::Scene without = lampScene(0.3, false, false);
    const FieldSet a = fieldSet(withBall, analyticFields(withBall, 4));
    const FieldSet b = fieldSet(without, analyticFields(without, 4));
    const Medium medium{kSigmaT, kSigmaS, 0.3};
    const Vec3 v = normalize(Vec3(0.2, -0.3, -1));
    // Left of the lamp: the ball (right, below) is nowhere near the cone toward the lamp.
    for (const Vec3& x : {Vec3(-1.5, 1.5, 0), Vec3(-0.5, 0.5, 0.5), Vec3(0, 4.0, 0)}) {
        const Vec3 la = a.evaluator().inScattering(x, v, medium.sigmaS, medium.g), lb = b.evaluator().inScattering(x, v, medium.sigmaS, medium.g);
        EXPECT_EQ(la.x, lb.x) << x.x << " " << x.y << " " << x.z;
        EXPECT_GT(lb.x, 0);
    }
    // In the ball's shadow (on the line from the lamp through the ball) it darkens (by a third at
    // L = 4: the band limit spreads the shadow).
    const Vec3 shadow = kLampCentre + (Vec3(1.5, 1.5, 0) - kLampCentre) * 1.8;
    EXPECT_LT(a.evaluator().inScattering(shadow, v, medium.sigmaS, medium.g).x, 0.8 * b.evaluator().inScattering(shadow, v, medium.sigmaS, medium.g).x);
}

// Two lights: each light's SRF is multiplied by the other light's OOF (never
// its own). Below both, the lower lamp hides the upper one (at L = 4 the
// band-limited shadow takes only a fifth of it here;
// without the other light's OOF the two would simply add); beside them,
// where neither can lie between a point and the other, the two simply add.
TEST(RenderFields, OneLightOccludesAnother) {
    auto scene = [](bool upper, bool lower) {
        scene::Scene s = test::baseScene({5, 4, 3});
        if (upper) s.objects.push_back(test::uvSphere("Lamp", kLampRadius, 48, 96, 1, test::translation(kLampCentre)));
        if (lower) s.objects.push_back(test::uvSphere("Low", kLampRadius, 48, 96, 1, test::translation({0, 1.2, 0})));
        s.medium.sigmaT = kSigmaT;
        s.medium.sigmaS = kSigmaS;
        return s;
    };
    auto fieldsOf = [](const scene::Scene& s) {
        std::vector<NamedField> out;
        for (std::size_t o = 0; o < s.objects.size(); ++o) {
            test::LayoutSpec srf;
            srf.rMax = 16;
            test::LayoutSpec oof;
            oof.rMax = 8;
            const std::string& name = s.objects[o].name;
            out.push_back({name + ".srf.vdb",
                           test::makeSphereField(FieldKind::SourceRadiance, s, o, kLampRadius, kSigmaT, 4, srf)});
            out.push_back({name + ".oof.vdb", test::makeSphereField(FieldKind::ObjectOcclusion, s, o, kLampRadius, 0, 4, oof)});
        }
        return fieldSet(s, std::move(out));
    };
    const scene::Scene both = scene(true, true), upper = scene(true, false), lower = scene(false, true);
    const FieldSet fb = fieldsOf(both), fu = fieldsOf(upper), fl = fieldsOf(lower);
    const Medium medium{kSigmaT, kSigmaS, 0.3};
    const Vec3 v = normalize(Vec3(0.1, 0.2, -1));
    const Vec3 below(0, -0.6, 0), beside(2.5, 1.85, 0);
    const double sumBelow = fu.evaluator().inScattering(below, v, medium.sigmaS, medium.g).x + fl.evaluator().inScattering(below, v, medium.sigmaS, medium.g).x;
    EXPECT_LT(fb.evaluator().inScattering(below, v, medium.sigmaS, medium.g).x, fl.evaluator().inScattering(below, v, medium.sigmaS, medium.g).x + 0.9 * fu.evaluator().inScattering(below, v, medium.sigmaS, medium.g).x);
    EXPECT_LT(fb.evaluator().inScattering(below, v, medium.sigmaS, medium.g).x, sumBelow);
    const double sumBeside = fu.evaluator().inScattering(beside, v, medium.sigmaS, medium.g).x + fl.evaluator().inScattering(beside, v, medium.sigmaS, medium.g).x;
    EXPECT_NEAR(fb.evaluator().inScattering(beside, v, medium.sigmaS, medium.g).x, sumBeside, 1e-6 * sumBeside);
}

} // namespace
} // namespace haze::view
