// The proxy method with occluder proxies (docs/method.md §4.1, format/SPEC.md
// §6.9, occluder_clip.h): polygon lights clipped exactly by the convex pieces
// of the objects between, for the airlight and the surfaces, against the
// reference (docs/method.md §5), with every asset baked by haze::bake (which
// writes an occluder proxy wherever one fits). Each case prints the figure
// with the occluder proxies turned off (RenderSettings::useOccluderProxies),
// the fields' SH ratio for every shadow, beside the asserted one.

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "analytic_fields.h"
#include "baked_scene_util.h"

namespace haze::view {
namespace {

namespace fs = std::filesystem;

std::vector<NamedField> bakeInto(const scene::Scene& s, const std::string& name, int order,
                                 const std::vector<std::string>& only = {}) {
    bake::BakeParameters parameters;
    parameters.nShells = 24;
    parameters.nTheta = 24;
    parameters.nPhi = 48;
    parameters.shOrder = order;
    parameters.only = only;
    return test::bakeAssets(s, parameters, fs::path(HAZE_BINARY_DIR) / "test-cache" / name);
}

using haze::test::fieldsOf;
using haze::test::Reference;
using haze::test::referenceMean;
using haze::test::relativeRmse;

// ---- (a) An eclipse: a 0.6 m square light facing down, a ball on the line
// from the camera to it, g = 0.9 (the forward lobe sees the ball's silhouette
// against the light sharply, which the L = 4 fields cannot resolve).
constexpr double kSigmaT = 0.25, kSigmaS = 0.2;

scene::Scene eclipseScene() {
    scene::Scene s = test::baseScene({5, 4, 3});
    scene::Object light = test::floorQuad("Panel", 2.5, 0.3, 1);
    for (auto& t : light.triangles) std::swap(t[1], t[2]); // emitting downward
    s.objects.push_back(light);
    s.objects.push_back(test::uvSphere("Ball", 0.25, 16, 32, 0, test::translation({0, 1.75, 2.0})));
    s.cameras.push_back(test::lookAt("cam", {0, 1.0, 4.0}, {0, 2.5, 0}, 0.6));
    s.medium.sigmaT = kSigmaT;
    s.medium.sigmaS = kSigmaS;
    s.medium.g = 0.9;
    return s;
}

RenderSettings smallSettings(int spp) {
    RenderSettings r;
    r.width = 48;
    r.height = 36;
    r.planes = 256;
    r.latticeWidth = 48;
    r.latticeHeight = 36;
    r.spp = spp;
    r.threads = 2;
    return r;
}

/// The airlight bound with occluder proxies: U is exact over the light and
/// the ball is clipped exactly (its proxy's fit error aside), so what is left
/// is the SRF's DC interpolation and the sample planes (~1-2% in ProxyAccuracy).
constexpr double kEclipseBound = 0.05;

TEST(OccluderProxyRender, EclipseAirlightWithinFivePercent) {
    const scene::Scene s = eclipseScene();
    const std::vector<NamedField> assets = bakeInto(s, "occluder_proxy_eclipse", 4);
    const FieldSet fields = fieldsOf(s, assets, kSigmaT);
    bool clipped = false;
    for (const FieldEvaluator::LightNote& note : fields.evaluator().lightNotes()) {
        std::printf("%s: %s\n", note.object.c_str(), note.text.c_str());
        ASSERT_TRUE(note.usesProxy) << note.text;
        clipped |= note.text.find("occluder proxies of 1 object clip it") != std::string::npos;
    }
    ASSERT_TRUE(clipped) << "the ball's occluder proxy is not used";
    const Reference ref = referenceMean(s, smallSettings(3072));
    RenderSettings r = smallSettings(1);
    const double with = relativeRmse(renderFields(s, fields, r), ref.image);
    r.useOccluderProxies = false;
    const double without = relativeRmse(renderFields(s, fields, r), ref.image);
    std::printf(
        "eclipse (quad light, ball, g = 0.9, L = 4): airlight relative RMSE with occluder proxies %.2f%%, "
        "without %.2f%% (reference 2 x 3072 spp, noise %.2f%%)\n",
        100 * with, 100 * without, 100 * ref.noise);
    EXPECT_LT(ref.noise, kEclipseBound / 3) << "the reference is too noisy to measure the bound";
    EXPECT_LT(with, kEclipseBound);
}

// ---- (b), (c) The example scene (examples/table), baked at L = 4.
class OccluderProxyTable : public ::testing::Test {
protected:
    static void SetUpTestSuite() {
        sScene =
            new scene::Scene(scene::loadScene(std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf"));
        sAssets = new std::vector<NamedField>();
        for (const bool lights : {true, false}) {
            std::vector<std::string> only;
            for (const scene::Object& object : sScene->objects)
                if (object.isLight(sScene->materials) == lights) only.push_back(object.name);
            std::vector<NamedField> part = bakeInto(
                *sScene, std::string("occluder_proxy_table/") + (lights ? "lights" : "objects"), 4, only);
            for (NamedField& f : part)
                if (std::find(only.begin(), only.end(), f.field.metadata.nodeName) != only.end())
                    sAssets->push_back(std::move(f));
        }
    }
    static void TearDownTestSuite() {
        delete sAssets;
        delete sScene;
        sAssets = nullptr;
        sScene = nullptr;
    }
    static FieldSet fields(const scene::Scene& s) { return fieldsOf(s, *sAssets, *sScene->medium.sigmaT); }
    static RenderSettings settings(int spp) {
        RenderSettings r;
        r.width = 96;
        r.height = 72;
        r.planes = 128;
        r.latticeWidth = 96;
        r.latticeHeight = 72;
        r.spp = spp;
        r.threads = 2;
        r.g = 0.3;
        return r;
    }
    static scene::Scene* sScene;
    static std::vector<NamedField>* sAssets;
};
scene::Scene* OccluderProxyTable::sScene = nullptr;
std::vector<NamedField>* OccluderProxyTable::sAssets = nullptr;

// World point seen by each pixel, from an image's depth layer.
std::vector<std::optional<Vec3>> hitPoints(const scene::Scene& s, const Image& image) {
    const PinholeCamera camera(s.cameras[0], image.width, image.height);
    const std::vector<float>& depth = image.find("depth")->pixels;
    std::vector<std::optional<Vec3>> out(depth.size());
    for (int y = 0; y < image.height; ++y)
        for (int x = 0; x < image.width; ++x) {
            const std::size_t i = std::size_t(y) * std::size_t(image.width) + std::size_t(x);
            if (std::isfinite(depth[i]))
                out[i] = camera.origin() + camera.pixelDirection(x, y) * double(depth[i]);
        }
    return out;
}

// The floor in the table's umbra and beside it, as in
// ExampleScene.ShadowShaftFactorMatchesReference (example_scene_test.cpp).
bool behind(const Vec3& p) { return p.y < 0.01 && std::abs(p.x) < 0.45 && std::abs(p.z) < 0.3; }
bool beside(const Vec3& p) {
    return p.y < 0.01 && std::abs(p.x) > 1.2 && std::abs(p.x) < 1.7 && std::abs(p.z) < 0.3;
}

template <class In>
double meanOver(const Image& im, const std::vector<std::optional<Vec3>>& hits, In&& in, const char* layer,
                int& count) {
    const std::vector<float>& v = im.find(layer)->pixels;
    double sum = 0;
    count = 0;
    for (std::size_t i = 0; i < hits.size(); ++i)
        if (hits[i] && in(*hits[i])) {
            sum += double(v[i * 3]) + v[i * 3 + 1] + v[i * 3 + 2];
            ++count;
        }
    return sum / std::max(count, 1);
}

/// The umbra's surface radiance relative to the lit floor beside the table:
/// in the umbra the light is wholly hidden by the table top (the exact
/// clipping gives 0 there), so what remains is the surfaces' other light
/// (none in this renderer: no interreflection) and the 32-gon / float
/// rounding of the clipping; 10% is the bound.
constexpr double kUmbraBound = 0.10;

TEST_F(OccluderProxyTable, FloorUnderTheTableIsInUmbra) {
    const scene::Scene& s = *sScene;
    const FieldSet f = fields(s);
    for (const FieldEvaluator::LightNote& note : f.evaluator().lightNotes())
        std::printf("%s: %s\n", note.object.c_str(), note.text.c_str());
    RenderSettings r = settings(1);
    const Image with = renderFields(s, f, r);
    r.useOccluderProxies = false;
    const Image without = renderFields(s, f, r);
    const std::vector<std::optional<Vec3>> hits = hitPoints(s, with);
    int nBehind = 0, nBeside = 0;
    const double ratioWith =
        meanOver(with, hits, behind, "surface", nBehind) / meanOver(with, hits, beside, "surface", nBeside);
    const double ratioWithout = meanOver(without, hits, behind, "surface", nBehind) /
                                meanOver(without, hits, beside, "surface", nBeside);
    std::printf(
        "floor under the table / beside it, surface radiance: with occluder proxies %.4f, without %.4f "
        "(%d pixels under, %d beside)\n",
        ratioWith, ratioWithout, nBehind, nBeside);
    ASSERT_GE(nBehind, 20);
    ASSERT_GE(nBeside, 20);
    EXPECT_LT(ratioWith, kUmbraBound);

    // The per-point cost of the airlight with and without the clipping, on a
    // 64 x 64 grid of points in the plane z = 0.1 around the table (one
    // thread), and a point's value not depending on the batch it is in.
    const FieldEvaluator& e = f.evaluator();
    std::vector<Vec3> points, views;
    for (int i = 0; i < 64; ++i)
        for (int j = 0; j < 64; ++j) {
            points.push_back(Vec3(-1.6 + 3.2 * (i + 0.5) / 64, 1.9 * (j + 0.5) / 64, 0.1));
            views.push_back(normalize(points.back() - Vec3(0, 1.2, 4)));
        }
    const int count = int(points.size());
    std::vector<Vec3> out(points.size()), outWithout(points.size());
    FieldEvaluator::Scratch scratch(e);
    std::vector<float> phase(points.size() * std::size_t(e.coefficientCount()));
    for (int p = 0; p < count; ++p)
        e.phaseCoefficients(views[std::size_t(p)], 0.3,
                            phase.data() + std::size_t(p) * std::size_t(e.coefficientCount()));
    PointViews pv;
    pv.directions = views.data();
    pv.phase = phase.data();
    auto time = [&](bool proxies, std::vector<Vec3>& into) {
        const auto start = std::chrono::steady_clock::now();
        for (int rep = 0; rep < 5; ++rep)
            e.inScatteringMany(points.data(), count, pv, 1.0, 0.3, InScatterMethod::Proxy, scratch,
                               into.data(), proxies);
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() /
               (5.0 * count);
    };
    const double withCost = time(true, out), withoutCost = time(false, outWithout);
    std::printf("airlight per point (%d points around the table, one thread): with occluder proxies %.0f ns, "
                "without %.0f ns\n",
                count, 1e9 * withCost, 1e9 * withoutCost);
    for (int p = 0; p < count; p += 97) {
        Vec3 one;
        PointViews single;
        single.directions = &views[std::size_t(p)];
        single.phase = phase.data() + std::size_t(p) * std::size_t(e.coefficientCount());
        e.inScatteringMany(&points[std::size_t(p)], 1, single, 1.0, 0.3, InScatterMethod::Proxy, scratch,
                           &one, true);
        EXPECT_EQ(one.x, out[std::size_t(p)].x) << "point " << p;
        EXPECT_EQ(one.z, out[std::size_t(p)].z) << "point " << p;
    }
}

/// The shadow shaft's darkening (behind / beside, each with the table over
/// without it) against the reference's: the 3%. The reference's own
/// noise in the factor is printed (half the difference of the two seeds' factors).
constexpr double kShaftBound = 0.03;

TEST_F(OccluderProxyTable, ShadowShaftFactorWithinThreePercent) {
    const scene::Scene& s = *sScene;
    scene::Scene open = s;
    std::erase_if(open.objects, [](const scene::Object& o) { return o.name == "Table"; });
    ASSERT_EQ(open.objects.size() + 1, s.objects.size());
    const Reference ref = referenceMean(s, settings(512));
    const Reference refOpen = referenceMean(open, settings(512));
    const FieldSet f = fields(s), fOpen = fields(open);
    RenderSettings r = settings(1);
    const Image with = renderFields(s, f, r), withOpen = renderFields(open, fOpen, r);
    r.useOccluderProxies = false;
    const Image without = renderFields(s, f, r), withoutOpen = renderFields(open, fOpen, r);
    const std::vector<std::optional<Vec3>> hits = hitPoints(s, ref.image);
    int nBehind = 0, nBeside = 0;
    auto darkening = [&](const Image& a, const Image& b) {
        const double fb =
            meanOver(a, hits, behind, "airlight", nBehind) / meanOver(b, hits, behind, "airlight", nBehind);
        const double fs =
            meanOver(a, hits, beside, "airlight", nBeside) / meanOver(b, hits, beside, "airlight", nBeside);
        std::printf("  airlight with/without the table: behind %.4f, beside %.4f (behind %.4g vs %.4g)\n", fb,
                    fs, meanOver(a, hits, behind, "airlight", nBehind),
                    meanOver(b, hits, behind, "airlight", nBehind));
        return fb / fs;
    };
    const double refFactor = darkening(ref.image, refOpen.image);
    const double noise =
        0.5 * std::abs(darkening(ref.first, refOpen.first) - darkening(ref.second, refOpen.second));
    const double factorWith = darkening(with, withOpen), factorWithout = darkening(without, withoutOpen);
    std::printf(
        "shadow shaft darkening: reference %.4f (seed noise %.4f), with occluder proxies %.4f (%.2f%%), "
        "without %.4f (%.2f%%); %d pixels behind, %d beside\n",
        refFactor, noise, factorWith, 100 * (factorWith / refFactor - 1), factorWithout,
        100 * (factorWithout / refFactor - 1), nBehind, nBeside);
    ASSERT_GE(nBehind, 20);
    ASSERT_GE(nBeside, 20);
    EXPECT_LT(refFactor, 0.95);
    EXPECT_LT(noise, kShaftBound * refFactor / 3) << "the reference is too noisy to measure the bound";
    EXPECT_NEAR(factorWith, refFactor, kShaftBound * refFactor);
}

} // namespace
} // namespace haze::view
