#pragma once
// The per-sample SH projection of the bake (format/SPEC.md §4, docs/method.md
// §6): what a sample point sees of one object, projected onto SH by deterministic quasi-Monte
// Carlo. An SRF combines two strategies by multiple importance sampling
// (Veach 1997, balance heuristic): directions stratified over the bounding
// cone of the object (exact outside it), and points stratified over its
// emitting surface. The cone strategy is best where the object fills the
// view, the surface strategy where it is small, thin or seen edge-on. An
// OOF by default uses the cone directions alone, traced for occlusion only
// (OofEstimator): per ray several times cheaper, and faster to the default
// noise target on the example scene despite its higher noise per ray.

#include <atomic>
#include <cstdint>
#include <functional>
#include <vector>

#include "haze/format/field.h"
#include "haze/scene/ray_tracer.h"
#include "haze/scene/scene.h"

namespace haze::bake {

/// The object as the projection sees it: world-space triangles in a ray
/// tracer, per-triangle emission and sidedness, and its bounding sphere.
struct ProjectionTarget {
    const scene::RayTracer* tracer = nullptr;
    std::vector<Vec3> positions;          ///< world space, as given to the tracer
    std::vector<scene::Triangle> triangles;
    std::vector<Vec3> triangleEmission;   ///< per triangle, linear RGB; 0 if not emissive
    std::vector<std::uint8_t> triangleDoubleSided;
    Vec3 centre;
    double radius = 0;
};

/// Sums over a whole asset, reduced in sample order (deterministic).
struct ProjectionStatistics {
    std::int64_t raysTraced = 0;
    /// √(Σ‖Δ‖² / Σ DC²) over every sample and channel, Δ the half-difference
    /// of the even- and odd-ray estimates: the RMS projection noise relative
    /// to the RMS DC term (an upper estimate for the stratified set).
    double relativeNoise = 0;
};

/// How an OOF is estimated; an SRF always uses both strategies with MIS.
/// Cone-only is the default: it reaches the default noise target (1e-3)
/// sooner on the example scene, MIS wins at targets near 1e-4 and below
/// (the measurements: bench/results/notes.md).
enum class OofEstimator {
    /// Cone directions only, traced with occluded(): (solid angle / N) · y(ω)
    /// summed over the occluded ones. No hit distance or normal is needed,
    /// so the per-ray path is a bare packet trace plus the basis. The default.
    ConeOcclusion,
    /// Cone directions (intersect()) and surface points (occluded())
    /// combined by the balance heuristic, as for an SRF.
    Mis,
};

/// Fills field.coefficients (already allocated for field.layout) with the SH
/// projection of S (SRF, paper eq. (2)) or O (OOF, paper eq. (3)) at every
/// sample, using `threads` workers (haze::parallelFor; 0: the CPUs this
/// process may use). `onProgress(samplesDone)` runs on the calling thread,
/// between its rows, at most every ~50 ms; the bake stops early (returns
/// false) when `cancel` is set. With sampleStride > 1 only every sampleStride-th sample
/// (by sample index) is projected: a pilot run for choosing the ray count.
/// Deterministic: the result does not depend on `threads`.
bool projectField(Field& field, const ProjectionTarget& target, int raysPerSample, double sigmaT, int threads,
                  const std::function<void(std::int64_t)>& onProgress, const std::atomic<bool>* cancel,
                  ProjectionStatistics& statistics, int sampleStride = 1,
                  OofEstimator oofEstimator = OofEstimator::ConeOcclusion);

} // namespace haze::bake
