// The fields method (docs/method.md §4) against the reference (docs/method.md §5) on
// the example scene (examples/table: a one-sided 0.6 m area light above a
// table on a floor, σt = 0.1, σs = 0.08, g = 0.3), baked in-process by
// haze::bake. Unlike render_fields_test.cpp (exact projections of spheres),
// everything here is the product: baked, sampled assets with their projection
// noise, the table's and the floor's OOFs, the renderer's sample planes.
//
// One bake at L = 6 serves every order: the baker's projection is linear and
// orthonormal per coefficient, so the first L² coefficients of the L = 6
// assets are the L-order assets baked with the same rays (truncation is the
// L-order projection). The assets are cached in the build tree
// (bake()'s cache key skips unchanged assets), shared by the test cases of
// this file, which ctest runs as separate processes.

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "haze/bake/bake.h"
#include "haze/format/asset_name.h"
#include "haze/format/field_io.h"
#include "haze/view/compare.h"
#include "haze/view/render.h"

namespace haze::view {
namespace {

namespace fs = std::filesystem;

constexpr int kBakeOrder = 6;
constexpr int kShells = 24, kTheta = 24, kPhi = 48;
/// The bake's automatic estimators (quadrature SRF, silhouette-cell OOFs)
/// at the default noise target: recorded projection noise at most 1e-3 of
/// the RMS DC term in every shell (haze:projection_noise), far below the
/// render errors measured here.
constexpr int kWidth = 96, kHeight = 72;
constexpr int kSpp = 512; // per seed; two seeds per reference
/// The bound asserted on the L = 4 airlight relative RMSE at g = 0.3
/// (measured 5.1%, see README "Accuracy"): the margin covers the reference
/// noise (~1.4%, in quadrature) and changes of the bake's ray sets.
constexpr double kL4Bound = 0.07;
/// The bound on the shadow shaft's darkening factor, fields / reference − 1.
constexpr double kShadowBound = 0.05;

double seconds(std::chrono::steady_clock::time_point since) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// The first order² coefficients of every channel of `field`.
Field truncated(const Field& field, int order) {
    Field out;
    out.kind = field.kind;
    out.shOrder = order;
    out.layout = field.layout;
    out.metadata = field.metadata;
    out.allocate();
    const int channels = field.channelCount(), nIn = field.coefficientCount(), nOut = out.coefficientCount();
    for (std::size_t s = 0; s < field.layout.sampleCount(); ++s)
        for (int c = 0; c < channels; ++c)
            std::copy_n(field.coefficients.data() + (s * channels + std::size_t(c)) * std::size_t(nIn), nOut,
                        out.coefficients.data() + (s * channels + std::size_t(c)) * std::size_t(nOut));
    return out;
}

class ExampleScene : public ::testing::Test {
protected:
    static void SetUpTestSuite() {
        const auto start = std::chrono::steady_clock::now();
        sScene = new scene::Scene(scene::loadScene(std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf"));
        // Lights (SRF + OOF) and the other objects in two folders (one manifest each).
        const fs::path cache = fs::path(HAZE_BINARY_DIR) / "test-cache" / "example_scene";
        int written = 0, skipped = 0;
        sFields = new std::vector<NamedField>();
        for (const bool lights : {true, false}) {
            bake::BakeParameters parameters;
            parameters.nShells = kShells;
            parameters.nTheta = kTheta;
            parameters.nPhi = kPhi;
            parameters.shOrder = kBakeOrder;
            for (const scene::Object& object : sScene->objects)
                if (object.isLight(sScene->materials) == lights) parameters.only.push_back(object.name);
            const fs::path dir = cache / (lights ? "lights" : "objects");
            bake::RunOptions options;
            options.threads = 2;
            const bake::BakeReport report = bake::bake(*sScene, parameters, dir.string(), options);
            written += report.written;
            skipped += report.skipped;
            for (const std::string& name : parameters.only)
                for (FieldKind kind : {FieldKind::SourceRadiance, FieldKind::ObjectOcclusion}) {
                    if (kind == FieldKind::SourceRadiance && !lights) continue;
                    const std::string file = haze::assetFileName(name, kind);
                    sFields->push_back({file, readField((dir / file).string())});
                    std::printf("asset %-18s projection noise %.2e (%lld rays/sample)\n", file.c_str(),
                                sFields->back().field.metadata.projectionNoise,
                                static_cast<long long>(sFields->back().field.metadata.raysPerSample));
                }
        }
        std::printf("bake (%d x %d x %d, L = %d): %d written, %d cached, %.1f s\n", kShells, kTheta, kPhi, kBakeOrder,
                    written, skipped, seconds(start));
    }
    static void TearDownTestSuite() {
        delete sFields;
        delete sScene;
        sFields = nullptr;
        sScene = nullptr;
    }

    static const scene::Scene& scene() { return *sScene; }
    static double maxProjectionNoise() {
        double n = 0;
        for (const NamedField& f : *sFields) n = std::max(n, f.field.metadata.projectionNoise);
        return n;
    }
    /// The assets truncated to `order`, matched to `s` (the example scene, or
    /// it without some objects: their assets are left out).
    static FieldSet fieldsAt(int order, const scene::Scene& s = scene()) {
        std::vector<NamedField> fields;
        for (const NamedField& f : *sFields)
            for (const scene::Object& object : s.objects)
                if (f.field.metadata.nodeName == object.name) fields.push_back({f.path, truncated(f.field, order)});
        FieldSet::Options options;
        options.sigmaT = *scene().medium.sigmaT;
        return FieldSet::fromFields(s, std::move(fields), options);
    }
    /// PlainSh by default: these cases measure the paper's product (its band
    /// limit in L and g); the proxy method's cases ask for it by name.
    static RenderSettings settings(double g, std::uint64_t seed = 1,
                                   InScatterMethod method = InScatterMethod::PlainSh) {
        RenderSettings r;
        r.inScatter = method;
        r.width = kWidth;
        r.height = kHeight;
        r.planes = 128;
        r.latticeWidth = kWidth;
        r.latticeHeight = kHeight;
        r.spp = kSpp;
        r.seed = seed;
        r.threads = 2;
        r.g = g;
        return r;
    }

    static scene::Scene* sScene;
    static std::vector<NamedField>* sFields;
};
scene::Scene* ExampleScene::sScene = nullptr;
std::vector<NamedField>* ExampleScene::sFields = nullptr;

double relativeRmse(const Image& a, const Image& b, const std::string& layer, const Image* mask = nullptr) {
    CompareOptions options;
    options.layers = {layer};
    options.mask = mask;
    return compareImages(a, b, options, "fields", "reference").find(layer)->relativeRmse;
}

// Mean of two independent reference renders (seeds 1 and 2) and the relative
// RMS noise of that mean: |r1 − r2| has twice the variance of one render,
// the mean half of it, so noise(mean) = RMSE(r1, r2) / 2 (relative to its RMS).
struct Reference {
    Image image;
    double noise = 0;
};
Reference referenceMean(const scene::Scene& s, const RenderSettings& r1, const RenderSettings& r2) {
    Reference out;
    const Image a = renderReference(s, r1), b = renderReference(s, r2);
    out.image = a;
    for (Layer& layer : out.image.layers) {
        const Layer* other = b.find(layer.name);
        for (std::size_t i = 0; i < layer.pixels.size(); ++i)
            layer.pixels[i] = 0.5f * (layer.pixels[i] + other->pixels[i]);
    }
    out.noise = 0.5 * relativeRmse(a, b, "airlight");
    return out;
}

TEST_F(ExampleScene, AirlightErrorFallsWithOrder) {
    const double g = 0.3;
    const Reference ref = referenceMean(scene(), settings(g, 1), settings(g, 2));
    std::printf("reference: 2 x %d spp, airlight relative noise of the mean %.2f%%\n", kSpp, 100 * ref.noise);
    std::vector<double> air;
    for (int order : {2, 4, 6}) {
        const Image image = renderFields(scene(), fieldsAt(order), settings(g));
        air.push_back(relativeRmse(image, ref.image, "airlight"));
        std::printf("example scene, g = 0.3, L = %d: relative RMSE airlight %.2f%%, surface %.2f%%, combined %.2f%%\n",
                    order, 100 * air.back(), 100 * relativeRmse(image, ref.image, "surface"),
                    100 * relativeRmse(image, ref.image, "combined"));
    }
    // The figures measure the method, not the noise of either side.
    EXPECT_LT(ref.noise, kL4Bound / 5);
    EXPECT_LT(maxProjectionNoise(), air[2] / 2);
    EXPECT_LT(air[1], kL4Bound) << "L = 4 airlight relative RMSE against the reference";
    EXPECT_LT(air[1], air[0]) << "L = 4 vs L = 2";
    EXPECT_LT(air[2], air[1]) << "L = 6 vs L = 4";
}

// The band limit of light × phase (docs/method.md §6): the same assets, the
// phase's g swept. The reference is two seeds of kSpp at every g.
TEST_F(ExampleScene, AirlightErrorVersusG) {
    std::vector<double> e4, proxy, noise;
    for (double g : {0.0, 0.3, 0.6, 0.9}) {
        const Reference ref = referenceMean(scene(), settings(g, 1), settings(g, 2));
        const double a = relativeRmse(renderFields(scene(), fieldsAt(4), settings(g)), ref.image, "airlight");
        const double b = relativeRmse(renderFields(scene(), fieldsAt(6), settings(g)), ref.image, "airlight");
        const double p = relativeRmse(renderFields(scene(), fieldsAt(4), settings(g, 1, InScatterMethod::Proxy)),
                                      ref.image, "airlight");
        e4.push_back(a);
        proxy.push_back(p);
        noise.push_back(ref.noise);
        std::printf("example scene, g = %.1f: airlight relative RMSE L = 4 %.2f%%, L = 6 %.2f%%, L = 4 with light "
                    "proxies %.2f%% (reference noise %.2f%%)\n",
                    g, 100 * a, 100 * b, 100 * p, 100 * ref.noise);
    }
    EXPECT_LT(e4[1], e4[2]) << "g = 0.3 vs 0.6";
    EXPECT_LT(e4[2], e4[3]) << "g = 0.6 vs 0.9";
    EXPECT_LT(e4[0], e4[3]) << "g = 0 vs 0.9";
    // With light proxies the error does not grow with g beyond the noise of
    // the two references (3σ of the difference, the noises in quadrature).
    for (std::size_t i = 1; i < proxy.size(); ++i)
        EXPECT_LT(proxy[i], proxy[0] + 3 * std::hypot(noise[0], noise[i])) << "light proxies, g index " << i;
}

// The proxy method (docs/method.md §4.1) where the plain product fails: g =
// 0.9, the same assets at L = 4. The reference is raised to 2 x kSppAtG09
// spp so that its noise is at most a third of the bound.
TEST_F(ExampleScene, AirlightErrorAtG09WithProxies) {
    constexpr double kBound = 0.05;
    constexpr int kSppAtG09 = 2048;
    const double g = 0.9;
    RenderSettings r1 = settings(g, 1, InScatterMethod::Proxy), r2 = settings(g, 2, InScatterMethod::Proxy);
    r1.spp = r2.spp = kSppAtG09;
    const Reference ref = referenceMean(scene(), r1, r2);
    const FieldSet fields = fieldsAt(4);
    for (const FieldEvaluator::LightNote& note : fields.evaluator().lightNotes())
        ASSERT_TRUE(note.usesProxy) << note.object << ": " << note.text;
    const double proxy = relativeRmse(renderFields(scene(), fields, r1), ref.image, "airlight");
    const double plain = relativeRmse(renderFields(scene(), fields, settings(g)), ref.image, "airlight");
    std::printf("example scene, g = 0.9, L = 4: airlight relative RMSE proxy %.2f%%, plain SH %.2f%% (reference 2 x "
                "%d spp, noise %.2f%%)\n",
                100 * proxy, 100 * plain, kSppAtG09, 100 * ref.noise);
    EXPECT_LT(ref.noise, kBound / 3) << "the reference is too noisy to measure the bound";
    EXPECT_LT(proxy, kBound);
    EXPECT_GT(plain, 5 * proxy);
}

// World point seen by each pixel, from the reference's depth layer.
std::vector<std::optional<Vec3>> hitPoints(const scene::Scene& s, const Image& image) {
    const PinholeCamera camera(s.cameras[0], image.width, image.height);
    const std::vector<float>& depth = image.find("depth")->pixels;
    std::vector<std::optional<Vec3>> out(depth.size());
    for (int y = 0; y < image.height; ++y)
        for (int x = 0; x < image.width; ++x) {
            const std::size_t i = std::size_t(y) * std::size_t(image.width) + std::size_t(x);
            if (std::isfinite(depth[i])) out[i] = camera.origin() + camera.pixelDirection(x, y) * double(depth[i]);
        }
    return out;
}

// The shadow shaft: the rays that end on the floor under the table cross
// the table's shadow volume (umbra: from every point of the light the table
// top covers the floor within |x| < 0.45, |z| < 0.3 of its centre, legs at
// |x| = 0.55 excluded); the rays that end on the floor beside it (1.2 <
// |x| < 1.7, same z, outside the penumbra, which reaches |x| = 1.11 on the
// floor and less higher up) cross lit fog only. The darkening is the
// airlight with the table over the airlight of the same pixels without it
// (so that the light's own falloff cancels), behind relative to beside.
TEST_F(ExampleScene, ShadowShaftFactorMatchesReference) {
    const double g = 0.3;
    scene::Scene open = scene();
    std::erase_if(open.objects, [](const scene::Object& o) { return o.name == "Table"; });
    ASSERT_EQ(open.objects.size() + 1, scene().objects.size());
    const Reference ref = referenceMean(scene(), settings(g, 1), settings(g, 2));
    const Reference refOpen = referenceMean(open, settings(g, 1), settings(g, 2));
    const Image image = renderFields(scene(), fieldsAt(4), settings(g));
    const Image imageOpen = renderFields(open, fieldsAt(4, open), settings(g));

    const std::vector<std::optional<Vec3>> hits = hitPoints(scene(), ref.image);
    auto behind = [](const Vec3& p) { return p.y < 0.01 && std::abs(p.x) < 0.45 && std::abs(p.z) < 0.3; };
    auto beside = [](const Vec3& p) {
        return p.y < 0.01 && std::abs(p.x) > 1.2 && std::abs(p.x) < 1.7 && std::abs(p.z) < 0.3;
    };
    auto mean = [&](const Image& im, auto&& in, int& count, const char* layer = "airlight") {
        const std::vector<float>& air = im.find(layer)->pixels;
        double sum = 0;
        count = 0;
        for (std::size_t i = 0; i < hits.size(); ++i)
            if (hits[i] && in(*hits[i])) {
                sum += double(air[i * 3]) + air[i * 3 + 1] + air[i * 3 + 2];
                ++count;
            }
        return sum / std::max(count, 1);
    };
    int nBehind = 0, nBeside = 0;
    auto darkening = [&](const Image& with, const Image& without, const char* what) {
        const double fBehind = mean(with, behind, nBehind) / mean(without, behind, nBehind);
        const double fBeside = mean(with, beside, nBeside) / mean(without, beside, nBeside);
        std::printf("shadow shaft (%s): airlight with/without the table behind it %.3f, beside %.3f, darkening %.3f\n",
                    what, fBehind, fBeside, fBehind / fBeside);
        return fBehind / fBeside;
    };
    const double refFactor = darkening(ref.image, refOpen.image, "reference");
    const double fieldsFactor = darkening(image, imageOpen, "fields L = 4");
    std::printf("shadow shaft: %d pixels behind the table, %d beside; fields/reference %.3f\n", nBehind, nBeside,
                fieldsFactor / refFactor);
    // Surfaces lit from the fields leak light into the umbra (docs/method.md §6):
    // printed, not asserted.
    int n = 0;
    std::printf("floor under the table, surface: fields %.4g, reference %.4g; beside: fields %.4g, reference %.4g\n",
                mean(image, behind, n, "surface"), mean(ref.image, behind, n, "surface"),
                mean(image, beside, n, "surface"), mean(ref.image, beside, n, "surface"));
    ASSERT_GE(nBehind, 20);
    ASSERT_GE(nBeside, 20);
    EXPECT_LT(refFactor, 0.95); // the test has teeth: the shaft is darker
    EXPECT_NEAR(fieldsFactor, refFactor, kShadowBound * refFactor);
}

} // namespace
} // namespace haze::view
