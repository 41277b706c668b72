// glTF 2.0 import through Debian's compiled tinygltf (the only file that
// includes tiny_gltf.h; TINYGLTF_IMPLEMENTATION lives in the shared library).
//
// tinygltf parses JSON and decodes buffers and images, but it checks little of
// what the indices and offsets mean, so every index, range and value is
// validated here before it is read.

#include <tiny_gltf.h>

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

#include "haze/format/error.h"
#include "haze/format/text.h"
#include "import_internal.h"

namespace haze::scene::detail {
namespace {

constexpr int kModeDefault = -1; // "mode" absent: TRIANGLES
constexpr int kModePoints = 0;
constexpr int kModeLines = 1;
constexpr int kModeLineLoop = 2;
constexpr int kModeLineStrip = 3;
constexpr int kModeTriangles = 4;
constexpr int kModeTriangleStrip = 5;
constexpr int kModeTriangleFan = 6;

std::string quoted(const std::string& s) { return "\"" + s + "\""; }

std::string meshLabel(const tinygltf::Model& model, int mesh) {
    const std::string& name = model.meshes[std::size_t(mesh)].name;
    return name.empty() ? "mesh " + std::to_string(mesh) : "mesh " + quoted(name);
}

std::string nodeLabel(const tinygltf::Model& model, int node) {
    const std::string& name = model.nodes[std::size_t(node)].name;
    return name.empty() ? "node " + std::to_string(node) : "node " + quoted(name);
}

std::string materialLabel(const tinygltf::Model& model, int material) {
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

// ---------------------------------------------------------------------------
// Accessors

std::size_t componentSize(int componentType) {
    switch (componentType) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
    case TINYGLTF_COMPONENT_TYPE_INT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
    default: return 0;
    }
}

std::size_t componentCount(int type) {
    switch (type) {
    case TINYGLTF_TYPE_SCALAR: return 1;
    case TINYGLTF_TYPE_VEC2: return 2;
    case TINYGLTF_TYPE_VEC3: return 3;
    case TINYGLTF_TYPE_VEC4: return 4;
    case TINYGLTF_TYPE_MAT2: return 4;
    case TINYGLTF_TYPE_MAT3: return 9;
    case TINYGLTF_TYPE_MAT4: return 16;
    default: return 0;
    }
}

/// One component at `p`, as glTF defines it (normalized integers map to
/// [0, 1] or [−1, 1]; KHR_mesh_quantization allows both forms for positions).
double readComponent(const unsigned char* p, int componentType, bool normalized) {
    switch (componentType) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
        std::int8_t v;
        std::memcpy(&v, p, 1);
        return normalized ? std::max(double(v) / 127.0, -1.0) : double(v);
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
        std::uint8_t v;
        std::memcpy(&v, p, 1);
        return normalized ? double(v) / 255.0 : double(v);
    }
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
        std::int16_t v;
        std::memcpy(&v, p, 2);
        return normalized ? std::max(double(v) / 32767.0, -1.0) : double(v);
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        std::uint16_t v;
        std::memcpy(&v, p, 2);
        return normalized ? double(v) / 65535.0 : double(v);
    }
    case TINYGLTF_COMPONENT_TYPE_INT: {
        std::int32_t v;
        std::memcpy(&v, p, 4);
        return double(v);
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
        std::uint32_t v;
        std::memcpy(&v, p, 4);
        return double(v);
    }
    case TINYGLTF_COMPONENT_TYPE_FLOAT: {
        float v;
        std::memcpy(&v, p, 4);
        return double(v);
    }
    default: return 0;
    }
}

/// a·b + c without wrapping; false on overflow.
bool mulAdd(std::size_t a, std::size_t b, std::size_t c, std::size_t& out) {
    std::size_t m;
    if (__builtin_mul_overflow(a, b, &m)) return false;
    return !__builtin_add_overflow(m, c, &out);
}

