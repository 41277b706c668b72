#pragma once
/// \file embree_ceiling.h
/// The throughput ceiling of the bake: the same rays traced by a bare Embree
/// loop (no SH projection, no ray generation, no RayTracer wrapper), so that
/// haze-bench can report the bake's rays per second as a fraction of what
/// Embree alone reaches on this machine, measured in the same run.
///
/// Implemented in baker/src/scene/embree_ceiling.cpp, which includes Embree
/// directly (the one other file besides ray_tracer.cpp that does, on purpose:
/// it must not go through the wrapper it is the ceiling of). A private
/// header of haze::scene: only bench/ uses it, so a runtime that links the
/// library never sees it among the public headers.

#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "haze/format/math.h"
#include "haze/scene/ray_tracer.h"
#include "haze/scene/scene.h"

namespace haze::scene {

enum class CeilingQuery {
    Occluded,  ///< rtcOccluded16 (what an OOF bake traces)
    Intersect, ///< rtcIntersect16 (what an SRF bake traces: it needs the hit)
};

struct CeilingResult {
    std::int64_t rays = 0;       ///< rays traced in all (rays.size() × repeats)
    std::int64_t hits = 0;       ///< of those, occluded / hit
    double seconds = 0;          ///< time in the tracing loops (the slowest thread's sum)
    double raysPerSecond = 0;
};

/// Builds an Embree scene of the world-space triangles with the flags the
/// RayTracer uses (robust traversal, high build quality), then traces
/// `batchCount` batches of rays `repeats` times in packets of 16 (incoherent
/// context flag, as the bake) on `threads` workers (haze::parallelFor),
/// slice t taking batches t, t + threads, ... `makeBatch(b, rays)` fills batch b (called
/// again for every repeat, outside the timed part), so the rays are in cache
/// as they are in the bake, which builds each sample's rays just before
/// tracing them; only the tracing loops are timed (per slice, the slowest
/// slice's sum is `seconds`). The build is not timed. Throws haze::Error for
/// Embree failures or threads < 1.
CeilingResult bareEmbreeThroughput(std::span<const Vec3> positions, std::span<const Triangle> triangles,
                                   std::size_t batchCount,
                                   const std::function<void(std::size_t batch, std::vector<Ray>& rays)>& makeBatch,
                                   int threads, CeilingQuery query, int repeats = 1);

} // namespace haze::scene
