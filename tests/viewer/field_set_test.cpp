// FieldSet: matching assets to scene objects and refusing bad ones, by the
// text of their messages; camera and medium selection; the `render` command's
// exit codes on bad input.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "analytic_fields.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/sh.h"
#include "haze/view/render.h"
#include "viewer_test_util.h"

namespace haze::view {
namespace {

scene::Scene twoSpheres(const Affine& ballPose = test::translation({0, 1.4, 0})) {
    scene::Scene s = test::baseScene({5, 4, 3});
    s.objects.push_back(test::uvSphere("Lamp", 0.4, 12, 24, 1, test::translation({0, 2.5, 0})));
    s.objects.push_back(test::uvSphere("Ball", 0.4, 12, 24, 0, ballPose));
    s.cameras.push_back(test::lookAt("cam", {0, 1.3, 5.5}, {0, 1.3, 0}, 0.9));
    s.cameras.push_back(test::lookAt("side", {5.5, 1.3, 0}, {0, 1.3, 0}, 0.9));
    s.medium.sigmaT = 0.25;
    s.medium.sigmaS = 0.2;
    s.medium.g = 0.3;
    return s;
}

test::LayoutSpec smallLayout() {
    test::LayoutSpec spec;
    spec.nShells = 4;
    spec.nTheta = 8;
    spec.nPhi = 8;
    spec.rMax = 8;
    return spec;
}

std::vector<NamedField> fieldsFor(const scene::Scene& s, double sigmaT = 0.25) {
    return {{"Lamp.srf.vdb", test::makeSphereField(FieldKind::SourceRadiance, s, 0, 0.4, sigmaT, 3, smallLayout())},
            {"Lamp.oof.vdb", test::makeSphereField(FieldKind::ObjectOcclusion, s, 0, 0.4, 0, 3, smallLayout())},
            {"Ball.oof.vdb", test::makeSphereField(FieldKind::ObjectOcclusion, s, 1, 0.4, 0, 3, smallLayout())}};
}

FieldSet::Options options(double sigmaT = 0.25) {
    FieldSet::Options o;
    o.sigmaT = sigmaT;
    return o;
}

using haze::test::errorOf;

TEST(FieldSet, MatchesAssetsToObjects) {
    const scene::Scene s = twoSpheres();
    const FieldSet set = FieldSet::fromFields(s, fieldsFor(s), options());
    EXPECT_EQ(set.order(), 3);
    EXPECT_EQ(set.lightCount(), 1);
    ASSERT_EQ(set.evaluator().lightSupports().size(), 1u);
    EXPECT_NEAR(set.evaluator().lightSupports()[0].centre.y, 2.5, 1e-12);
    EXPECT_EQ(set.evaluator().lightSupports()[0].radius, 8);
}

TEST(FieldSet, MissingAssetIsNamed) {
    const scene::Scene s = twoSpheres();
    std::vector<NamedField> f = fieldsFor(s);
    f.pop_back(); // no Ball.oof.vdb
    EXPECT_EQ(errorOf([&] { FieldSet::fromFields(s, std::move(f), options(), "baked"); }),
              "baked/Ball.oof.vdb: missing asset for object \"Ball\" (every object needs an OOF; bake it with haze-bake)");
    std::vector<NamedField> g = fieldsFor(s);
    g.erase(g.begin()); // no Lamp.srf.vdb
    EXPECT_EQ(errorOf([&] { FieldSet::fromFields(s, std::move(g), options(), "baked"); }),
              "baked/Lamp.srf.vdb: missing asset for light \"Lamp\" (every light needs an SRF; bake it with haze-bake)");
}

TEST(FieldSet, StaleAssetIsRefused) {
    scene::Scene s = twoSpheres();
    std::vector<NamedField> f = fieldsFor(s);
    s.objects[1].positions[5].x += 0.01; // the mesh changed after the bake
    const std::string hash = scene::meshHash(s.objects[1], s.materials);
    const std::string message = errorOf([&] { FieldSet::fromFields(s, std::move(f), options()); });
    EXPECT_EQ(message, "Ball.oof.vdb: stale asset for object \"Ball\": mesh changed since the bake (hash " +
                           fieldsFor(twoSpheres())[2].field.metadata.sourceMeshHash + " != " + hash + "); rebake it");
}

TEST(FieldSet, WrongKindIsRefused) {
    const scene::Scene s = twoSpheres();
    std::vector<NamedField> f = fieldsFor(s);
    f[0].field = f[1].field; // an OOF where the SRF should be
    EXPECT_EQ(errorOf([&] { FieldSet::fromFields(s, std::move(f), options()); }),
              "Lamp.srf.vdb: wrong kind: expected an SRF (source radiance field) for object \"Lamp\", the file holds "
              "an OOF (object occlusion field)");
}

TEST(FieldSet, SigmaMismatchIsAnErrorOrAWarning) {
    const scene::Scene s = twoSpheres();
    EXPECT_EQ(errorOf([&] { FieldSet::fromFields(s, fieldsFor(s), options(0.3)); }),
              "Lamp.srf.vdb: light \"Lamp\" was baked with sigma_t = 0.25 1/m but the render uses sigma_t = 0.3 1/m; "
              "rebake it or pass --allow-sigma-mismatch");
    FieldSet::Options allowed = options(0.3);
    allowed.allowSigmaMismatch = true;
    std::vector<std::string> warnings;
    allowed.log = [&](const std::string& m) { warnings.push_back(m); };
    EXPECT_NO_THROW(FieldSet::fromFields(s, fieldsFor(s), allowed));
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_NE(warnings[0].find("baked with sigma_t = 0.25 1/m"), std::string::npos) << warnings[0];
}

TEST(FieldSet, NonRigidMotionIsRefusedRigidIsAccepted) {
    const scene::Scene baked = twoSpheres();
    Affine scaled = test::translation({0, 1.4, 0});
    scaled.linear.m[0][0] = 1.1;
    const scene::Scene stretched = twoSpheres(scaled);
    EXPECT_EQ(errorOf([&] { FieldSet::fromFields(stretched, fieldsFor(baked), options()); }),
              "Ball.oof.vdb: object \"Ball\" moved non-rigidly since the bake (scale/shear); rebake it");
    Affine rigid = test::translation({0.3, 1.0, -0.2});
    rigid.linear = test::rotationAbout({1, 2, 3}, 1.1);
    const scene::Scene moved = twoSpheres(rigid);
    EXPECT_NO_THROW(FieldSet::fromFields(moved, fieldsFor(baked), options()));
}

// The ball's shadow moves with it: sample just under the ball in its new pose.
TEST(FieldSet, MovedOccluderShadowFollowsIt) {
    const scene::Scene baked = twoSpheres();
    const scene::Scene moved = twoSpheres(test::translation({1.0, 1.4, 0}));
    const FieldSet set = FieldSet::fromFields(moved, fieldsFor(baked), options());
    const Medium medium{0.25, 0.2, 0.0};
    const Vec3 underNew(1.0, 0.6, 0), underOld(0, 0.6, 0);
    // Under the moved ball's position, relative to the same spot with the
    // ball gone (a far-away pose): darker.
    const FieldSet far = FieldSet::fromFields(twoSpheres(test::translation({50, 1.4, 0})), fieldsFor(baked), options());
    EXPECT_LT(set.evaluator().inScattering(underNew, {0, 0, -1}, medium.sigmaS, medium.g).x, 0.9 * far.evaluator().inScattering(underNew, {0, 0, -1}, medium.sigmaS, medium.g).x);
    EXPECT_NEAR(set.evaluator().inScattering(underOld, {0, 0, -1}, medium.sigmaS, medium.g).x, far.evaluator().inScattering(underOld, {0, 0, -1}, medium.sigmaS, medium.g).x,
                0.1 * far.evaluator().inScattering(underOld, {0, 0, -1}, medium.sigmaS, medium.g).x);
}

TEST(FieldSet, MixedOrdersAreRefused) {
    const scene::Scene s = twoSpheres();
    std::vector<NamedField> f = fieldsFor(s);
    f[2].field = test::makeSphereField(FieldKind::ObjectOcclusion, s, 1, 0.4, 0, 4, smallLayout());
    EXPECT_EQ(errorOf([&] { FieldSet::fromFields(s, std::move(f), options()); }),
              "Ball.oof.vdb: SH order L = 4 differs from Lamp.srf.vdb (L = 3); bake every asset with one order");
}

TEST(RenderSetup, CameraSelection) {
    scene::Scene s = twoSpheres();
    EXPECT_EQ(selectCamera(s, "").name, "cam");
    EXPECT_EQ(selectCamera(s, "side").name, "side");
    EXPECT_EQ(selectCamera(s, "1").name, "side");
    EXPECT_EQ(errorOf([&] { selectCamera(s, "7"); }), "analytic.gltf: camera index 7 out of range (2 cameras)");
    EXPECT_EQ(errorOf([&] { selectCamera(s, "top"); }),
              "analytic.gltf: no camera named \"top\" (cameras: \"cam\", \"side\")");
    s.cameras.clear();
    EXPECT_EQ(errorOf([&] { selectCamera(s, ""); }),
              "analytic.gltf: no camera (the scene has no perspective camera; pass one in the glTF)");
    RenderSettings settings;
    EXPECT_EQ(errorOf([&] { render(s, "anywhere", settings); }),
              "analytic.gltf: no camera (the scene has no perspective camera; pass one in the glTF)");
}

TEST(RenderSetup, PinholeCameraFollowsGltf) {
    const scene::Camera cam = test::lookAt("cam", {0, 0, 5}, {0, 0, 0}, 0.8);
    const PinholeCamera c(cam, 200, 100);
    const Vec3 centre = c.direction(100, 50);
    EXPECT_NEAR(centre.z, -1, 1e-12);
    const Vec3 top = c.direction(100, 0); // top edge: +Y at half the vertical fov
    EXPECT_NEAR(std::atan2(top.y, -top.z), 0.4, 1e-12);
    const Vec3 right = c.direction(200, 50); // aspect = width / height
    EXPECT_NEAR(right.x / -right.z, 2 * std::tan(0.4), 1e-12);
}

TEST(RenderSetup, MediumFlagsOverrideScene) {
    scene::Scene s = twoSpheres();
    RenderSettings settings;
    Medium m = resolveMedium(s, settings);
    EXPECT_EQ(m.sigmaT, 0.25);
    EXPECT_EQ(m.sigmaS, 0.2);
    EXPECT_EQ(m.g, 0.3);
    settings.sigmaT = 0.5;
    settings.g = -0.2;
    m = resolveMedium(s, settings);
    EXPECT_EQ(m.sigmaT, 0.5);
    EXPECT_EQ(m.sigmaS, 0.2);
    EXPECT_EQ(m.g, -0.2);
    s.medium = {};
    m = resolveMedium(s, RenderSettings{});
    EXPECT_EQ(m.sigmaT, 0.1);
    EXPECT_EQ(m.sigmaS, 0.1); // albedo 1 by default
    settings = {};
    settings.sigmaS = 0.2;
    EXPECT_EQ(errorOf([&] { resolveMedium(s, settings); }),
              "analytic.gltf: medium: sigma_s = 0.200000 exceeds sigma_t = 0.100000 (albedo above 1)");
}

// ---------------------------------------------------------------------------
// The command line: assets on disk, a glTF scene, exit codes and messages.

// Runs through haze-view when its main dispatches `render`, else in process
// through runRender() (same code, stderr captured by GoogleTest).
class RenderCommand : public ::testing::Test {
protected:
    void SetUp() override {
        const test::CommandResult help = test::runCommand(std::string(HAZE_VIEW_EXE) + " render --help", dir());
        mViaExe = help.out.find("Usage: haze-view render") != std::string::npos;
    }
    bool mViaExe = false;
    static std::filesystem::path dir() {
        static const std::filesystem::path d = test::freshTestDir("render_command");
        return d;
    }
    // Writes the scene as glTF, loads it back (names and hashes as imported)
    // and bakes its analytic fields to disk.
    std::string writeSceneAndFields(const scene::Scene& s, bool camera, const std::string& name,
                                    double bakeSigmaT = 0.25) {
        const std::filesystem::path scenePath = dir() / (name + ".gltf");
        test::writeGltf(scenePath.string(), s, camera);
        const scene::Scene loaded = scene::loadScene(scenePath.string());
        const std::filesystem::path fields = dir() / (name + "_fields");
        std::filesystem::create_directories(fields);
        for (const NamedField& f : fieldsFor(loaded, bakeSigmaT)) writeField(f.field, (fields / f.path).string());
        return scenePath.string();
    }
    test::CommandResult run(const std::string& args) {
        if (mViaExe) return test::runCommand(std::string(HAZE_VIEW_EXE) + " render " + args, dir());
        // Split like /bin/sh for the single-quoted words shellQuote() makes.
        std::vector<std::string> words{"render"};
        std::string word;
        bool quoted = false, any = false;
        for (char c : args) {
            if (c == '\'') {
                quoted = !quoted;
                any = true;
            } else if (c == ' ' && !quoted) {
                if (any) words.push_back(word);
                word.clear();
                any = false;
            } else {
                word += c;
                any = true;
            }
        }
        if (any) words.push_back(word);
        std::vector<char*> argv;
        for (std::string& w : words) argv.push_back(w.data());
        test::CommandResult r;
        ::testing::internal::CaptureStderr();
        r.exitCode = runRender(int(argv.size()), argv.data());
        r.err = ::testing::internal::GetCapturedStderr();
        return r;
    }
};

TEST_F(RenderCommand, RendersBothMethods) {
    const std::string scenePath = writeSceneAndFields(twoSpheres(), true, "ok");
    const std::string out = (dir() / "ok.exr").string();
    test::CommandResult r =
        run(test::shellQuote(scenePath) + " --fields " + test::shellQuote((dir() / "ok_fields").string()) + " -o " +
            test::shellQuote(out) + " --width 32 --height 24 --planes 16 -q");
    ASSERT_EQ(r.exitCode, 0) << r.err;
    EXPECT_EQ(r.err, "");
    const Image image = readExr(out);
    for (const char* layer : {"airlight", "surface", "combined", "depth"}) EXPECT_NE(image.find(layer), nullptr) << layer;
    r = run(test::shellQuote(scenePath) + " --method reference --spp 4 -o " + test::shellQuote(out) +
            " --width 16 --height 12 --half -q");
    ASSERT_EQ(r.exitCode, 0) << r.err;
}

TEST_F(RenderCommand, BadInputExitsOneWithTheReason) {
    const std::string scenePath = writeSceneAndFields(twoSpheres(), true, "bad");
    const std::string fields = (dir() / "bad_fields").string();
    const std::string out = " -o " + test::shellQuote((dir() / "bad.exr").string()) + " --width 8 --height 6";

    // Missing asset.
    std::filesystem::rename(dir() / "bad_fields" / "Ball.oof.vdb", dir() / "Ball.oof.vdb.away");
    test::CommandResult r = run(test::shellQuote(scenePath) + " --fields " + test::shellQuote(fields) + out);
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_NE(r.err.find("Ball.oof.vdb: missing asset for object \"Ball\""), std::string::npos) << r.err;

    // Wrong kind: an OOF named as the lamp's SRF.
    std::filesystem::rename(dir() / "Ball.oof.vdb.away", dir() / "bad_fields" / "Ball.oof.vdb");
    std::filesystem::copy_file(dir() / "bad_fields" / "Lamp.oof.vdb", dir() / "bad_fields" / "Lamp.srf.vdb",
                               std::filesystem::copy_options::overwrite_existing);
    r = run(test::shellQuote(scenePath) + " --fields " + test::shellQuote(fields) + out);
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_NE(r.err.find("Lamp.srf.vdb: wrong kind: expected an SRF"), std::string::npos) << r.err;

    // Stale asset: the ball's mesh changed after the bake.
    const std::string stalePath = writeSceneAndFields(twoSpheres(), true, "stale");
    scene::Scene edited = twoSpheres();
    edited.objects[1].positions[5].x += 0.01;
    test::writeGltf(stalePath, edited, true);
    r = run(test::shellQuote(stalePath) + " --fields " + test::shellQuote((dir() / "stale_fields").string()) + out);
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_NE(r.err.find("Ball.oof.vdb: stale asset for object \"Ball\": mesh changed since the bake (hash "),
              std::string::npos)
        << r.err;

    // An asset baked for another object.
    const std::string otherPath = writeSceneAndFields(twoSpheres(), true, "other");
    std::filesystem::copy_file(dir() / "other_fields" / "Lamp.oof.vdb", dir() / "other_fields" / "Ball.oof.vdb",
                               std::filesystem::copy_options::overwrite_existing);
    r = run(test::shellQuote(otherPath) + " --fields " + test::shellQuote((dir() / "other_fields").string()) + out);
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_NE(r.err.find("Ball.oof.vdb: the asset was baked for object \"Lamp\", not \"Ball\""), std::string::npos)
        << r.err;

    // σt mismatch, then allowed with a warning.
    const std::string sigmaPath = writeSceneAndFields(twoSpheres(), true, "sigma", 0.5);
    const std::string sigmaFields = test::shellQuote((dir() / "sigma_fields").string());
    r = run(test::shellQuote(sigmaPath) + " --fields " + sigmaFields + out);
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_NE(r.err.find("was baked with sigma_t = 0.5 1/m but the render uses sigma_t = 0.25 1/m"), std::string::npos)
        << r.err;
    r = run(test::shellQuote(sigmaPath) + " --fields " + sigmaFields + out + " --allow-sigma-mismatch");
    EXPECT_EQ(r.exitCode, 0) << r.err;
    EXPECT_NE(r.err.find("warning:"), std::string::npos) << r.err;
    r = run(test::shellQuote(sigmaPath) + " --fields " + sigmaFields + out + " --sigma-t 0.5 --sigma-s 0.4");
    EXPECT_EQ(r.exitCode, 0) << r.err; // flags override the scene's medium

    // No camera.
    const std::string noCamera = writeSceneAndFields(twoSpheres(), false, "nocam");
    r = run(test::shellQuote(noCamera) + " --fields " + test::shellQuote((dir() / "nocam_fields").string()) + out);
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_NE(r.err.find("nocam.gltf: no camera (the scene has no perspective camera; pass one in the glTF)"),
              std::string::npos)
        << r.err;

    // Usage errors exit 2.
    r = run(test::shellQuote(scenePath) + " --bogus" + out);
    EXPECT_EQ(r.exitCode, 2);
    EXPECT_NE(r.err.find("not expected: --bogus"), std::string::npos) << r.err;
}

// FieldSet::integrate against the fields evaluated one by one (Field::evaluate)
// and multiplied in double precision: S·(O·k) below the ball, where it lies
// between the lamp and the point, S·k beside the lamp, where it cannot (no
// OOF applies), and exactly 0 above the lamp, where its SRF is made zero as
// behind a one-sided emitter: there every corner of the point is a zero
// sample and the renderer skips the light; at the rows next to the zero ones
// some corners are zero and it must not. The single-precision path differs by
// float rounding: 1e-5 of Σ|terms|.
TEST(FieldSet, IntegrateIsTheProductOfTheInterpolatedFields) {
    const scene::Scene s = twoSpheres();
    std::vector<NamedField> fields = fieldsFor(s);
    Field& srf = fields[0].field;
    const int n = srf.coefficientCount();
    for (int i = 0; i < srf.layout.nShells; ++i)
        for (int j = 0; j < srf.layout.nTheta / 2; ++j) // the hemisphere toward +Y
            for (int k = 0; k < srf.layout.nPhi; ++k) std::fill_n(srf.sample(i, j, k), 3 * n, 0.f);
    const Field srfCopy = srf, ballOof = fields[2].field;
    const FieldSet set = FieldSet::fromFields(s, fields, options());
    FieldEvaluator::Scratch scratch(set.evaluator());
    std::vector<float> kernel(std::size_t(n) * 2);
    set.evaluator().phaseCoefficients(normalize(Vec3(0.3, -0.2, -1)), 0.3, kernel.data());
    const std::vector<double> k(kernel.begin(), kernel.begin() + n);
    std::vector<double> ok(static_cast<std::size_t>(n));

    std::vector<Vec3> points;
    std::vector<int> family; // 0: below the ball, 1: beside the lamp, 2: above the lamp
    for (double x : {-0.15, 0.0, 0.2})
        for (double z : {-0.1, 0.05}) {
            for (double y : {-0.5, 0.2, 0.8}) points.push_back({x, y, z}), family.push_back(0);
            for (double y : {3.4, 4.0, 5.0}) points.push_back({x, y, z}), family.push_back(2);
        }
    for (double phi = 0; phi < 6.28; phi += 0.7)
        for (double dy : {-0.3, -0.1, 0.0, 0.1, 0.3}) // polar rows 3 and 4 of 8 about the lamp: zero and not
            points.push_back({1.5 * std::sin(phi), 2.5 + dy, 1.5 * std::cos(phi)}), family.push_back(1);

    int zeroSeen = 0, mixedSeen = 0;
    std::vector<Vec3> one(points.size());
    for (std::size_t p = 0; p < points.size(); ++p) {
        one[p] = set.evaluator().integrate(points[p], kernel.data(), -1, scratch);
        std::vector<float> sf(static_cast<std::size_t>(3 * n)), of(static_cast<std::size_t>(n));
        srfCopy.evaluate(points[p], sf.data());
        ballOof.evaluate(points[p], of.data());
        std::vector<double> o(of.begin(), of.end());
        sh::product(srfCopy.shOrder, o.data(), k.data(), ok.data());
        const std::vector<double>& factor = family[p] == 0 ? ok : k;
        for (int c = 0; c < 3; ++c) {
            double expected = 0, scale = 1e-30;
            for (int m = 0; m < n; ++m) {
                expected += double(sf[std::size_t(c * n + m)]) * factor[std::size_t(m)];
                scale += std::abs(double(sf[std::size_t(c * n + m)]) * factor[std::size_t(m)]);
            }
            if (family[p] == 2) {
                ASSERT_EQ(expected, 0.0) << "point " << p << " is not in the zero region";
                EXPECT_EQ(one[p][c], 0.0) << "point " << p;
            } else {
                EXPECT_NEAR(one[p][c], expected, 1e-5 * scale) << "point " << p << " family " << family[p];
            }
            if (c == 0 && family[p] == 1) (expected == 0 ? zeroSeen : mixedSeen) += 1;
        }
    }
    // The side ring crosses the edge of the zero region: both kinds occur.
    EXPECT_GT(zeroSeen, 0);
    EXPECT_GT(mixedSeen, 0);
    // integrateMany over all of them at once (16-lane passes, a partial last
    // one) equals the one-point calls exactly.
    std::vector<Vec3> many(points.size());
    set.evaluator().integrateMany(points.data(), int(points.size()), kernel.data(), 0, -1, scratch, many.data());
    for (std::size_t p = 0; p < points.size(); ++p)
        for (int c = 0; c < 3; ++c) EXPECT_EQ(many[p][c], one[p][c]) << "point " << p;
}

// Four lamps in a row and a point beyond the last: lamps 2–4 lie between the
// others and the point, lamp 1 between none. Each light sees the product of
// the other lights' OOFs that apply, formed as prefix ⊗ suffix in scene order
// (FieldSet's O(m) chains): lamp 1 sees (O₂ ⊗ O₃) ⊗ O₄, lamp 2 O₃ ⊗ O₄,
// lamp 3 O₂ ⊗ O₄, lamp 4 O₂ ⊗ O₃. Checked against the fields evaluated one by
// one and multiplied in double precision.
TEST(FieldSet, EachLightSeesTheOtherLightsOofs) {
    scene::Scene s = test::baseScene({5, 4, 3});
    const double xs[4] = {-2.4, -1.2, 0.0, 1.2};
    for (int i = 0; i < 4; ++i)
        s.objects.push_back(test::uvSphere("Lamp" + std::to_string(i + 1), 0.3, 10, 20, 1, test::translation({xs[i], 2.5, 0})));
    s.medium.sigmaT = 0.25;
    std::vector<NamedField> fields;
    test::LayoutSpec spec = smallLayout();
    spec.nTheta = 16;
    spec.nPhi = 16;
    for (std::size_t i = 0; i < 4; ++i) {
        const std::string name = "Lamp" + std::to_string(i + 1);
        fields.push_back({name + ".srf.vdb", test::makeSphereField(FieldKind::SourceRadiance, s, i, 0.3, 0.25, 3, spec)});
        fields.push_back({name + ".oof.vdb", test::makeSphereField(FieldKind::ObjectOcclusion, s, i, 0.3, 0, 3, spec)});
    }
    const std::vector<NamedField> copies = fields;
    const FieldSet set = FieldSet::fromFields(s, fields, options());
    FieldEvaluator::Scratch scratch(set.evaluator());
    const int n = set.coefficientCount();
    std::vector<float> kernel(static_cast<std::size_t>(n));
    set.evaluator().phaseCoefficients(normalize(Vec3(-1, 0.1, 0.2)), 0.3, kernel.data());
    const std::vector<double> k(kernel.begin(), kernel.end());
    const int order = set.order();
    auto evaluate = [&](int field, const Vec3& x) {
        const Field& f = copies[std::size_t(field)].field;
        std::vector<float> v(static_cast<std::size_t>(f.sampleStride()));
        f.evaluate(x, v.data());
        return std::vector<double>(v.begin(), v.end());
    };
    auto times = [&](const std::vector<double>& a, const std::vector<double>& b) {
        std::vector<double> c(static_cast<std::size_t>(n));
        sh::product(order, a.data(), b.data(), c.data());
        return c;
    };
    for (const Vec3& x : {Vec3(2.3, 2.5, 0.0), Vec3(2.6, 2.45, 0.05), Vec3(3.2, 2.55, -0.05)}) {
        std::vector<double> o[4];
        for (int i = 0; i < 4; ++i) o[i] = evaluate(2 * i + 1, x);
        const std::vector<double> seen[4] = {times(times(o[1], o[2]), o[3]), times(o[2], o[3]), times(o[1], o[3]),
                                             times(o[1], o[2])};
        Vec3 expected;
        double scale = 1e-30;
        for (int l = 0; l < 4; ++l) {
            const std::vector<double> srf = evaluate(2 * l, x), ok = times(seen[l], k);
            for (int c = 0; c < 3; ++c)
                for (int m = 0; m < n; ++m) {
                    expected[c] += srf[std::size_t(c * n + m)] * ok[std::size_t(m)];
                    scale += std::abs(srf[std::size_t(c * n + m)] * ok[std::size_t(m)]);
                }
        }
        const Vec3 got = set.evaluator().integrate(x, kernel.data(), -1, scratch);
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], expected[c], 2e-5 * scale) << "x = " << x.x << " channel " << c;
        EXPECT_GT(expected[0], 0);
    }
}

} // namespace
} // namespace haze::view