/// Checks that `count` elements of `elementSize` bytes, `stride` apart,
/// starting at `offset` in buffer view `viewIndex` lie inside the view and
/// its buffer; returns a pointer to the first element.
const unsigned char* viewData(const Context& ctx, const std::string& where, int viewIndex, std::size_t offset,
                              std::size_t count, std::size_t elementSize, std::size_t stride) {
    const tinygltf::Model& model = ctx.model;
    if (viewIndex < 0 || std::size_t(viewIndex) >= model.bufferViews.size())
        ctx.fail(where, "bufferView " + std::to_string(viewIndex) + " out of range (" +
                            std::to_string(model.bufferViews.size()) + " buffer views)");
    const tinygltf::BufferView& view = model.bufferViews[std::size_t(viewIndex)];
    const std::string viewWhere = where + ": bufferView " + std::to_string(viewIndex);
    if (view.buffer < 0 || std::size_t(view.buffer) >= model.buffers.size())
        ctx.fail(viewWhere, "buffer " + std::to_string(view.buffer) + " out of range (" +
                                std::to_string(model.buffers.size()) + " buffers)");
    const std::size_t bufferSize = model.buffers[std::size_t(view.buffer)].data.size();
    std::size_t viewEnd;
    if (!mulAdd(1, view.byteOffset, view.byteLength, viewEnd) || viewEnd > bufferSize)
        ctx.fail(viewWhere, "byteOffset " + std::to_string(view.byteOffset) + " + byteLength " +
                                std::to_string(view.byteLength) + " exceeds buffer " + std::to_string(view.buffer) +
                                " (" + std::to_string(bufferSize) + " bytes)");
    if (count == 0) return nullptr;
    std::size_t end;
    if (!mulAdd(stride, count - 1, elementSize, end) || !mulAdd(1, end, offset, end) || end > view.byteLength)
        ctx.fail(where, std::to_string(count) + " elements of " + std::to_string(elementSize) + " bytes (stride " +
                            std::to_string(stride) + ", offset " + std::to_string(offset) +
                            ") exceed bufferView " + std::to_string(viewIndex) + " (" +
                            std::to_string(view.byteLength) + " bytes)");
    return model.buffers[std::size_t(view.buffer)].data.data() + view.byteOffset + offset;
}

