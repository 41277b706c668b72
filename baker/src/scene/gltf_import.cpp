// glTF 2.0 import through Debian's compiled tinygltf (it and gltf_mesh.cpp,
// through gltf_internal.h, are the files that include tiny_gltf.h;
// TINYGLTF_IMPLEMENTATION lives in the shared library): nodes, materials,
// cameras, the medium, the scene.
//
// tinygltf parses JSON and decodes buffers and images, but it checks little of
// what the indices and offsets mean, so every index, range and value is
// validated here before it is read.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "gltf_internal.h"
#include "haze/format/text.h"

namespace haze::scene::detail {
namespace {

// ---------------------------------------------------------------------------
// Transforms

Affine nodeLocal(const Context& ctx, int nodeIndex) {
    const tinygltf::Node& node = ctx.model.nodes[std::size_t(nodeIndex)];
    const std::string where = nodeLabel(ctx.model, nodeIndex);
    auto finite = [&](const std::vector<double>& v, const char* what) {
        for (double d : v)
            if (!std::isfinite(d)) ctx.fail(where, std::string(what) + " is not finite");
    };
    Affine a;
    if (!node.matrix.empty()) {
        if (node.matrix.size() != 16) ctx.fail(where, "matrix must have 16 numbers");
        finite(node.matrix, "matrix");
        // glTF matrices are column-major.
        for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c) a.linear.m[r][c] = node.matrix[std::size_t(c * 4 + r)];
            a.translation[r] = node.matrix[std::size_t(12 + r)];
        }
        return a;
    }
    Vec3 t{0, 0, 0}, s{1, 1, 1};
    double qx = 0, qy = 0, qz = 0, qw = 1;
    if (!node.translation.empty()) {
        if (node.translation.size() != 3) ctx.fail(where, "translation must have 3 numbers");
        finite(node.translation, "translation");
        t = {node.translation[0], node.translation[1], node.translation[2]};
    }
    if (!node.scale.empty()) {
        if (node.scale.size() != 3) ctx.fail(where, "scale must have 3 numbers");
        finite(node.scale, "scale");
        s = {node.scale[0], node.scale[1], node.scale[2]};
    }
    if (!node.rotation.empty()) {
        if (node.rotation.size() != 4) ctx.fail(where, "rotation must have 4 numbers");
        finite(node.rotation, "rotation");
        qx = node.rotation[0], qy = node.rotation[1], qz = node.rotation[2], qw = node.rotation[3];
        const double len = std::sqrt(qx * qx + qy * qy + qz * qz + qw * qw);
        if (len == 0) ctx.fail(where, "rotation is a zero quaternion");
        // Exporters write quaternions rounded to float; renormalising keeps R orthonormal.
        qx /= len, qy /= len, qz /= len, qw /= len;
    }
    Mat3 r;
    r.m = {{{1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)},
            {2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)},
            {2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)}}};
    Mat3 sm;
    sm.m = {{{s.x, 0, 0}, {0, s.y, 0}, {0, 0, s.z}}};
    a.linear = r * sm; // M = T · R · S
    a.translation = t;
    return a;
}

// ---------------------------------------------------------------------------
// Materials

double srgbToLinear(double c) {
    return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);
}

