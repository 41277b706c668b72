#pragma once
/// \file gltf_loader_target.h
/// One fuzz input for the glTF loader: the bytes as a `.gltf` file (the
/// loader sniffs the GLB magic, so binary inputs take the GLB path), loaded
/// with haze::scene::loadScene(). Whatever loads must be safe to bake.

#include <cmath>

#include "fuzz/fuzz_support.h"
#include "haze/scene/scene.h"

namespace haze::fuzz {

inline bool finite(const Vec3& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

/// Throws ContractViolation when loadScene() breaks its contract (see
/// fuzz_support.h) or returns a scene the bake cannot trust: no objects,
/// an index out of range, a non-finite position or transform, a triangle
/// without a valid material, a negative or non-finite emission.
inline void checkSceneFile(const std::string& path) {
    scene::LoadOptions options; // warnings are dropped: the library must not print them itself
    try {
        const scene::Scene s = scene::loadScene(path, options);
        require(!s.objects.empty(), path + ": loadScene returned a scene without objects");
        for (const scene::Material& m : s.materials)
            require(finite(m.emission) && m.emission.x >= 0 && m.emission.y >= 0 && m.emission.z >= 0,
                    path + ": material \"" + m.name + "\" has a negative or non-finite emission");
        for (const scene::Object& o : s.objects) {
            const std::string where = path + ": object \"" + o.name + "\": ";
            require(!o.name.empty() && o.name.find('/') == std::string::npos && o.name != "." && o.name != "..",
                    where + "name is not safe as a file name");
            require(!o.triangles.empty(), where + "no triangles");
            require(o.triangleMaterials.size() == o.triangles.size(), where + "one material per triangle expected");
            for (const Vec3& p : o.positions) require(finite(p), where + "non-finite position");
            for (int r = 0; r < 3; ++r) {
                require(std::isfinite(o.worldFromObject.translation[r]), where + "non-finite transform");
                for (int c = 0; c < 3; ++c) require(std::isfinite(o.worldFromObject.linear.m[r][c]), where + "non-finite transform");
            }
            for (const scene::Triangle& t : o.triangles)
                for (std::uint32_t i : t) require(i < o.positions.size(), where + "index out of range");
            for (std::uint32_t m : o.triangleMaterials) require(m < s.materials.size(), where + "material out of range");
            (void)scene::meshHash(o, s.materials);
        }
    } catch (const Error& e) {
        requireNamesFile(e, path);
    }
}

inline int fuzzGltfLoader(const std::uint8_t* data, std::size_t size) {
    static const std::string path = scratchPath("scene", ".gltf");
    return runOrAbort([&] {
        writeBytes(path, data, size);
        checkSceneFile(path);
    });
}

} // namespace haze::fuzz
