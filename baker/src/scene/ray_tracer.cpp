// The only translation unit that includes Embree.

#include "haze/scene/ray_tracer.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <string>
#include <vector>

#include "haze/format/error.h"

namespace haze::scene {

namespace {

constexpr std::size_t kPacket = 16;

const char* errorName(RTCError e) {
    switch (e) {
    case RTC_ERROR_NONE: return "no error";
    case RTC_ERROR_UNKNOWN: return "unknown error";
    case RTC_ERROR_INVALID_ARGUMENT: return "invalid argument";
    case RTC_ERROR_INVALID_OPERATION: return "invalid operation";
    case RTC_ERROR_OUT_OF_MEMORY: return "out of memory";
    case RTC_ERROR_UNSUPPORTED_CPU: return "unsupported CPU";
    case RTC_ERROR_CANCELLED: return "cancelled";
    }
    return "unknown error";
}

} // namespace

struct RayTracer::Impl {
    RTCDevice device = nullptr;
    RTCScene scene = nullptr;
    bool committed = false;

    /// Per Embree geometry id: the caller's id and our own copy of the
    /// vertices, so frontFacing follows our winding, not Embree's Ng sign.
    struct MeshData {
        std::uint32_t userId;
        std::vector<float> positions; // xyz
        std::vector<std::uint32_t> indices;
    };
    std::vector<MeshData> meshes;

    // Embree reports errors through a callback that may run on any thread.
    std::mutex errorMutex;
    std::string lastError;

    static void onError(void* user, RTCError code, const char* message) {
        auto* self = static_cast<Impl*>(user);
        std::lock_guard<std::mutex> lock(self->errorMutex);
        self->lastError = std::string(errorName(code)) + (message && *message ? std::string(": ") + message : "");
    }

    void check(const std::string& what) {
        const RTCError code = rtcGetDeviceError(device);
        if (code == RTC_ERROR_NONE) return;
        std::lock_guard<std::mutex> lock(errorMutex);
        const std::string msg = lastError.empty() ? errorName(code) : lastError;
        lastError.clear();
        throw Error("Embree: " + what + ": " + msg);
    }

    void requireCommitted(const char* what) const {
        if (!committed) throw Error(std::string("RayTracer::") + what + ": called before commit()");
    }

    bool frontFacing(unsigned geomID, unsigned primID, const float dir[3]) const {
        const MeshData& m = meshes[geomID];
        const float* v0 = &m.positions[3 * std::size_t(m.indices[3 * std::size_t(primID)])];
        const float* v1 = &m.positions[3 * std::size_t(m.indices[3 * std::size_t(primID) + 1])];
        const float* v2 = &m.positions[3 * std::size_t(m.indices[3 * std::size_t(primID) + 2])];
        const float e1[3] = {v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2]};
        const float e2[3] = {v2[0] - v0[0], v2[1] - v0[1], v2[2] - v0[2]};
        const float n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
        return dir[0] * n[0] + dir[1] * n[1] + dir[2] * n[2] < 0;
    }

    Hit makeHit(float tfar, unsigned geomID, unsigned primID, float u, float v, const float dir[3]) const {
        Hit h;
        if (geomID == RTC_INVALID_GEOMETRY_ID) {
            h.t = std::numeric_limits<float>::infinity();
            return h;
        }
        h.t = tfar;
        h.geometryId = meshes[geomID].userId;
        h.primitiveId = primID;
        h.u = u;
        h.v = v;
        h.frontFacing = frontFacing(geomID, primID, dir);
        return h;
    }
};