/// Reads accessor `index` as doubles, `components` per element, applying
/// sparse substitution. `allowedTypes` lists the component types the
/// attribute may use.
std::vector<double> readAccessor(const Context& ctx, const std::string& where, int index, int expectedType,
                                 std::initializer_list<int> allowedComponentTypes) {
    const tinygltf::Model& model = ctx.model;
    if (index < 0 || std::size_t(index) >= model.accessors.size())
        ctx.fail(where, "accessor " + std::to_string(index) + " out of range (" +
                            std::to_string(model.accessors.size()) + " accessors)");
    const tinygltf::Accessor& acc = model.accessors[std::size_t(index)];
    const std::string accWhere = where + ": accessor " + std::to_string(index);
    if (acc.type != expectedType)
        ctx.fail(accWhere, "type " + std::to_string(acc.type) + " is not the expected " + std::to_string(expectedType));
    if (std::find(allowedComponentTypes.begin(), allowedComponentTypes.end(), acc.componentType) ==
        allowedComponentTypes.end())
        ctx.fail(accWhere, "componentType " + std::to_string(acc.componentType) + " is not allowed here");
    const std::size_t nComp = componentCount(acc.type);
    const std::size_t compSize = componentSize(acc.componentType);
    const std::size_t elementSize = nComp * compSize;
    constexpr std::size_t kMaxCount = std::size_t(1) << 32;
    if (acc.count > kMaxCount) ctx.fail(accWhere, "count " + std::to_string(acc.count) + " is too large");

    std::vector<double> out;
    if (acc.bufferView >= 0) {
        const tinygltf::BufferView& view =
            std::size_t(acc.bufferView) < model.bufferViews.size() ? model.bufferViews[std::size_t(acc.bufferView)]
                                                                   : tinygltf::BufferView();
        std::size_t stride = view.byteStride ? view.byteStride : elementSize;
        if (view.byteStride && (view.byteStride < elementSize || view.byteStride % compSize != 0))
            ctx.fail(accWhere, "byteStride " + std::to_string(view.byteStride) + " of bufferView " +
                                   std::to_string(acc.bufferView) + " does not fit elements of " +
                                   std::to_string(elementSize) + " bytes");
        if (acc.byteOffset % compSize != 0)
            ctx.fail(accWhere, "byteOffset " + std::to_string(acc.byteOffset) + " is not a multiple of the component size");
        // Range checks first, so a lying count cannot make us allocate.
        const unsigned char* base = viewData(ctx, accWhere, acc.bufferView, acc.byteOffset, acc.count, elementSize, stride);
        out.assign(acc.count * nComp, 0.0);
        for (std::size_t i = 0; i < acc.count; ++i)
            for (std::size_t c = 0; c < nComp; ++c)
                out[i * nComp + c] = readComponent(base + i * stride + c * compSize, acc.componentType, acc.normalized);
    } else {
        // Nothing in the file backs the count of an accessor without a buffer
        // view (it is all zeros, or sparse), so a tiny file could claim
        // billions of elements: cap it before allocating.
        constexpr std::size_t kMaxUnbackedCount = std::size_t(1) << 24;
        if (acc.count > kMaxUnbackedCount)
            ctx.fail(accWhere, "count " + std::to_string(acc.count) + " without a bufferView exceeds the limit of " +
                                   std::to_string(kMaxUnbackedCount) + " elements");
        out.assign(acc.count * nComp, 0.0);
    }
    if (acc.bufferView < 0 && !acc.sparse.isSparse) {
        // Spec: an accessor without a buffer view is all zeros; that is what
        // `out` holds. Worth a warning, since it is almost always a mistake.
        ctx.warning(accWhere + ": no bufferView, read as zeros");
    }

    if (acc.sparse.isSparse) {
        const std::string sparseWhere = accWhere + ": sparse";
        if (acc.sparse.count < 0 || std::size_t(acc.sparse.count) > acc.count)
            ctx.fail(sparseWhere, "count " + std::to_string(acc.sparse.count) + " exceeds accessor count " +
                                      std::to_string(acc.count));
        const std::size_t n = std::size_t(acc.sparse.count);
        const int idxType = acc.sparse.indices.componentType;
        if (idxType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && idxType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
            idxType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
            ctx.fail(sparseWhere, "indices componentType " + std::to_string(idxType) + " is not allowed");
        if (acc.sparse.indices.byteOffset < 0 || acc.sparse.values.byteOffset < 0)
            ctx.fail(sparseWhere, "negative byteOffset");
        const std::size_t idxSize = componentSize(idxType);
        const unsigned char* idx = viewData(ctx, sparseWhere + " indices", acc.sparse.indices.bufferView,
                                            std::size_t(acc.sparse.indices.byteOffset), n, idxSize, idxSize);
        const unsigned char* val = viewData(ctx, sparseWhere + " values", acc.sparse.values.bufferView,
                                            std::size_t(acc.sparse.values.byteOffset), n, elementSize, elementSize);
        for (std::size_t k = 0; k < n; ++k) {
            const double target = readComponent(idx + k * idxSize, idxType, false);
            if (target >= double(acc.count))
                ctx.fail(sparseWhere, "index " + formatNumber(target) + " out of range (" + std::to_string(acc.count) +
                                          " elements)");
            const std::size_t t = std::size_t(target);
            for (std::size_t c = 0; c < nComp; ++c)
                out[t * nComp + c] = readComponent(val + k * elementSize + c * compSize, acc.componentType, acc.normalized);
        }
    }
    return out;
}

// ---------------------------------------------------------------------------
// Meshes

/// A glTF mesh decoded once, shared by every node that instances it.
struct DecodedMesh {
    std::vector<Vec3> positions;
    std::vector<Triangle> triangles;
    std::vector<std::uint32_t> materials;
};

DecodedMesh decodeMesh(const Context& ctx, int meshIndex, const std::string& nodeWhere,
                       std::uint32_t defaultMaterial, bool& usedDefaultMaterial) {
    const tinygltf::Model& model = ctx.model;
    const tinygltf::Mesh& mesh = model.meshes[std::size_t(meshIndex)];
    const std::string meshWhere = nodeWhere + " " + meshLabel(model, meshIndex);
    DecodedMesh out;
    for (std::size_t p = 0; p < mesh.primitives.size(); ++p) {
        const tinygltf::Primitive& prim = mesh.primitives[p];
        const std::string where = meshWhere + " primitive " + std::to_string(p);
        const int mode = prim.mode == kModeDefault ? kModeTriangles : prim.mode;
        if (mode == kModePoints || mode == kModeLines || mode == kModeLineLoop || mode == kModeLineStrip) {
            ctx.warning(where + ": mode " + std::to_string(mode) + " (points/lines) skipped");
            continue;
        }
        if (mode != kModeTriangles && mode != kModeTriangleStrip && mode != kModeTriangleFan)
            ctx.fail(where, "unknown mode " + std::to_string(mode));
        if (!prim.targets.empty()) ctx.warning(where + ": morph targets ignored (base shape used)");

        const auto pos = prim.attributes.find("POSITION");
        if (pos == prim.attributes.end()) ctx.fail(where, "no POSITION attribute");
        const std::vector<double> xyz = readAccessor(
            ctx, where + ": POSITION", pos->second, TINYGLTF_TYPE_VEC3,
            {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_BYTE, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
             TINYGLTF_COMPONENT_TYPE_SHORT, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT});
        const std::size_t nVerts = xyz.size() / 3;
        for (std::size_t v = 0; v < nVerts; ++v) {
            const Vec3 q{xyz[3 * v], xyz[3 * v + 1], xyz[3 * v + 2]};
            if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z))
                ctx.fail(where, "vertex " + std::to_string(v) + " position is not finite (" + formatNumber(q.x) + ", " +
                                    formatNumber(q.y) + ", " + formatNumber(q.z) + ")");
        }

        std::vector<std::uint32_t> indices;
        if (prim.indices >= 0) {
            const std::vector<double> raw =
                readAccessor(ctx, where + ": indices", prim.indices, TINYGLTF_TYPE_SCALAR,
                             {TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT,
                              TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT});
            indices.reserve(raw.size());
            for (double d : raw) {
                if (d >= double(nVerts))
                    ctx.fail(where, "index " + formatNumber(d) + " out of range (" + std::to_string(nVerts) +
                                        " vertices)");
                indices.push_back(std::uint32_t(d));
            }
        } else {
            if (nVerts > std::numeric_limits<std::uint32_t>::max()) ctx.fail(where, "too many vertices");
            indices.resize(nVerts);
            for (std::size_t i = 0; i < nVerts; ++i) indices[i] = std::uint32_t(i);
        }

        std::uint32_t material = defaultMaterial;
        if (prim.material >= 0) {
            if (std::size_t(prim.material) >= model.materials.size())
                ctx.fail(where, "material " + std::to_string(prim.material) + " out of range (" +
                                    std::to_string(model.materials.size()) + " materials)");
            material = std::uint32_t(prim.material);
        } else {
            usedDefaultMaterial = true;
        }

        const std::size_t base = out.positions.size();
        if (base + nVerts > std::numeric_limits<std::uint32_t>::max()) ctx.fail(where, "too many vertices");
        for (std::size_t v = 0; v < nVerts; ++v) out.positions.push_back({xyz[3 * v], xyz[3 * v + 1], xyz[3 * v + 2]});
        const auto b = std::uint32_t(base);
        auto emit = [&](std::uint32_t i0, std::uint32_t i1, std::uint32_t i2) {
            out.triangles.push_back({b + i0, b + i1, b + i2});
            out.materials.push_back(material);
        };
        const std::size_t n = indices.size();
        if (mode == kModeTriangles) {
            if (n % 3 != 0)
                ctx.fail(where, std::to_string(n) + " indices is not a multiple of 3 (mode TRIANGLES)");
            for (std::size_t i = 0; i + 2 < n; i += 3) emit(indices[i], indices[i + 1], indices[i + 2]);
        } else if (mode == kModeTriangleStrip) {
            // glTF 2.0 §3.7.2.1: p_i = {v_i, v_{i+(1+i%2)}, v_{i+(2−i%2)}} keeps every triangle CCW.
            for (std::size_t i = 0; i + 2 < n; ++i)
                emit(indices[i], indices[i + 1 + i % 2], indices[i + 2 - i % 2]);
        } else {
            // glTF 2.0 §3.7.2.1: p_i = {v_{i+1}, v_{i+2}, v_0}.
            for (std::size_t i = 0; i + 2 < n; ++i) emit(indices[i + 1], indices[i + 2], indices[0]);
        }
    }
    if (out.triangles.empty()) ctx.fail(meshWhere, "no triangles (empty mesh)");
    return out;
}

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

