#pragma once
/// \file ray_tracer.h
/// A small interface over Embree 3 (the only file that includes Embree is
/// baker/src/scene/ray_tracer.cpp).

#include <cstdint>
#include <memory>
#include <span>

#include "haze/format/math.h"
#include "haze/scene/scene.h"

namespace haze::scene {

/// A ray query, single precision as Embree uses it.
struct Ray {
    float origin[3];
    float direction[3]; ///< need not be normalized; t is in units of |direction|
    float tNear = 0;
    float tFar = 1e30f;
};

/// The first hit along a ray.
struct Hit {
    float t = 0;                 ///< distance along the ray (∞ when missed)
    std::uint32_t geometryId = kInvalidId; ///< the id passed to addMesh()
    std::uint32_t primitiveId = kInvalidId; ///< triangle index within that mesh
    float u = 0, v = 0;          ///< barycentrics of vertices 1 and 2
    bool frontFacing = false;    ///< the ray hit the counter-clockwise (front) side
    static constexpr std::uint32_t kInvalidId = 0xffffffffu;
    bool hit() const { return geometryId != kInvalidId; }
};

/// A triangle-mesh scene for ray queries. Build with addMesh() calls, then
/// commit(); after commit() every query is thread-safe and lock-free, and
/// runs on the calling thread. Throws haze::Error for Embree failures.
class RayTracer {
public:
    RayTracer();
    ~RayTracer();
    RayTracer(const RayTracer&) = delete;
    RayTracer& operator=(const RayTracer&) = delete;

    /// Adds world-space triangles under `id` (reported back in Hit::geometryId).
    /// Copies the data. ids must be unique.
    void addMesh(std::uint32_t id, std::span<const Vec3> positions, std::span<const Triangle> triangles);
    void commit();

    Hit intersect(const Ray& ray) const;
    bool occluded(const Ray& ray) const;

    /// Batched queries (Embree packets/streams); hits.size() == rays.size().
    /// `coherent`: consecutive rays start close together and point in nearly
    /// the same direction (a row of primary rays), which Embree's packet
    /// traversal can exploit; the hits are the same either way.
    void intersect(std::span<const Ray> rays, std::span<Hit> hits, bool coherent = false) const;
    /// occluded[n] = 1 when ray n hits anything in (tNear, tFar).
    void occluded(std::span<const Ray> rays, std::span<std::uint8_t> occluded) const;

    /// Occlusion of `count` rays from one `origin`, directions given as
    /// structure of arrays (dirX[n], dirY[n], dirZ[n]), each over (0, tFar):
    /// occluded[n] = 1 when ray n hits anything, else 0. The arrays are the
    /// layout of Embree's 16-wide packets, so nothing is repacked per ray
    /// (the bake's cone-only occlusion estimator). Thread-safe after commit().
    void occluded(const float origin[3], std::size_t count, const float* dirX, const float* dirY, const float* dirZ,
                  float tFar, std::uint8_t* occluded) const;

private:
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

} // namespace haze::scene
