#pragma once
// Pieces shared by the two renderers (not a public header).

#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "haze/format/math.h"
#include "haze/format/parallel.h"
#include "haze/scene/ray_tracer.h"
#include "haze/scene/scene.h"
#include "haze/view/render.h"

namespace haze::view::detail {

constexpr float kInfinity = std::numeric_limits<float>::infinity();

/// The haze::parallelFor options of one render stage: `threads` workers,
/// chunks of `grain` rows, progress(stage, fraction) on the calling thread.
ParallelOptions stageOptions(int threads, std::size_t grain, const RenderCallbacks& callbacks,
                             const std::string& stage);

/// The scene's triangles in the world frame of the render pose, in one
/// RayTracer whose geometry ids are object indices.
class SceneGeometry {
public:
    explicit SceneGeometry(const scene::Scene& scene);
    const scene::RayTracer& tracer() const { return mTracer; }
    const scene::Scene& scene() const { return *mScene; }
    /// World positions of object o.
    const std::vector<Vec3>& positions(std::uint32_t o) const { return mWorld[o]; }
    /// Unit counter-clockwise normal of a triangle (world frame; 0 for a
    /// degenerate one), computed once.
    const Vec3& triangleNormal(std::uint32_t object, std::uint32_t triangle) const {
        return mNormals[object][triangle];
    }
    const scene::Material& material(std::uint32_t object, std::uint32_t triangle) const;

private:
    const scene::Scene* mScene;
    std::vector<std::vector<Vec3>> mWorld;
    std::vector<std::vector<Vec3>> mNormals;
    scene::RayTracer mTracer;
};

/// First surface along the primary ray of every pixel.
struct PrimaryHit {
    float t = kInfinity;              ///< distance along the unit ray; ∞ if none
    std::uint32_t object = scene::Hit::kInvalidId;
    std::uint32_t triangle = 0;
    bool frontFacing = false;
};

/// The shading normal rule shared by both renderers: the CCW normal, turned
/// toward the camera when the material is doubleSided.
Vec3 shadingNormal(const SceneGeometry& geometry, const PrimaryHit& hit, const Vec3& viewDirection);
/// Whether a hit sees the emitting side (front, or any side if doubleSided).
bool seesEmittingSide(const scene::Material& material, bool frontFacing);

inline scene::Ray makeRay(const Vec3& origin, const Vec3& direction, float tNear, float tFar) {
    scene::Ray r;
    r.origin[0] = float(origin.x), r.origin[1] = float(origin.y), r.origin[2] = float(origin.z);
    r.direction[0] = float(direction.x), r.direction[1] = float(direction.y), r.direction[2] = float(direction.z);
    r.tNear = tNear;
    r.tFar = tFar;
    return r;
}

/// Adds the four output layers (airlight, surface, combined, depth).
Image makeImage(int width, int height);

/// Checks width/height/planes/lattice/spp/threads; throws haze::Error.
void checkSettings(const RenderSettings& settings);

/// The airlight strategies of the reference method (render_reference.cpp's
/// header), a bit set. renderReference() uses kStrategyDefault; the other
/// sets exist for the tests and bench/ (the two-strategy estimator it replaced).
enum ReferenceStrategy : unsigned {
    kStrategyArea = 1,      ///< (A) emitter point by area, t equiangular toward it, shadow ray
    kStrategyCone = 2,      ///< (B) t equiangular toward a light's bounding sphere, direction in its cone
    kStrategyPhase = 4,     ///< (C) t by the phase distance, direction by the Henyey–Greenstein lobe
    kStrategyPhaseCone = 8, ///< (D) t by the phase distance, direction in the light's cone
    kStrategyAll = 15,
    kStrategyDefault = kStrategyArea | kStrategyPhase | kStrategyPhaseCone, ///< D subsumes B (equal at g = 0)
};

/// The reference method with a chosen set of airlight strategies (each set is
/// unbiased; the balance heuristic runs over the set). Throws haze::Error for
/// bad settings or a set without A or B (the strategies that cover every path).
Image renderReference(const scene::Scene& scene, const RenderSettings& settings, unsigned strategies,
                      const RenderCallbacks& callbacks = {});

} // namespace haze::view::detail
