#pragma once
// What the two halves of the glTF importer share (not a public header):
// gltf_mesh.cpp decodes accessors and meshes, gltf_import.cpp the nodes,
// materials, cameras and the scene. tinygltf stays inside baker/src/scene.

#include <tiny_gltf.h>

#include <cstdint>
#include <string>
#include <vector>

#include "haze/format/error.h"
#include "import_internal.h"

namespace haze::scene::detail {

/// Primitive modes (glTF 2.0 §3.7.2.1); "mode" absent means triangles.
constexpr int kModeDefault = -1, kModePoints = 0, kModeLines = 1, kModeLineLoop = 2, kModeLineStrip = 3,
              kModeTriangles = 4, kModeTriangleStrip = 5, kModeTriangleFan = 6;

inline std::string quoted(const std::string& s) { return "\"" + s + "\""; }

inline std::string meshLabel(const tinygltf::Model& model, int mesh) {
    const std::string& name = model.meshes[std::size_t(mesh)].name;
    return name.empty() ? "mesh " + std::to_string(mesh) : "mesh " + quoted(name);
}

inline std::string nodeLabel(const tinygltf::Model& model, int node) {
    const std::string& name = model.nodes[std::size_t(node)].name;
    return name.empty() ? "node " + std::to_string(node) : "node " + quoted(name);
}

inline std::string materialLabel(const tinygltf::Model& model, int material) {
    const std::string& name = model.materials[std::size_t(material)].name;
    return name.empty() ? "material " + std::to_string(material) : "material " + quoted(name);
}

/// Everything the importer needs in one place: the file name for messages
/// and the warning sink.
struct Context {
    const std::string& path;
    const LoadOptions& options;
    const tinygltf::Model& model;

    [[noreturn]] void fail(const std::string& where, const std::string& what) const {
        throw Error(path + ": " + where + ": " + what);
    }
    void warning(const std::string& message) const { warn(options, path + ": " + message); }
};

/// A glTF mesh decoded once, shared by every node that instances it.
struct DecodedMesh {
    std::vector<Vec3> positions;
    std::vector<Triangle> triangles;
    std::vector<std::uint32_t> materials;
};

/// Decodes every primitive of mesh `meshIndex` (triangles, strips and fans;
/// points and lines are skipped with a warning), validating every index,
/// offset and value; a primitive without a material gets `defaultMaterial`
/// (and sets usedDefaultMaterial). Throws haze::Error naming the file, node,
/// mesh, primitive and accessor.
DecodedMesh decodeMesh(const Context& ctx, int meshIndex, const std::string& nodeWhere, std::uint32_t defaultMaterial,
                       bool& usedDefaultMaterial);

} // namespace haze::scene::detail
