#include "haze/scene/scene.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "haze/format/error.h"
#include "haze/format/hash.h"
#include "import_internal.h"

namespace haze::scene {

bool Object::isLight(const std::vector<Material>& materials) const {
    for (std::uint32_t m : triangleMaterials)
        if (m < materials.size() && materials[m].isEmissive()) return true;
    return false;
}

std::vector<Vec3> worldPositions(const Object& object) {
    std::vector<Vec3> world;
    world.reserve(object.positions.size());
    for (const Vec3& p : object.positions) world.push_back(object.worldFromObject.applyPoint(p));
    return world;
}

namespace detail {

std::string sanitizeName(const std::string& name) {
    std::string out = name;
    for (char& c : out) {
        const auto u = static_cast<unsigned char>(c);
        if (!(std::isalnum(u) && u < 0x80) && c != '.' && c != '_' && c != '-') c = '_';
    }
    if (out == ".") out = "_";
    if (out == "..") out = "__";
    return out;
}

void requireReadable(const std::string& path) {
    std::error_code ec;
    if (std::filesystem::is_directory(path, ec)) throw Error(path + ": cannot open file (is a directory)");
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) {
        const int e = errno;
        throw Error(path + ": cannot open file (" + std::strerror(e) + ")");
    }
    std::fclose(f);
}

} // namespace detail

Scene loadScene(const std::string& path, const LoadOptions& options) {
    detail::requireReadable(path);
    std::string ext = std::filesystem::path(path).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    if (ext == ".gltf" || ext == ".glb") return detail::loadGltf(path, options);
    if (ext == ".obj" || ext == ".ply" || ext == ".off" || ext == ".stl") return detail::loadMeshFile(path, options);
    throw Error(path + ": unsupported file type \"" + ext +
                "\" (expected .gltf, .glb, .obj, .ply, .off or .stl)");
}

std::string meshHash(const Object& object, const std::vector<Material>& materials) {
    // Fixed layout, versioned by the tag, so a hash stays comparable across
    // builds and hosts: every number is little-endian (Sha256::update*).
    Sha256 h;
    h.update(std::string_view("haze.meshHash.v1"));
    h.updateU64(object.positions.size());
    for (const Vec3& p : object.positions) {
        h.updateF64(p.x);
        h.updateF64(p.y);
        h.updateF64(p.z);
    }
    h.updateU64(object.triangles.size());
    for (const Triangle& t : object.triangles)
        for (std::uint32_t i : t) h.updateU32(i);
    for (std::size_t i = 0; i < object.triangles.size(); ++i) {
        const std::uint32_t m = i < object.triangleMaterials.size() ? object.triangleMaterials[i] : 0xffffffffu;
        if (m >= materials.size())
            throw Error("meshHash: object \"" + object.name + "\" triangle " + std::to_string(i) +
                        ": material index " + std::to_string(m) + " out of range (" +
                        std::to_string(materials.size()) + " materials)");
        const Material& mat = materials[m];
        h.updateF64(mat.emission.x);
        h.updateF64(mat.emission.y);
        h.updateF64(mat.emission.z);
        h.updateU32(mat.doubleSided ? 1u : 0u);
    }
    return h.hexDigest();
}

} // namespace haze::scene