/// Average linear RGB of a texture's decoded image (tinygltf decoded it with
/// stb_image while loading). glTF colour textures are sRGB-encoded.
std::optional<Vec3> textureAverage(const Context& ctx, const std::string& where, int textureIndex) {
    const tinygltf::Model& model = ctx.model;
    if (textureIndex < 0 || std::size_t(textureIndex) >= model.textures.size())
        ctx.fail(where, "texture " + std::to_string(textureIndex) + " out of range (" +
                            std::to_string(model.textures.size()) + " textures)");
    const int source = model.textures[std::size_t(textureIndex)].source;
    if (source < 0 || std::size_t(source) >= model.images.size())
        ctx.fail(where, "texture " + std::to_string(textureIndex) + " image " + std::to_string(source) +
                            " out of range (" + std::to_string(model.images.size()) + " images)");
    const tinygltf::Image& img = model.images[std::size_t(source)];
    const std::string imgWhere = where + ": image " + std::to_string(source);
    if (img.width <= 0 || img.height <= 0 || img.component <= 0 || img.component > 4 ||
        (img.bits != 8 && img.bits != 16)) {
        ctx.warning(imgWhere + ": not decoded (" + std::to_string(img.width) + "x" + std::to_string(img.height) +
                    ", " + std::to_string(img.bits) + " bits); its average is taken as 1");
        return std::nullopt;
    }
    const std::size_t bytesPerComp = std::size_t(img.bits / 8);
    const std::size_t nComp = std::size_t(img.component);
    const std::size_t pixels = std::size_t(img.width) * std::size_t(img.height);
    if (img.image.size() < pixels * nComp * bytesPerComp)
        ctx.fail(imgWhere, "decoded data is shorter than " + std::to_string(img.width) + "x" +
                               std::to_string(img.height) + "x" + std::to_string(img.component));
    // A lookup table keeps 8-bit images cheap; 16-bit ones convert per sample.
    std::array<double, 256> lut{};
    for (int i = 0; i < 256; ++i) lut[std::size_t(i)] = srgbToLinear(i / 255.0);
    Vec3 sum;
    for (std::size_t px = 0; px < pixels; ++px) {
        double rgb[3];
        for (std::size_t c = 0; c < 3; ++c) {
            // 1 and 2 components are grey (+ alpha): replicate the grey channel.
            const std::size_t ch = nComp >= 3 ? c : 0;
            const std::size_t at = (px * nComp + ch) * bytesPerComp;
            if (bytesPerComp == 1) {
                rgb[c] = lut[img.image[at]];
            } else {
                std::uint16_t v;
                std::memcpy(&v, &img.image[at], 2);
                rgb[c] = srgbToLinear(v / 65535.0);
            }
        }
        sum += Vec3{rgb[0], rgb[1], rgb[2]};
    }
    return sum / double(pixels);
}

Vec3 readColor(const Context& ctx, const std::string& where, const std::vector<double>& v, std::size_t minSize,
               Vec3 fallback) {
    if (v.empty()) return fallback;
    if (v.size() < minSize) ctx.fail(where, "must have " + std::to_string(minSize) + " numbers");
    for (std::size_t i = 0; i < 3; ++i)
        if (!std::isfinite(v[i]) || v[i] < 0) ctx.fail(where, "must be finite and non-negative");
    return {v[0], v[1], v[2]};
}

Material convertMaterial(const Context& ctx, int index) {
    const tinygltf::Material& src = ctx.model.materials[std::size_t(index)];
    const std::string where = materialLabel(ctx.model, index);
    const std::string path = "materials[" + std::to_string(index) + "]";
    Material m;
    m.name = src.name;
    m.doubleSided = src.doubleSided;
    m.emission = readColor(ctx, where, src.emissiveFactor, 3, {0, 0, 0});
    if (m.emission.x < 0 || m.emission.y < 0 || m.emission.z < 0)
        ctx.fail(where, path + ".emissiveFactor: must be non-negative");
    const auto ext = src.extensions.find("KHR_materials_emissive_strength");
    if (ext != src.extensions.end()) {
        const std::string extPath = path + ".extensions.KHR_materials_emissive_strength";
        if (!ext->second.IsObject()) ctx.fail(where, extPath + ": must be an object");
        if (ext->second.Has("emissiveStrength")) {
            const tinygltf::Value& s = ext->second.Get("emissiveStrength");
            if (!s.IsNumber()) ctx.fail(where, extPath + ".emissiveStrength: must be a number");
            const double strength = s.GetNumberAsDouble();
            if (!std::isfinite(strength) || strength < 0)
                ctx.fail(where, extPath + ".emissiveStrength: must be finite and non-negative");
            m.emission *= strength;
        }
    }
    if (src.emissiveTexture.index >= 0 && m.isEmissive()) {
        if (auto avg = textureAverage(ctx, where + " emissiveTexture", src.emissiveTexture.index))
            m.emission = {m.emission.x * avg->x, m.emission.y * avg->y, m.emission.z * avg->z};
    }
    m.baseColor = readColor(ctx, where + " baseColorFactor", src.pbrMetallicRoughness.baseColorFactor, 4, {1, 1, 1});
    if (src.pbrMetallicRoughness.baseColorTexture.index >= 0) {
        if (auto avg = textureAverage(ctx, where + " baseColorTexture", src.pbrMetallicRoughness.baseColorTexture.index))
            m.baseColor = {m.baseColor.x * avg->x, m.baseColor.y * avg->y, m.baseColor.z * avg->z};
    }
    return m;
}

