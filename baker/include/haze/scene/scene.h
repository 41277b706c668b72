#pragma once
/// \file scene.h
/// The scene library: objects (meshes with node transforms), materials,
/// cameras and the participating medium, imported from glTF 2.0 (.gltf/.glb)
/// or a single OBJ/PLY/OFF/STL mesh. Units: metres; glTF conventions
/// (right-handed, +Y up, counter-clockwise front faces).

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "haze/format/math.h"

namespace haze::scene {

using Triangle = std::array<std::uint32_t, 3>;

struct Material {
    std::string name;
    /// Emitted radiance, linear RGB: emissiveFactor × KHR_materials_emissive_strength
    /// × the average of the emissive texture (when present). Zero: not emissive.
    Vec3 emission;
    Vec3 baseColor{1, 1, 1}; ///< linear RGB albedo (baseColorFactor × texture average)
    bool doubleSided = false;
    bool isEmissive() const { return emission.x > 0 || emission.y > 0 || emission.z > 0; }
};

/// One mesh node of the scene. Geometry is in the object frame;
/// `worldFromObject` places it (the node's global transform).
struct Object {
    /// Unique in the scene and safe in a file name: node name, else mesh name,
    /// else "node<i>" (glTF; the file stem for single meshes), with every byte
    /// outside [A-Za-z0-9._-] replaced by '_'; duplicates get "_2", "_3", ...
    /// in node order (skipping names already taken), so the result is deterministic.
    std::string name;
    std::string nodeName;    ///< the glTF node's own name (may be empty)
    int nodeIndex = -1;      ///< glTF node index; -1 for single-mesh formats
    std::string meshName;
    Affine worldFromObject;
    std::vector<Vec3> positions;          ///< object frame
    std::vector<Triangle> triangles;      ///< indices into positions, CCW front
    std::vector<std::uint32_t> triangleMaterials; ///< per triangle, index into Scene::materials

    bool isLight(const std::vector<Material>& materials) const;
};

/// A glTF perspective camera. Looks down −Z of its frame, +Y up.
struct Camera {
    std::string name;
    Affine worldFromCamera;
    double yfov = 0.8;          ///< vertical field of view, radians
    double aspectRatio = 0;     ///< 0 when the file leaves it to the viewport
    double znear = 0.01;
    double zfar = 0;            ///< 0: infinite
};

/// `scene.extras.haze.medium` of a glTF file; every member optional.
struct MediumSpec {
    std::optional<double> sigmaT; ///< extinction σt (1/m)
    std::optional<double> sigmaS; ///< scattering σs (1/m)
    std::optional<double> g;      ///< Henyey–Greenstein asymmetry
};

struct Scene {
    std::string sourcePath;
    std::vector<Object> objects;
    std::vector<Material> materials;
    std::vector<Camera> cameras;
    MediumSpec medium;
};

/// A caller-supplied sink for warnings (the library never prints).
using WarningSink = void (*)(void* user, const std::string& message);
struct LoadOptions {
    WarningSink warn = nullptr;
    void* warnUser = nullptr;
};

/// Loads a scene by extension (.gltf, .glb, .obj, .ply, .off, .stl; case-insensitive).
/// Throws haze::Error naming the file, the object and what is wrong: missing
/// or unreadable file, broken glTF, out-of-range indices or accessors, short
/// buffers, non-finite vertices, non-triangle primitives it cannot triangulate,
/// an empty mesh, a scene without any object.
Scene loadScene(const std::string& path, const LoadOptions& options = {});

/// Content hash (SHA-256 hex) of an object's mesh as imported: object-frame
/// positions, triangles and the per-triangle material properties that the
/// bake depends on (emission, doubleSided). Independent of the node transform,
/// so a rigid move does not make an asset stale.
std::string meshHash(const Object& object, const std::vector<Material>& materials);

/// World-space positions of an object (worldFromObject applied).
std::vector<Vec3> worldPositions(const Object& object);

} // namespace haze::scene