RayTracer::RayTracer() : mImpl(std::make_unique<Impl>()) {
    mImpl->device = rtcNewDevice(nullptr);
    if (!mImpl->device) {
        const RTCError code = rtcGetDeviceError(nullptr);
        throw Error(std::string("Embree: cannot create device: ") + errorName(code));
    }
    rtcSetDeviceErrorFunction(mImpl->device, &Impl::onError, mImpl.get());
    mImpl->scene = rtcNewScene(mImpl->device);
    mImpl->check("rtcNewScene");
    // ROBUST: watertight traversal, so rays through shared edges and
    // vertices of closed meshes do not leak (the bake relies on occlusion).
    rtcSetSceneFlags(mImpl->scene, RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(mImpl->scene, RTC_BUILD_QUALITY_HIGH);
    mImpl->check("scene setup");
}

RayTracer::~RayTracer() {
    if (mImpl->scene) rtcReleaseScene(mImpl->scene);
    if (mImpl->device) rtcReleaseDevice(mImpl->device);
}

void RayTracer::addMesh(std::uint32_t id, std::span<const Vec3> positions, std::span<const Triangle> triangles) {
    Impl& I = *mImpl;
    const std::string where = "RayTracer::addMesh(id " + std::to_string(id) + ")";
    if (I.committed) throw Error(where + ": called after commit()");
    for (const Impl::MeshData& m : I.meshes)
        if (m.userId == id) throw Error(where + ": id already used");
    if (id == Hit::kInvalidId) throw Error(where + ": id is reserved for \"no hit\"");
    if (positions.size() > std::numeric_limits<std::uint32_t>::max() || triangles.size() > std::numeric_limits<std::uint32_t>::max())
        throw Error(where + ": mesh too large");

    Impl::MeshData data;
    data.userId = id;
    data.positions.reserve(positions.size() * 3);
    for (std::size_t i = 0; i < positions.size(); ++i) {
        const Vec3& p = positions[i];
        const float f[3] = {float(p.x), float(p.y), float(p.z)};
        if (!std::isfinite(f[0]) || !std::isfinite(f[1]) || !std::isfinite(f[2]))
            throw Error(where + ": vertex " + std::to_string(i) + " is not finite in single precision");
        data.positions.insert(data.positions.end(), f, f + 3);
    }
    data.indices.reserve(triangles.size() * 3);
    for (std::size_t t = 0; t < triangles.size(); ++t)
        for (std::uint32_t i : triangles[t]) {
            if (i >= positions.size())
                throw Error(where + ": triangle " + std::to_string(t) + ": index " + std::to_string(i) +
                            " out of range (" + std::to_string(positions.size()) + " vertices)");
            data.indices.push_back(i);
        }

    RTCGeometry geom = rtcNewGeometry(I.device, RTC_GEOMETRY_TYPE_TRIANGLE);
    I.check(where + ": rtcNewGeometry");
    // rtcSetNewGeometryBuffer allocates with the padding Embree's SIMD loads need.
    auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                           3 * sizeof(float), positions.size()));
    auto* ib = static_cast<std::uint32_t*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                                   3 * sizeof(std::uint32_t), triangles.size()));
    if ((!vb && !positions.empty()) || (!ib && !triangles.empty())) {
        rtcReleaseGeometry(geom);
        I.check(where + ": rtcSetNewGeometryBuffer");
        throw Error("Embree: " + where + ": cannot allocate geometry buffers");
    }
    std::copy(data.positions.begin(), data.positions.end(), vb);
    std::copy(data.indices.begin(), data.indices.end(), ib);
    rtcSetGeometryBuildQuality(geom, RTC_BUILD_QUALITY_HIGH);
    rtcCommitGeometry(geom);
    const unsigned geomID = rtcAttachGeometry(I.scene, geom);
    rtcReleaseGeometry(geom);
    I.check(where + ": attach");
    if (geomID != I.meshes.size()) throw Error("Embree: " + where + ": unexpected geometry id");
    I.meshes.push_back(std::move(data));
}

void RayTracer::commit() {
    rtcCommitScene(mImpl->scene);
    mImpl->check("rtcCommitScene");
    mImpl->committed = true;
}

Hit RayTracer::intersect(const Ray& ray) const {
    mImpl->requireCommitted("intersect");
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    RTCRayHit rh;
    rh.ray.org_x = ray.origin[0], rh.ray.org_y = ray.origin[1], rh.ray.org_z = ray.origin[2];
    rh.ray.dir_x = ray.direction[0], rh.ray.dir_y = ray.direction[1], rh.ray.dir_z = ray.direction[2];
    rh.ray.tnear = ray.tNear;
    rh.ray.tfar = ray.tFar;
    rh.ray.time = 0;
    rh.ray.mask = 0xffffffffu;
    rh.ray.id = 0;
    rh.ray.flags = 0;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(mImpl->scene, &context, &rh);
    return mImpl->makeHit(rh.ray.tfar, rh.hit.geomID, rh.hit.primID, rh.hit.u, rh.hit.v, ray.direction);
}

bool RayTracer::occluded(const Ray& ray) const {
    mImpl->requireCommitted("occluded");
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    RTCRay r;
    r.org_x = ray.origin[0], r.org_y = ray.origin[1], r.org_z = ray.origin[2];
    r.dir_x = ray.direction[0], r.dir_y = ray.direction[1], r.dir_z = ray.direction[2];
    r.tnear = ray.tNear;
    r.tfar = ray.tFar;
    r.time = 0;
    r.mask = 0xffffffffu;
    r.id = 0;
    r.flags = 0;
    rtcOccluded1(mImpl->scene, &context, &r);
    // Embree marks an occluded ray by setting tfar to −∞.
    return r.tfar == -std::numeric_limits<float>::infinity();
}

