// glTF meshes: accessors (every index, offset, stride and count checked
// against its buffer view and buffer before it is read) and primitives.

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "gltf_internal.h"
#include "haze/format/text.h"

namespace haze::scene::detail {
namespace {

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
/// The little-endian value of type T at `p` (unaligned).
template <class T> double load(const unsigned char* p) {
    T v;
    std::memcpy(&v, p, sizeof v);
    return double(v);
}

double readComponent(const unsigned char* p, int componentType, bool normalized) {
    switch (componentType) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: return normalized ? std::max(load<std::int8_t>(p) / 127.0, -1.0) : load<std::int8_t>(p);
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return load<std::uint8_t>(p) / (normalized ? 255.0 : 1.0);
    case TINYGLTF_COMPONENT_TYPE_SHORT:
        return normalized ? std::max(load<std::int16_t>(p) / 32767.0, -1.0) : load<std::int16_t>(p);
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return load<std::uint16_t>(p) / (normalized ? 65535.0 : 1.0);
    case TINYGLTF_COMPONENT_TYPE_INT: return load<std::int32_t>(p);
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: return load<std::uint32_t>(p);
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return load<float>(p);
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

} // namespace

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

} // namespace haze::scene::detail
