#include "bench_scenes.h"

#include <chrono>
#include <cmath>

namespace haze::bench {

namespace {

void addBox(scene::Object& o, const Vec3& c, double half) {
    const int faces[6][4][3] = {
        {{-1, -1, 1}, {1, -1, 1}, {1, 1, 1}, {-1, 1, 1}},     {{1, -1, -1}, {-1, -1, -1}, {-1, 1, -1}, {1, 1, -1}},
        {{1, -1, 1}, {1, -1, -1}, {1, 1, -1}, {1, 1, 1}},     {{-1, -1, -1}, {-1, -1, 1}, {-1, 1, 1}, {-1, 1, -1}},
        {{-1, 1, 1}, {1, 1, 1}, {1, 1, -1}, {-1, 1, -1}},     {{-1, -1, -1}, {1, -1, -1}, {1, -1, 1}, {-1, -1, 1}}};
    for (const auto& quad : faces) {
        const auto base = std::uint32_t(o.positions.size());
        for (const auto& v : quad) o.positions.push_back(c + Vec3(v[0], v[1], v[2]) * half);
        o.triangles.push_back({base, base + 1, base + 2});
        o.triangles.push_back({base, base + 2, base + 3});
    }
    o.triangleMaterials.assign(o.triangles.size(), 0);
}

scene::Camera benchCamera() {
    scene::Camera camera;
    camera.name = "camera";
    const Vec3 eye(0, 1.3, 3.6), target(0, 0.9, 0);
    const Vec3 forward = normalize(target - eye);
    const Vec3 right = normalize(cross(forward, Vec3(0, 1, 0)));
    const Vec3 up = cross(right, forward);
    const Vec3 back = -forward;
    for (int i = 0; i < 3; ++i) {
        camera.worldFromCamera.linear.m[i][0] = right[i];
        camera.worldFromCamera.linear.m[i][1] = up[i];
        camera.worldFromCamera.linear.m[i][2] = back[i];
    }
    camera.worldFromCamera.translation = eye;
    camera.yfov = 0.8;
    return camera;
}

Vec3 gridPoint(int i, int count, double spacing, double y) {
    const int side = int(std::ceil(std::sqrt(double(count))));
    const int a = i % side, b = i / side;
    return {(a - 0.5 * (side - 1)) * spacing, y, (b - 0.5 * (side - 1)) * spacing};
}

} // namespace

scene::Scene gridScene(int lights, int occluders) {
    scene::Scene s;
    s.sourcePath = "grid-" + std::to_string(lights) + "x" + std::to_string(occluders) + ".gltf";
    scene::Material grey;
    grey.name = "grey";
    grey.baseColor = {0.6, 0.6, 0.6};
    scene::Material emitter;
    emitter.name = "emitter";
    emitter.emission = {8, 8, 8};
    s.materials = {grey, emitter};
    for (int l = 0; l < lights; ++l) {
        scene::Object o;
        o.name = o.nodeName = "Light" + std::to_string(l);
        const Vec3 c = gridPoint(l, lights, 0.8, 2.0);
        const double h = 0.15;
        // Facing −Y: counter-clockwise seen from below.
        o.positions = {c + Vec3(-h, 0, -h), c + Vec3(h, 0, -h), c + Vec3(h, 0, h), c + Vec3(-h, 0, h)};
        o.triangles = {{0, 1, 2}, {0, 2, 3}};
        o.triangleMaterials = {1, 1};
        s.objects.push_back(std::move(o));
    }
    for (int b = 0; b < occluders; ++b) {
        scene::Object o;
        o.name = o.nodeName = "Box" + std::to_string(b);
        addBox(o, gridPoint(b, occluders, 0.6, 1.0), 0.125);
        s.objects.push_back(std::move(o));
    }
    s.cameras = {benchCamera()};
    s.medium.sigmaT = 0.1;
    s.medium.sigmaS = 0.08;
    s.medium.g = 0.3;
    return s;
}

scene::Scene sphereScene(std::int64_t triangles) {
    const int nLat = std::max(2, int(std::lround(std::sqrt(triangles / 4.0))));
    const int nLon = std::max(3, int(std::lround(double(triangles) / (2.0 * nLat))));
    scene::Object o;
    o.name = o.nodeName = "Sphere";
    auto radius = [](double theta, double phi) { return 1 + 0.03 * std::sin(17 * theta) * std::sin(23 * phi); };
    // Poles plus nLat−1 rings; the pole caps are triangle fans.
    o.positions.push_back({0, radius(0, 0), 0});
    for (int i = 1; i < nLat; ++i) {
        const double theta = M_PI * i / nLat;
        for (int k = 0; k < nLon; ++k) {
            const double phi = 2 * M_PI * k / nLon;
            const double r = radius(theta, phi);
            o.positions.push_back({r * std::sin(theta) * std::sin(phi), r * std::cos(theta), r * std::sin(theta) * std::cos(phi)});
        }
    }
    const auto south = std::uint32_t(o.positions.size());
    o.positions.push_back({0, -radius(M_PI, 0), 0});
    auto ring = [&](int i, int k) { return std::uint32_t(1 + (i - 1) * nLon + (k % nLon)); };
    for (int k = 0; k < nLon; ++k) o.triangles.push_back({0, ring(1, k), ring(1, k + 1)});
    for (int i = 1; i + 1 < nLat; ++i)
        for (int k = 0; k < nLon; ++k) {
            o.triangles.push_back({ring(i, k), ring(i + 1, k), ring(i + 1, k + 1)});
            o.triangles.push_back({ring(i, k), ring(i + 1, k + 1), ring(i, k + 1)});
        }
    for (int k = 0; k < nLon; ++k) o.triangles.push_back({south, ring(nLat - 1, k + 1), ring(nLat - 1, k)});
    o.triangleMaterials.assign(o.triangles.size(), 0);
    scene::Scene s;
    s.sourcePath = "sphere-" + std::to_string(o.triangles.size()) + ".gltf";
    s.materials = {scene::Material{}};
    s.objects.push_back(std::move(o));
    s.cameras = {benchCamera()};
    return s;
}

bake::BakeReport bakeQuietly(const scene::Scene& scene, const bake::BakeParameters& parameters, const std::string& dir,
                             int threads) {
    bake::RunOptions options;
    options.threads = threads;
    options.force = true;
    return bake::bake(scene, parameters, dir, options, {});
}

double nowSeconds() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

} // namespace haze::bench
