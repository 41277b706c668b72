#pragma once
// The per-sample SH projection of the bake (format/SPEC.md §4, docs/method.md
// §6): what a sample point sees of one object, projected onto SH (paper eqs.
// (2), (3)). Three estimators share one parallelFor and one definition of the
// recorded error (ProjectionStatistics::relativeNoise, format/SPEC.md
// haze:projection_noise):
//
// - Monte Carlo (randomised quasi-Monte Carlo, two replicates). An SRF
//   combines directions stratified over the bounding cone of the object
//   (exact outside it) with points stratified over its emitting surface by
//   multiple importance sampling (Veach 1997, balance heuristic); an OOF by
//   default traces the cone directions for occlusion only (OofEstimator).
// - Quadrature SRF (srf_quadrature.h): each emitting face's spherical
//   triangle, exact without attenuation (Wang & Ramamoorthi 2018) plus
//   Gauss quadrature of the attenuated remainder; rays only where a
//   non-convex light can hide part of itself.
// - Silhouette-cell OOF (silhouette_cells.h): direction cells the object's
//   silhouette does not cross are exact with one ray each, cells one
//   silhouette edge crosses with two; random rays only where edges meet.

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
    std::int64_t quadratureNodes = 0; ///< quadrature SRF: Gauss nodes evaluated (both orders)
    std::int64_t facesProjected = 0;  ///< quadrature SRF: exact face projections
    std::int64_t cellsVisited = 0;    ///< silhouette-cell OOF: cells visited
    std::int64_t edgesClassified = 0; ///< silhouette-cell OOF: edges tested for the silhouette
    std::int64_t exactCells = 0;      ///< silhouette-cell OOF: leaves crossed by one arc, integrated exactly
    /// The estimated RMS projection error relative to the RMS DC term, in
    /// the worst shell: max over shells of √(Σ‖e‖² / Σ DC²), sums over the
    /// shell's samples and channels, e the error estimate of the sample's
    /// stored coefficients (all of them): half the difference of two
    /// independent replicates (Monte Carlo, silhouette-cell leaves), the
    /// difference of the n- and (n+1)-point rules (quadrature), plus the
    /// rounding to float32 in every case (format/SPEC.md haze:projection_noise).
    double relativeNoise = 0;
    std::vector<double> shellNoise; ///< per shell: √(Σ‖e‖² / Σ DC²) (0 where its RMS DC is below 1e-9 of the largest shell's)
    std::vector<double> shellRmsDc; ///< per shell: RMS DC over its projected samples and channels
    std::vector<int> shellSamples;  ///< per shell: samples projected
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

/// How a field is estimated: the method and its settings (chosen by
/// planProjection, estimator_plan.h, or given by a test).
struct ProjectionPlan {
    enum class Method {
        MonteCarlo, ///< raysPerSample; an OOF by oofEstimator
        Quadrature, ///< SRF: quadrature (shellTolerance); OOF: silhouette cells (shellLeafSize)
    };
    Method method = Method::MonteCarlo;
    int raysPerSample = 4096;
    OofEstimator oofEstimator = OofEstimator::ConeOcclusion;
    /// Quadrature SRF, per shell: the order rises until each sample's error
    /// estimate (norm over channels and coefficients, radiance units) is at
    /// most this.
    std::vector<double> shellTolerance;
    /// Silhouette-cell OOF, per shell: the largest angular extent (radians)
    /// of a leaf cell the silhouette crosses, and its rays per replicate.
    std::vector<double> shellLeafSize;
    int raysPerLeaf = 2;
    /// Randomisation of the Monte Carlo rays and the silhouette cells' random
    /// leaves (BakeParameters::seed); the quadrature SRF has none.
    std::uint32_t seed = 0;
};

/// Fills field.coefficients (already allocated for field.layout) with the SH
/// projection of S (SRF, paper eq. (2)) or O (OOF, paper eq. (3)) at every
/// sample, by `plan`, using `threads` workers (haze::parallelFor; 0: the
/// CPUs this process may use). `onProgress(samplesDone)` runs on the calling
/// thread, between its rows, at most every ~50 ms; the bake stops early
/// (returns false) when `cancel` is set. With sampleStride > 1 only every
/// sampleStride-th sample (by sample index) is projected: a pilot run for
/// choosing the estimator and its settings. Deterministic: the result does
/// not depend on `threads`. Throws haze::Error for a plan that does not fit
/// the layout (per-shell settings of the wrong length).
bool projectField(Field& field, const ProjectionTarget& target, const ProjectionPlan& plan, double sigmaT, int threads,
                  const std::function<void(std::int64_t)>& onProgress, const std::atomic<bool>* cancel,
                  ProjectionStatistics& statistics, int sampleStride = 1);

/// Monte Carlo with raysPerSample rays (the plan of the original interface).
bool projectField(Field& field, const ProjectionTarget& target, int raysPerSample, double sigmaT, int threads,
                  const std::function<void(std::int64_t)>& onProgress, const std::atomic<bool>* cancel,
                  ProjectionStatistics& statistics, int sampleStride = 1,
                  OofEstimator oofEstimator = OofEstimator::ConeOcclusion);

} // namespace haze::bake