// ---------------------------------------------------------------------------
// Medium

MediumSpec readMedium(const Context& ctx, const tinygltf::Value& extras) {
    MediumSpec medium;
    // extras belong to everyone: only our own "haze" key is checked.
    if (!extras.IsObject() || !extras.Has("haze")) return medium;
    const tinygltf::Value& haze = extras.Get("haze");
    const std::string base = "scene.extras.haze";
    auto fail = [&](const std::string& at, const std::string& what) { throw Error(ctx.path + ": " + at + ": " + what); };
    if (!haze.IsObject()) fail(base, "must be an object");
    if (!haze.Has("medium")) return medium;
    const tinygltf::Value& med = haze.Get("medium");
    const std::string mpath = base + ".medium";
    if (!med.IsObject()) fail(mpath, "must be an object");
    for (const std::string& key : med.Keys()) {
        const std::string at = mpath + "." + key;
        const tinygltf::Value& v = med.Get(key);
        if (key != "sigma_t" && key != "sigma_s" && key != "g")
            fail(at, "unknown key (expected sigma_t, sigma_s, g)");
        if (!v.IsNumber()) fail(at, "must be a number");
        const double d = v.GetNumberAsDouble();
        if (!std::isfinite(d)) fail(at, "must be finite");
        if (key == "g") {
            if (d <= -1 || d >= 1) fail(at, "must be in (-1, 1), got " + formatNumber(d));
            medium.g = d;
        } else {
            if (d < 0) fail(at, "must be non-negative, got " + formatNumber(d));
            (key == "sigma_t" ? medium.sigmaT : medium.sigmaS) = d;
        }
    }
    if (medium.sigmaT && medium.sigmaS && *medium.sigmaS > *medium.sigmaT)
        fail(mpath + ".sigma_s", "must not exceed sigma_t (" + formatNumber(*medium.sigmaS) + " > " +
                                     formatNumber(*medium.sigmaT) + ")");
    return medium;
}

// ---------------------------------------------------------------------------

/// Required extensions that change what the buffers mean: importing without
/// them would give wrong geometry, so they are refused rather than ignored.
void checkRequiredExtensions(const Context& ctx) {
    for (const std::string& ext : ctx.model.extensionsRequired) {
        if (ext == "KHR_mesh_quantization" || ext == "KHR_materials_emissive_strength") continue; // supported
        if (ext == "KHR_draco_mesh_compression" || ext == "EXT_meshopt_compression" || ext == "KHR_meshopt_compression")
            throw Error(ctx.path + ": required extension " + ext +
                        " is not supported (decompress the file first, e.g. with gltfpack or gltf-transform)");
        ctx.warning("required extension " + ext + " is not supported; ignored");
    }
}

/// The root nodes: the default scene, else scene 0, else every node nobody
/// names as a child.
struct SceneRoots {
    std::vector<int> roots;
    std::string label;                       ///< for messages
    const tinygltf::Scene* scene = nullptr;  ///< none when the file has no scenes
};

SceneRoots sceneRoots(const Context& ctx) {
    const tinygltf::Model& model = ctx.model;
    SceneRoots out;
    if (!model.scenes.empty()) {
        int s = model.defaultScene >= 0 ? model.defaultScene : 0;
        if (std::size_t(s) >= model.scenes.size())
            throw Error(ctx.path + ": scene " + std::to_string(s) + " out of range (" +
                        std::to_string(model.scenes.size()) + " scenes)");
        out.scene = &model.scenes[std::size_t(s)];
        out.roots = out.scene->nodes;
        out.label = "scene " + std::to_string(s);
        return out;
    }
    const std::size_t nNodes = model.nodes.size();
    std::vector<bool> isChild(nNodes, false);
    for (const tinygltf::Node& n : model.nodes)
        for (int c : n.children)
            if (c >= 0 && std::size_t(c) < nNodes) isChild[std::size_t(c)] = true;
    for (std::size_t i = 0; i < nNodes; ++i)
        if (!isChild[i]) out.roots.push_back(int(i));
    out.label = "the root nodes (the file has no scenes)";
    return out;
}