Scene convert(const Context& ctx) {
    const tinygltf::Model& model = ctx.model;
    checkRequiredExtensions(ctx);
    const std::size_t nNodes = model.nodes.size();
    Scene scene;
    scene.sourcePath = ctx.path;

    // Roots: the default scene, else scene 0, else every node nobody names as a child.
    std::vector<int> roots;
    std::string sceneLabel;
    const tinygltf::Scene* gltfScene = nullptr;
    if (!model.scenes.empty()) {
        int s = model.defaultScene >= 0 ? model.defaultScene : 0;
        if (std::size_t(s) >= model.scenes.size())
            throw Error(ctx.path + ": scene " + std::to_string(s) + " out of range (" +
                        std::to_string(model.scenes.size()) + " scenes)");
        gltfScene = &model.scenes[std::size_t(s)];
        roots = gltfScene->nodes;
        sceneLabel = "scene " + std::to_string(s);
    } else {
        std::vector<bool> isChild(nNodes, false);
        for (const tinygltf::Node& n : model.nodes)
            for (int c : n.children)
                if (c >= 0 && std::size_t(c) < nNodes) isChild[std::size_t(c)] = true;
        for (std::size_t i = 0; i < nNodes; ++i)
            if (!isChild[i]) roots.push_back(int(i));
        sceneLabel = "the root nodes (the file has no scenes)";
    }

    // Global transforms, parent → child. glTF requires a forest: a node
    // reached twice (a cycle or a shared child) is an error, not a loop.
    std::vector<std::optional<Affine>> global(nNodes);
    std::vector<std::pair<int, Affine>> stack;
    for (auto it = roots.rbegin(); it != roots.rend(); ++it) stack.push_back({*it, Affine{}});
    for (int r : roots)
        if (r < 0 || std::size_t(r) >= nNodes)
            throw Error(ctx.path + ": " + sceneLabel + ": node " + std::to_string(r) + " out of range (" +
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

    for (std::size_t i = 0; i < model.materials.size(); ++i) scene.materials.push_back(convertMaterial(ctx, int(i)));
    const auto defaultMaterial = std::uint32_t(scene.materials.size());
    bool usedDefault = false;

    std::map<int, DecodedMesh> decoded;
    std::set<std::string> usedNames;
    std::map<std::string, int> nextSuffix;
    for (std::size_t i = 0; i < nNodes; ++i) {
        if (!global[i]) continue; // not in the chosen scene
        const tinygltf::Node& node = model.nodes[i];
        const std::string where = nodeLabel(model, int(i));
        if (node.camera >= 0) {
            if (std::size_t(node.camera) >= model.cameras.size())
                throw Error(ctx.path + ": " + where + ": camera " + std::to_string(node.camera) + " out of range (" +
                            std::to_string(model.cameras.size()) + " cameras)");
            const tinygltf::Camera& cam = model.cameras[std::size_t(node.camera)];
            if (cam.type == "perspective") {
                Camera c;
                c.name = !cam.name.empty() ? cam.name : node.name;
                c.worldFromCamera = *global[i];
                const auto& p = cam.perspective;
                if (!(p.yfov > 0) || !std::isfinite(p.yfov))
                    throw Error(ctx.path + ": " + where + ": camera " + std::to_string(node.camera) +
                                ": yfov must be positive");
                c.yfov = p.yfov;
                c.aspectRatio = std::isfinite(p.aspectRatio) && p.aspectRatio > 0 ? p.aspectRatio : 0;
                if (std::isfinite(p.znear) && p.znear > 0) c.znear = p.znear;
                c.zfar = std::isfinite(p.zfar) && p.zfar > c.znear ? p.zfar : 0;
                scene.cameras.push_back(c);
            } else {
                ctx.warning(where + ": camera " + std::to_string(node.camera) + " of type \"" + cam.type +
                            "\" skipped (only perspective cameras are used)");
            }
        }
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
        std::string base = sanitizeName(!node.name.empty() ? node.name : obj.meshName);
        if (base.empty()) base = "node" + std::to_string(i);
        std::string name = base;
        if (usedNames.count(name)) {
            int& k = nextSuffix[base];
            if (k < 2) k = 2;
            do name = base + "_" + std::to_string(k++);
            while (usedNames.count(name));
        }
        usedNames.insert(name);
        obj.name = name;
        // Finite positions and a finite transform can still overflow together
        // (scale 1e300 on a 1e10 m mesh); the bake would see inf everywhere.
        for (std::size_t v = 0; v < obj.positions.size(); ++v) {
            const Vec3 w = obj.worldFromObject.applyPoint(obj.positions[v]);
            if (!std::isfinite(w.x) || !std::isfinite(w.y) || !std::isfinite(w.z))
                throw Error(ctx.path + ": " + where + ": vertex " + std::to_string(v) + " is not finite in world space (" +
                            formatNumber(w.x) + ", " + formatNumber(w.y) + ", " + formatNumber(w.z) +
                            "): the node transform is too large for its mesh");
        }
        scene.objects.push_back(std::move(obj));
    }
    if (usedDefault) {
        Material d;
        d.name = "default";
        scene.materials.push_back(d);
    }
    if (scene.objects.empty()) throw Error(ctx.path + ": no objects (no mesh nodes in " + sceneLabel + ")");
    if (gltfScene) scene.medium = readMedium(ctx, gltfScene->extras);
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
