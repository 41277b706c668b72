#pragma once
// Scenes built in code for the bake tests: icospheres, quads and boxes with
// known analytic fields.

#include <cmath>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "haze/scene/scene.h"

namespace haze::test {

/// A unit icosphere subdivided `level` times, scaled to `radius` about
/// `centre`; outward counter-clockwise faces. Vertices lie on the sphere, so
/// the faces lie inside it: the inradius is returned through `inradius`.
inline scene::Object icosphere(const std::string& name, Vec3 centre, double radius, int level, double* inradius,
                               std::uint32_t material = 0) {
    const double t = (1 + std::sqrt(5.0)) / 2;
    std::vector<Vec3> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                           {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
    for (Vec3& p : v) p = normalize(p);
    std::vector<scene::Triangle> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                      {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                      {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                      {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
    for (int l = 0; l < level; ++l) {
        std::map<std::pair<std::uint32_t, std::uint32_t>, std::uint32_t> midpoints;
        auto midpoint = [&](std::uint32_t a, std::uint32_t b) {
            const auto key = std::minmax(a, b);
            auto it = midpoints.find(key);
            if (it != midpoints.end()) return it->second;
            v.push_back(normalize(v[a] + v[b]));
            const auto id = std::uint32_t(v.size() - 1);
            midpoints.emplace(key, id);
            return id;
        };
        std::vector<scene::Triangle> next;
        for (const auto& tri : f) {
            const std::uint32_t a = midpoint(tri[0], tri[1]), b = midpoint(tri[1], tri[2]), c = midpoint(tri[2], tri[0]);
            next.push_back({tri[0], a, c});
            next.push_back({tri[1], b, a});
            next.push_back({tri[2], c, b});
            next.push_back({a, b, c});
        }
        f = std::move(next);
    }
    double minDistance = 1;
    for (const auto& tri : f) {
        const Vec3 n = normalize(cross(v[tri[1]] - v[tri[0]], v[tri[2]] - v[tri[0]]));
        minDistance = std::min(minDistance, dot(n, v[tri[0]]));
    }
    if (inradius) *inradius = radius * minDistance;
    scene::Object object;
    object.name = name;
    object.nodeName = name;
    object.meshName = name;
    object.worldFromObject.translation = centre;
    for (const Vec3& p : v) object.positions.push_back(p * radius);
    object.triangles = f;
    object.triangleMaterials.assign(f.size(), material);
    return object;
}

/// A square of side `size` in the plane y = height, front face +Y (or −Y).
inline scene::Object quad(const std::string& name, double size, double height, bool facingUp, std::uint32_t material) {
    scene::Object object;
    object.name = object.nodeName = object.meshName = name;
    const double h = size / 2;
    object.positions = {{-h, height, h}, {h, height, h}, {h, height, -h}, {-h, height, -h}};
    object.triangles = facingUp ? std::vector<scene::Triangle>{{0, 1, 2}, {0, 2, 3}}
                                : std::vector<scene::Triangle>{{0, 2, 1}, {0, 3, 2}};
    object.triangleMaterials = {material, material};
    return object;
}

inline scene::Material emitter(Vec3 radiance, bool doubleSided = false) {
    scene::Material m;
    m.name = "emitter";
    m.emission = radiance;
    m.doubleSided = doubleSided;
    return m;
}

inline scene::Material grey() {
    scene::Material m;
    m.name = "grey";
    m.baseColor = {0.5, 0.5, 0.5};
    return m;
}

/// A fresh, empty folder under the system temp dir.
inline std::string freshDirectory(const std::string& name) {
    const auto dir = std::filesystem::temp_directory_path() / ("haze-test-" + name);
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    return dir.string();
}

} // namespace haze::test