/// Global transforms, parent → child; empty for nodes outside the scene.
/// glTF requires a forest: a node reached twice (a cycle or a shared child)
/// is an error, not a loop.
std::vector<std::optional<Affine>> globalTransforms(const Context& ctx, const SceneRoots& roots) {
    const tinygltf::Model& model = ctx.model;
    const std::size_t nNodes = model.nodes.size();
    std::vector<std::optional<Affine>> global(nNodes);
    std::vector<std::pair<int, Affine>> stack;
    for (auto it = roots.roots.rbegin(); it != roots.roots.rend(); ++it) stack.push_back({*it, Affine{}});
    for (int r : roots.roots)
        if (r < 0 || std::size_t(r) >= nNodes)
            throw Error(ctx.path + ": " + roots.label + ": node " + std::to_string(r) + " out of range (" +
                        std::to_string(nNodes) + " nodes)");
    while (!stack.empty()) {
        auto [n, parent] = stack.back();
        stack.pop_back();
        if (global[std::size_t(n)])
            throw Error(ctx.path + ": " + nodeLabel(model, n) + " (node " + std::to_string(n) +
                        ") is reached twice in the node hierarchy (a cycle or a shared child)");
        const Affine g = parent * nodeLocal(ctx, n);
        global[std::size_t(n)] = g;
        const auto& children = model.nodes[std::size_t(n)].children;
        for (auto it = children.rbegin(); it != children.rend(); ++it) {
            if (*it < 0 || std::size_t(*it) >= nNodes)
                throw Error(ctx.path + ": " + nodeLabel(model, n) + ": child " + std::to_string(*it) +
                            " out of range (" + std::to_string(nNodes) + " nodes)");
            stack.push_back({*it, g});
        }
    }
    return global;
}

/// The node's camera when it is perspective (others are skipped with a warning).
void readCamera(const Context& ctx, const tinygltf::Node& node, const Affine& worldFromNode, const std::string& where,
                Scene& scene) {
    const tinygltf::Model& model = ctx.model;
    if (std::size_t(node.camera) >= model.cameras.size())
        throw Error(ctx.path + ": " + where + ": camera " + std::to_string(node.camera) + " out of range (" +
                    std::to_string(model.cameras.size()) + " cameras)");
    const tinygltf::Camera& cam = model.cameras[std::size_t(node.camera)];
    if (cam.type != "perspective") {
        ctx.warning(where + ": camera " + std::to_string(node.camera) + " of type \"" + cam.type +
                    "\" skipped (only perspective cameras are used)");
        return;
    }
    Camera c;
    c.name = !cam.name.empty() ? cam.name : node.name;
    c.worldFromCamera = worldFromNode;
    const auto& p = cam.perspective;
    if (!(p.yfov > 0) || !std::isfinite(p.yfov))
        throw Error(ctx.path + ": " + where + ": camera " + std::to_string(node.camera) + ": yfov must be positive");
    c.yfov = p.yfov;
    c.aspectRatio = std::isfinite(p.aspectRatio) && p.aspectRatio > 0 ? p.aspectRatio : 0;
    if (std::isfinite(p.znear) && p.znear > 0) c.znear = p.znear;
    c.zfar = std::isfinite(p.zfar) && p.zfar > c.znear ? p.zfar : 0;
    scene.cameras.push_back(c);
}

/// Unique object names: the sanitised node (or mesh) name, "_2", "_3", …
/// appended on a repeat.
class ObjectNames {
public:
    std::string unique(std::string base, std::size_t nodeIndex) {
        if (base.empty()) base = "node" + std::to_string(nodeIndex);
        std::string name = base;
        if (mUsed.count(name)) {
            int& k = mNextSuffix[base];
            if (k < 2) k = 2;
            do name = base + "_" + std::to_string(k++);
            while (mUsed.count(name));
        }
        mUsed.insert(name);
        return name;
    }

private:
    std::set<std::string> mUsed;
    std::map<std::string, int> mNextSuffix;
};