namespace {
/// Rays base..base+n of `rays` into one 16-wide packet; the unused lanes
/// repeat ray `base` and are masked off in `valid`.
void loadPacket(std::span<const Ray> rays, std::size_t base, std::size_t n, RTCRay16& packet, int* valid) {
    for (std::size_t k = 0; k < kPacket; ++k) {
        valid[k] = k < n ? -1 : 0;
        const Ray& r = rays[base + (k < n ? k : 0)];
        packet.org_x[k] = r.origin[0], packet.org_y[k] = r.origin[1], packet.org_z[k] = r.origin[2];
        packet.dir_x[k] = r.direction[0], packet.dir_y[k] = r.direction[1], packet.dir_z[k] = r.direction[2];
        packet.tnear[k] = r.tNear;
        packet.tfar[k] = r.tFar;
        packet.time[k] = 0;
        packet.mask[k] = 0xffffffffu;
        packet.id[k] = unsigned(k);
        packet.flags[k] = 0;
    }
}
} // namespace

void RayTracer::intersect(std::span<const Ray> rays, std::span<Hit> hits, bool coherent) const {
    mImpl->requireCommitted("intersect");
    if (hits.size() != rays.size()) throw Error("RayTracer::intersect: hits.size() != rays.size()");
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    context.flags = coherent ? RTC_INTERSECT_CONTEXT_FLAG_COHERENT : RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
    RTCRayHit16 packet;
    alignas(64) int valid[kPacket];
    for (std::size_t base = 0; base < rays.size(); base += kPacket) {
        const std::size_t n = std::min(kPacket, rays.size() - base);
        loadPacket(rays, base, n, packet.ray, valid);
        for (std::size_t k = 0; k < kPacket; ++k) {
            packet.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
            packet.hit.primID[k] = RTC_INVALID_GEOMETRY_ID;
            packet.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
        }
        rtcIntersect16(valid, mImpl->scene, &context, &packet);
        for (std::size_t k = 0; k < n; ++k)
            hits[base + k] = mImpl->makeHit(packet.ray.tfar[k], packet.hit.geomID[k], packet.hit.primID[k],
                                            packet.hit.u[k], packet.hit.v[k], rays[base + k].direction);
    }
}

void RayTracer::occluded(std::span<const Ray> rays, std::span<std::uint8_t> occluded) const {
    mImpl->requireCommitted("occluded");
    if (occluded.size() != rays.size()) throw Error("RayTracer::occluded: occluded.size() != rays.size()");
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    context.flags = RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
    RTCRay16 packet;
    alignas(64) int valid[kPacket];
    for (std::size_t base = 0; base < rays.size(); base += kPacket) {
        const std::size_t n = std::min(kPacket, rays.size() - base);
        loadPacket(rays, base, n, packet, valid);
        rtcOccluded16(valid, mImpl->scene, &context, &packet);
        for (std::size_t k = 0; k < n; ++k)
            occluded[base + k] = packet.tfar[k] == -std::numeric_limits<float>::infinity() ? 1 : 0;
    }
}

void RayTracer::occluded(const float origin[3], std::size_t count, const float* dirX, const float* dirY,
                         const float* dirZ, float tFar, std::uint8_t* occluded) const {
    mImpl->requireCommitted("occluded");
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    context.flags = RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
    alignas(64) RTCRay16 packet;
    alignas(64) int valid[kPacket];
    // Everything but the directions and tfar (the only field
    // rtcOccluded16 writes) is the same for every packet.
    for (std::size_t k = 0; k < kPacket; ++k) {
        packet.org_x[k] = origin[0], packet.org_y[k] = origin[1], packet.org_z[k] = origin[2];
        packet.tnear[k] = 0;
        packet.time[k] = 0;
        packet.mask[k] = 0xffffffffu;
        packet.id[k] = unsigned(k);
        packet.flags[k] = 0;
        valid[k] = -1;
    }
    constexpr float kOccluded = -std::numeric_limits<float>::infinity();
    for (std::size_t base = 0; base < count; base += kPacket) {
        const std::size_t n = std::min(kPacket, count - base);
        if (n == kPacket) {
            std::copy_n(dirX + base, kPacket, packet.dir_x);
            std::copy_n(dirY + base, kPacket, packet.dir_y);
            std::copy_n(dirZ + base, kPacket, packet.dir_z);
        } else {
            for (std::size_t k = 0; k < kPacket; ++k) {
                const std::size_t at = base + (k < n ? k : 0);
                packet.dir_x[k] = dirX[at], packet.dir_y[k] = dirY[at], packet.dir_z[k] = dirZ[at];
                valid[k] = k < n ? -1 : 0;
            }
        }
        for (std::size_t k = 0; k < kPacket; ++k) packet.tfar[k] = tFar;
        rtcOccluded16(valid, mImpl->scene, &context, &packet);
        for (std::size_t k = 0; k < n; ++k) occluded[base + k] = packet.tfar[k] == kOccluded ? 1 : 0;
    }
}

} // namespace haze::scene
