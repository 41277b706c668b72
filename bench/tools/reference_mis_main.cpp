// haze-reference-mis: the reference renderer's airlight noise at equal time,
// the two-strategy estimator (A, B) against the default one (A, B, C, D), at
// strong forward scattering with a small bright light and two occluders
// (issue 16). Per estimator: two seeds at a stated spp, the seconds of each
// render, the two-seed relative noise 0.5·relRMSE(seed 1, seed 2) of the
// airlight layer (the noise of one render is RMSE/√2; of their mean, RMSE/2),
// and the variance-at-equal-time ratio (noise_old²·time_old)/(noise_new²·time_new),
// times in CPU seconds of the process (one thread by default), so that the
// load of a shared machine does not enter the ratio.
//
//   haze-reference-mis [--spp N] [--width W] [--height H] [--g G] [--threads T]
// Defaults: 256 spp, 128×96 pixels (enough pixels on the light's halo that
// a few of them do not decide the two-seed noise), g = 0.9, one thread.

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <time.h>
#include <vector>

#include "haze/format/error.h"
#include "haze/view/compare.h"
#include "render_internal.h"

namespace {

using namespace haze;

void addBox(scene::Object& o, const Vec3& c, const Vec3& half) {
    const int faces[6][4][3] = {
        {{-1, -1, 1}, {1, -1, 1}, {1, 1, 1}, {-1, 1, 1}},     {{1, -1, -1}, {-1, -1, -1}, {-1, 1, -1}, {1, 1, -1}},
        {{1, -1, 1}, {1, -1, -1}, {1, 1, -1}, {1, 1, 1}},     {{-1, -1, -1}, {-1, -1, 1}, {-1, 1, 1}, {-1, 1, -1}},
        {{-1, 1, 1}, {1, 1, 1}, {1, 1, -1}, {-1, 1, -1}},     {{-1, -1, -1}, {1, -1, -1}, {1, -1, 1}, {-1, -1, 1}}};
    for (const auto& quad : faces) {
        const auto base = std::uint32_t(o.positions.size());
        for (const auto& v : quad)
            o.positions.push_back(c + Vec3(v[0] * half.x, v[1] * half.y, v[2] * half.z));
        o.triangles.push_back({base, base + 1, base + 2});
        o.triangles.push_back({base, base + 2, base + 3});
    }
    o.triangleMaterials.assign(o.triangles.size(), 0);
}

// A 0.2 m square light (L_e = 40) facing down at y = 2, two boxes below it
// whose shadow shafts cross the fog in front of the camera, a floor; the
// camera at (0, 1.3, 3.6) looks at (0, 1.2, 0), the light in its view.
scene::Scene misScene(double g) {
    scene::Scene s;
    s.sourcePath = "reference-mis.gltf";
    scene::Material grey;
    grey.name = "grey";
    grey.baseColor = {0.6, 0.6, 0.6};
    scene::Material emitter;
    emitter.name = "emitter";
    emitter.emission = {40, 40, 40};
    s.materials = {grey, emitter};
    scene::Object light;
    light.name = light.nodeName = "Light";
    const double h = 0.1;
    light.positions = {{-h, 2, -h}, {h, 2, -h}, {h, 2, h}, {-h, 2, h}}; // CCW seen from below: faces −Y
    light.triangles = {{0, 1, 2}, {0, 2, 3}};
    light.triangleMaterials = {1, 1};
    s.objects.push_back(light);
    scene::Object boxA, boxB;
    boxA.name = boxA.nodeName = "BoxA";
    addBox(boxA, {-0.25, 1.5, 0.2}, {0.1, 0.1, 0.1});
    boxB.name = boxB.nodeName = "BoxB";
    addBox(boxB, {0.3, 1.2, -0.1}, {0.15, 0.05, 0.15});
    s.objects.push_back(boxA);
    s.objects.push_back(boxB);
    scene::Object floor;
    floor.name = floor.nodeName = "Floor";
    floor.positions = {{-4, 0, -4}, {4, 0, -4}, {4, 0, 4}, {-4, 0, 4}};
    floor.triangles = {{0, 2, 1}, {0, 3, 2}};
    floor.triangleMaterials = {0, 0};
    s.objects.push_back(floor);
    scene::Camera camera;
    camera.name = "camera";
    const Vec3 eye(0, 1.3, 3.6), target(0, 1.2, 0);
    const Vec3 forward = normalize(target - eye), right = normalize(cross(forward, Vec3(0, 1, 0)));
    const Vec3 up = cross(right, forward), back = -forward;
    for (int i = 0; i < 3; ++i) {
        camera.worldFromCamera.linear.m[i][0] = right[i];
        camera.worldFromCamera.linear.m[i][1] = up[i];
        camera.worldFromCamera.linear.m[i][2] = back[i];
    }
    camera.worldFromCamera.translation = eye;
    camera.yfov = 0.8;
    s.cameras = {camera};
    s.medium.sigmaT = 0.1;
    s.medium.sigmaS = 0.08;
    s.medium.g = g;
    return s;
}

// CPU seconds of this process: on a shared machine the work, not the wait.
double cpuSeconds() {
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

struct Run {
    double seconds = 0, noise = 0, mean = 0;
};

Run measure(const scene::Scene& s, view::RenderSettings settings, unsigned strategies) {
    Run out;
    std::vector<view::Image> images;
    for (std::uint64_t seed : {1, 2}) {
        settings.seed = seed;
        const double t0 = cpuSeconds();
        images.push_back(view::detail::renderReference(s, settings, strategies));
        out.seconds += (cpuSeconds() - t0) / 2;
    }
    view::CompareOptions options;
    options.layers = {"airlight"};
    const view::CompareResult compared = view::compareImages(images[0], images[1], options, "seed 1", "seed 2");
    const view::LayerMetrics* m = compared.find("airlight");
    out.noise = 0.5 * m->relativeRmse;
    out.mean = m->referenceRms;
    return out;
}

} // namespace

int main(int argc, char** argv) {
    int spp = 256, width = 128, height = 96, threads = 1;
    double g = 0.9;
    for (int i = 1; i < argc; ++i) {
        const bool more = i + 1 < argc;
        if (!std::strcmp(argv[i], "--spp") && more) spp = std::atoi(argv[++i]);
        else if (!std::strcmp(argv[i], "--width") && more) width = std::atoi(argv[++i]);
        else if (!std::strcmp(argv[i], "--height") && more) height = std::atoi(argv[++i]);
        else if (!std::strcmp(argv[i], "--threads") && more) threads = std::atoi(argv[++i]);
        else if (!std::strcmp(argv[i], "--g") && more) g = std::atof(argv[++i]);
        else {
            std::fprintf(stderr,
                         "usage: haze-reference-mis [--spp N] [--width W] [--height H] [--g G] [--threads T]\n");
            return 2;
        }
    }
    try {
        const scene::Scene s = misScene(g);
        view::RenderSettings settings;
        settings.method = view::RenderMethod::Reference;
        settings.width = width;
        settings.height = height;
        settings.spp = spp;
        settings.threads = threads;
        std::printf("reference airlight, %dx%d pixels, g = %g, 0.2 m light (L_e = 40), two boxes, two seeds each\n",
                    width, height, g);
        std::printf("| strategies | spp | CPU seconds/render | airlight RMS | two-seed relative noise |\n");
        std::printf("|---|---|---|---|---|\n");
        const struct {
            const char* name;
            unsigned set;
        } sets[] = {{"A+B (before)", view::detail::kStrategyArea | view::detail::kStrategyCone},
                    {"A+B+C", view::detail::kStrategyArea | view::detail::kStrategyCone | view::detail::kStrategyPhase},
                    {"A+B+C+D", view::detail::kStrategyAll},
                    {"A+C+D (default)", view::detail::kStrategyDefault}};
        std::vector<Run> runs;
        for (const auto& set : sets) {
            runs.push_back(measure(s, settings, set.set));
            std::printf("| %s | %d | %.2f | %.5g | %.3f%% |\n", set.name, spp, runs.back().seconds, runs.back().mean,
                        100 * runs.back().noise);
            std::fflush(stdout);
        }
        std::printf("\nvariance-at-equal-time ratio (noise_old^2 * time_old) / (noise_new^2 * time_new):\n");
        for (std::size_t k = 1; k < runs.size(); ++k)
            std::printf("  %s: %.2f\n", sets[k].name,
                        (runs[0].noise * runs[0].noise * runs[0].seconds) /
                            (runs[k].noise * runs[k].noise * runs[k].seconds));
    } catch (const Error& e) {
        std::fprintf(stderr, "haze-reference-mis: %s\n", e.what());
        return 1;
    }
    return 0;
}