// Finite positions and a finite transform can still overflow together
// (scale 1e300 on a 1e10 m mesh); the bake would see inf everywhere.
void checkWorldPositions(const Context& ctx, const Object& obj, const std::string& where) {
    for (std::size_t v = 0; v < obj.positions.size(); ++v) {
        const Vec3 w = obj.worldFromObject.applyPoint(obj.positions[v]);
        if (!std::isfinite(w.x) || !std::isfinite(w.y) || !std::isfinite(w.z))
            throw Error(ctx.path + ": " + where + ": vertex " + std::to_string(v) + " is not finite in world space (" +
                        formatNumber(w.x) + ", " + formatNumber(w.y) + ", " + formatNumber(w.z) +
                        "): the node transform is too large for its mesh");
    }
}

Scene convert(const Context& ctx) {
    const tinygltf::Model& model = ctx.model;
    checkRequiredExtensions(ctx);
    Scene scene;
    scene.sourcePath = ctx.path;
    const SceneRoots roots = sceneRoots(ctx);
    const std::vector<std::optional<Affine>> global = globalTransforms(ctx, roots);

    for (std::size_t i = 0; i < model.materials.size(); ++i) scene.materials.push_back(convertMaterial(ctx, int(i)));
    const auto defaultMaterial = std::uint32_t(scene.materials.size());
    bool usedDefault = false;
    std::map<int, DecodedMesh> decoded;
    ObjectNames names;
    for (std::size_t i = 0; i < model.nodes.size(); ++i) {
        if (!global[i]) continue; // not in the chosen scene
        const tinygltf::Node& node = model.nodes[i];
        const std::string where = nodeLabel(model, int(i));
        if (node.camera >= 0) readCamera(ctx, node, *global[i], where, scene);
        if (node.mesh < 0) continue;
        if (std::size_t(node.mesh) >= model.meshes.size())
            throw Error(ctx.path + ": " + where + ": mesh " + std::to_string(node.mesh) + " out of range (" +
                        std::to_string(model.meshes.size()) + " meshes)");
        if (node.skin >= 0) ctx.warning(where + ": skin ignored (the bind pose is used)");
        auto found = decoded.find(node.mesh);
        if (found == decoded.end())
            found = decoded.emplace(node.mesh, decodeMesh(ctx, node.mesh, where, defaultMaterial, usedDefault)).first;
        Object obj;
        obj.nodeName = node.name;
        obj.nodeIndex = int(i);
        obj.meshName = model.meshes[std::size_t(node.mesh)].name;
        obj.worldFromObject = *global[i];
        obj.positions = found->second.positions;
        obj.triangles = found->second.triangles;
        obj.triangleMaterials = found->second.materials;
        obj.name = names.unique(sanitizeName(!node.name.empty() ? node.name : obj.meshName), i);
        checkWorldPositions(ctx, obj, where);
        scene.objects.push_back(std::move(obj));
    }
    if (usedDefault) {
        Material d;
        d.name = "default";
        scene.materials.push_back(d);
    }
    if (scene.objects.empty()) throw Error(ctx.path + ": no objects (no mesh nodes in " + roots.label + ")");
    if (roots.scene) scene.medium = readMedium(ctx, roots.scene->extras);
    return scene;
}

// File access for tinygltf (external buffers and images). Ours instead of
// its defaults: a URI that resolves to a directory or a special file made
// tinygltf 2.7 allocate SIZE_MAX bytes (tinygltf's bad/issue-416.gltf).
constexpr std::uintmax_t kMaxExternalFileBytes = std::uintmax_t(4) << 30;

bool fsFileExists(const std::string& path, void*) {
    std::error_code ec;
    return std::filesystem::is_regular_file(path, ec);
}

std::string fsExpandFilePath(const std::string& path, void*) { return path; } // no shell-style expansion

bool fsReadWholeFile(std::vector<unsigned char>* out, std::string* err, const std::string& path, void*) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
        if (err) *err += "not a regular file: \"" + path + "\"\n";
        return false;
    }
    const std::uintmax_t size = std::filesystem::file_size(path, ec);
    if (ec || size > kMaxExternalFileBytes) {
        if (err) *err += "cannot read (or too large): \"" + path + "\"\n";
        return false;
    }
    std::ifstream in(path, std::ios::binary);
    out->resize(std::size_t(size));
    if (size && !in.read(reinterpret_cast<char*>(out->data()), std::streamsize(size))) {
        if (err) *err += "read error: \"" + path + "\"\n";
        return false;
    }
    return true;
}

