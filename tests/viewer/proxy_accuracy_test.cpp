// The proxy method (docs/method.md §4.1: U exact from the light's proxy, times
// the shadow ratio R of the SH fields) against the reference (docs/method.md
// §5) with every asset *baked* by haze::bake, as a pipeline would: the
// spherical lamp of render_fields_test.cpp (a 0.4 m sphere, σt = 0.25,
// σs = 0.2; here 16 × 32 facets, so that its SRF is baked by quadrature in
// seconds), alone and with a ball under it. One bake (lamp and ball) serves
// both scenes and every g: the fields do not depend on g. The reference's noise is
// measured from two seeds and must be at most a third of the bound, so that
// the figure measures the method, not the reference.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "analytic_fields.h"
#include "baked_scene_util.h"

namespace haze::view {
namespace {

namespace fs = std::filesystem;

constexpr double kLampRadius = 0.4;
const Vec3 kLampCentre(0, 2.5, 0);
constexpr double kSigmaT = 0.25, kSigmaS = 0.2;
/// The bound on the sphere-light scene's airlight error, every g.
constexpr double kBound = 0.03;
/// Reference samples per pixel and seed: enough that its two-seed noise
/// (printed; README "Accuracy" has the figures) stays below kBound / 3, as asserted.
constexpr int kSpp = 1024;

scene::Scene lampScene(double g, bool ball) {
    scene::Scene s = test::baseScene({5, 4, 3});
    s.objects.push_back(test::uvSphere("Lamp", kLampRadius, 16, 32, 1, test::translation(kLampCentre)));
    if (ball) s.objects.push_back(test::uvSphere("Ball", 0.4, 16, 32, 0, test::translation({0, 1.4, 0})));
    s.cameras.push_back(test::lookAt("cam", {0, 1.3, 5.5}, {0, 1.3, 0}, 0.9));
    s.medium.sigmaT = kSigmaT;
    s.medium.sigmaS = kSigmaS;
    s.medium.g = g;
    return s;
}

// The lamp-and-ball scene baked at L = 4 on a 24 x 24 x 48 layout (the
// bake's defaults otherwise) into the build tree, once per process (and
// cached across processes by the bake's key).
const std::vector<NamedField>& bakedAssets() {
    static const std::vector<NamedField> assets = [] {
        const scene::Scene s = lampScene(0.0, true);
        bake::BakeParameters parameters;
        parameters.nShells = 24;
        parameters.nTheta = 24;
        parameters.nPhi = 48;
        parameters.shOrder = 4;
        return test::bakeAssets(s, parameters, fs::path(HAZE_BINARY_DIR) / "test-cache" / "proxy_accuracy");
    }();
    return assets;
}

RenderSettings settings(std::uint64_t seed, int spp, InScatterMethod method = InScatterMethod::Proxy) {
    RenderSettings r;
    r.width = 48;
    r.height = 36;
    r.planes = 256;
    r.latticeWidth = 48;
    r.latticeHeight = 36;
    r.spp = spp;
    r.seed = seed;
    r.threads = 2;
    r.inScatter = method;
    return r;
}

void sweep(bool ball) {
    std::vector<double> proxy, plain, noise;
    for (double g : {0.0, 0.3, 0.6, 0.9}) {
        const scene::Scene s = lampScene(g, ball);
        const FieldSet fields = test::fieldsOf(s, bakedAssets(), kSigmaT);
        for (const FieldEvaluator::LightNote& note : fields.evaluator().lightNotes())
            ASSERT_TRUE(note.usesProxy) << note.object << ": " << note.text;
        const test::Reference ref = test::referenceMean(s, settings(1, kSpp));
        proxy.push_back(test::relativeRmse(renderFields(s, fields, settings(1, 1)), ref.image));
        plain.push_back(test::relativeRmse(renderFields(s, fields, settings(1, 1, InScatterMethod::PlainSh)), ref.image));
        std::printf("sphere light%s (baked, L = 4), g = %.1f: airlight relative RMSE proxy %.2f%%, plain SH %.2f%% "
                    "(reference 2 x %d spp, noise %.2f%%)\n",
                    ball ? " + ball" : "", g, 100 * proxy.back(), 100 * plain.back(), kSpp, 100 * ref.noise);
        noise.push_back(ref.noise);
        EXPECT_LT(ref.noise, kBound / 3) << "g " << g << ": the reference is too noisy to measure the bound";
        EXPECT_LT(proxy.back(), kBound) << "g " << g;
    }
    // The plain product's band limit grows with g; the proxy's error must not
    // beyond the references' noise (3σ of the difference).
    EXPECT_GT(plain[3], 3 * proxy[3]);
    for (std::size_t i = 1; i < proxy.size(); ++i)
        EXPECT_LT(proxy[i], proxy[0] + 3 * std::hypot(noise[0], noise[i])) << "g index " << i;
}

TEST(ProxyAccuracy, BakedSphereLightWithinThreePercentAtEveryG) { sweep(false); }
TEST(ProxyAccuracy, BakedSphereLightAndBallWithinThreePercentAtEveryG) { sweep(true); }

} // namespace
} // namespace haze::view
