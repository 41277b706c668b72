// The bare Embree loop that haze-bench measures the bake against
// (embree_ceiling.h). Deliberately independent of ray_tracer.cpp.

#include "embree_ceiling.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <chrono>
#include <limits>
#include <string>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/parallel.h"

namespace haze::scene {

namespace {

constexpr std::size_t kPacket = 16;

std::int64_t traceSlice(RTCScene scene, std::span<const Ray> rays, CeilingQuery query) {
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    context.flags = RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
    alignas(64) int valid[kPacket];
    alignas(64) RTCRayHit16 packet;
    std::int64_t hits = 0;
    for (std::size_t base = 0; base < rays.size(); base += kPacket) {
        const std::size_t n = std::min(kPacket, rays.size() - base);
        RTCRay16& r = packet.ray;
        for (std::size_t k = 0; k < kPacket; ++k) {
            const Ray& ray = rays[base + (k < n ? k : 0)];
            valid[k] = k < n ? -1 : 0;
            r.org_x[k] = ray.origin[0], r.org_y[k] = ray.origin[1], r.org_z[k] = ray.origin[2];
            r.dir_x[k] = ray.direction[0], r.dir_y[k] = ray.direction[1], r.dir_z[k] = ray.direction[2];
            r.tnear[k] = ray.tNear;
            r.tfar[k] = ray.tFar;
            r.time[k] = 0;
            r.mask[k] = 0xffffffffu;
            r.id[k] = unsigned(k);
            r.flags[k] = 0;
        }
        if (query == CeilingQuery::Occluded) {
            rtcOccluded16(valid, scene, &context, &r);
            for (std::size_t k = 0; k < n; ++k) hits += r.tfar[k] == -std::numeric_limits<float>::infinity();
        } else {
            for (std::size_t k = 0; k < kPacket; ++k) {
                packet.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
                packet.hit.primID[k] = RTC_INVALID_GEOMETRY_ID;
                packet.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
            }
            rtcIntersect16(valid, scene, &context, &packet);
            for (std::size_t k = 0; k < n; ++k) hits += packet.hit.geomID[k] != RTC_INVALID_GEOMETRY_ID;
        }
    }
    return hits;
}

} // namespace

CeilingResult bareEmbreeThroughput(std::span<const Vec3> positions, std::span<const Triangle> triangles,
                                   std::size_t batchCount,
                                   const std::function<void(std::size_t batch, std::vector<Ray>& rays)>& makeBatch,
                                   int threads, CeilingQuery query, int repeats) {
    if (threads < 1) throw Error("bareEmbreeThroughput: threads = " + std::to_string(threads) + " must be >= 1");
    RTCDevice device = rtcNewDevice(nullptr);
    if (!device) throw Error("Embree: bareEmbreeThroughput: cannot create device");
    RTCScene scene = rtcNewScene(device);
    rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_HIGH);
    RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* vb = static_cast<float*>(
        rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), positions.size()));
    auto* ib = static_cast<std::uint32_t*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                                   3 * sizeof(std::uint32_t), triangles.size()));
    if (!vb || !ib) {
        rtcReleaseGeometry(geom);
        rtcReleaseScene(scene);
        rtcReleaseDevice(device);
        throw Error("Embree: bareEmbreeThroughput: cannot allocate geometry buffers");
    }
    for (std::size_t i = 0; i < positions.size(); ++i) {
        vb[3 * i] = float(positions[i].x), vb[3 * i + 1] = float(positions[i].y), vb[3 * i + 2] = float(positions[i].z);
    }
    for (std::size_t t = 0; t < triangles.size(); ++t)
        for (int c = 0; c < 3; ++c) ib[3 * t + c] = triangles[t][c];
    rtcSetGeometryBuildQuality(geom, RTC_BUILD_QUALITY_HIGH);
    rtcCommitGeometry(geom);
    rtcAttachGeometry(scene, geom);
    rtcReleaseGeometry(geom);
    rtcCommitScene(scene);
    if (rtcGetDeviceError(device) != RTC_ERROR_NONE) {
        rtcReleaseScene(scene);
        rtcReleaseDevice(device);
        throw Error("Embree: bareEmbreeThroughput: scene build failed");
    }

    // One slice of batches per worker; counts and times per slice, summed in
    // slice order afterwards.
    CeilingResult result;
    const std::size_t slices = std::size_t(threads);
    std::vector<std::int64_t> hits(slices, 0), rayCount(slices, 0);
    std::vector<double> traced(slices, 0.0);
    ParallelOptions parallel;
    parallel.threads = threads;
    parallelFor(slices, parallel, [&](std::size_t begin, std::size_t end, int) {
        std::vector<Ray> rays;
        for (std::size_t t = begin; t < end; ++t)
            for (int rep = 0; rep < std::max(1, repeats); ++rep)
                for (std::size_t b = t; b < batchCount; b += slices) {
                    rays.clear();
                    makeBatch(b, rays);
                    const auto start = std::chrono::steady_clock::now();
                    hits[t] += traceSlice(scene, rays, query);
                    traced[t] += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
                    rayCount[t] += std::int64_t(rays.size());
                }
    });
    result.seconds = *std::max_element(traced.begin(), traced.end());
    rtcReleaseScene(scene);
    rtcReleaseDevice(device);
    for (std::size_t t = 0; t < slices; ++t) {
        result.rays += rayCount[t];
        result.hits += hits[t];
    }
    result.raysPerSecond = result.rays / std::max(result.seconds, 1e-12);
    return result;
}

} // namespace haze::scene