bool fsWriteWholeFile(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
    if (err) *err += "writing is not supported by the importer\n";
    return false;
}

/// tinygltf says only "Invalid glTF binary." for a cut GLB; the 12-byte
/// header's total length tells what happened.
void checkGlbLength(const std::string& path) {
    std::ifstream in(path, std::ios::binary | std::ios::ate);
    const auto fileBytes = static_cast<std::uint64_t>(in.tellg());
    in.seekg(0);
    unsigned char header[12] = {};
    in.read(reinterpret_cast<char*>(header), 12);
    if (in.gcount() < 12) throw Error(path + ": truncated GLB: " + std::to_string(fileBytes) + " bytes, shorter than its 12-byte header");
    std::uint64_t length = 0;
    for (int b = 3; b >= 0; --b) length = (length << 8) | header[8 + b];
    if (length > fileBytes)
        throw Error(path + ": truncated GLB: its header says " + std::to_string(length) + " bytes, the file has " +
                    std::to_string(fileBytes));
}

bool isBinaryGltf(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    char magic[4] = {};
    in.read(magic, 4);
    return in.gcount() == 4 && std::memcmp(magic, "glTF", 4) == 0;
}

std::string trimmed(std::string s) {
    while (!s.empty() && (s.back() == '\n' || s.back() == '\r' || s.back() == ' ')) s.pop_back();
    return s;
}

/// tinygltf quotes a buffer's whole URI when it cannot decode it, so an
/// embedded buffer put megabytes of base64 into the one-line error. Keeps the
/// head of each data URI, says how long it was and what the failure means.
std::string shortenDataUris(std::string text) {
    constexpr std::size_t kKeep = 48;
    for (std::size_t at = text.find("data:"); at != std::string::npos; at = text.find("data:", at + 1)) {
        std::size_t end = at;
        while (end < text.size() && text[end] != ' ' && text[end] != '\n') ++end;
        if (end - at <= kKeep) continue;
        const std::string note = "... (" + std::to_string(end - at) + " characters)";
        text.replace(at + kKeep, end - at - kKeep, note);
    }
    const std::string decode = "Failed to decode 'uri'";
    if (text.find(decode) != std::string::npos && text.find("in Buffer") != std::string::npos)
        text += " (an embedded buffer must be valid base64 and decode to exactly its byteLength)";
    return text;
}

} // namespace

Scene loadGltf(const std::string& path, const LoadOptions& options) {
    requireReadable(path);
    tinygltf::Model model;
    std::string err, warnText;
    bool ok = false;
    // Outside the try below, which would wrap this message as tinygltf's.
    const bool binary = isBinaryGltf(path);
    if (binary) checkGlbLength(path);
    try {
        tinygltf::TinyGLTF loader;
        loader.SetFsCallbacks({&fsFileExists, &fsExpandFilePath, &fsReadWholeFile, &fsWriteWholeFile, nullptr});
        // Sniff the container instead of trusting the extension: a .gltf
        // that is really a GLB (or the reverse) still loads.
        ok = binary ? loader.LoadBinaryFromFile(&model, &err, &warnText, path)
                    : loader.LoadASCIIFromFile(&model, &err, &warnText, path);
    } catch (const std::exception& e) {
        // tinygltf parses with nlohmann::json, which throws on out-of-range
        // numbers and type errors.
        throw Error(path + ": invalid glTF (tinygltf failed: " + std::string(e.what()) + ")");
    } catch (...) {
        throw Error(path + ": invalid glTF (unknown exception in tinygltf)");
    }
    if (!trimmed(warnText).empty()) {
        std::istringstream lines(warnText);
        for (std::string line; std::getline(lines, line);)
            if (!trimmed(line).empty()) warn(options, path + ": " + trimmed(line));
    }
    if (!ok || !trimmed(err).empty())
        throw Error(path + ": invalid glTF: " +
                    (trimmed(err).empty() ? "tinygltf failed without a message" : shortenDataUris(trimmed(err))));
    try {
        const Context ctx{path, options, model};
        return convert(ctx);
    } catch (const Error&) {
        throw;
    } catch (const std::exception& e) {
        throw Error(path + ": " + e.what());
    }
}

} // namespace haze::scene::detail
