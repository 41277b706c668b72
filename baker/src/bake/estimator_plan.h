#pragma once
// The automatic estimator (BakeParameters::estimator, bake.h): pilot bakes
// of a subset of the samples measure each applicable estimator's noise per
// shell and its work; the settings are raised until the predicted noise
// meets the target in every shell, and the estimator predicted to meet it
// at the least work is chosen. Work is counted (rays, quadrature nodes,
// cells, edges, weighted by their measured relative cost), not timed, so
// the choice and hence the asset's bytes are the same on every machine.

#include <atomic>
#include <string>

#include "haze/bake/bake.h"
#include "projection.h"

namespace haze::bake {

/// The plan of one asset and what it was chosen from.
struct PlannedProjection {
    ProjectionPlan plan;
    /// "quadrature" (SRF), "silhouette-cells" (OOF), "monte-carlo-mis",
    /// "monte-carlo-cone": what the asset records as its estimator.
    std::string estimator;
    /// The direction set it uses (haze:bake_parameters "direction_set").
    std::string directionSet;
    double predictedNoise = 0; ///< in the worst shell, from the pilot
    double predictedWork = 0;  ///< in cost units (one cone occlusion ray = 1)
    /// One line for the log: the candidates with their predicted noise and work.
    std::string summary;
};

/// Chooses the estimator of `field` (allocated, kind and layout set; its
/// coefficients are overwritten by the pilots) by `parameters` (estimator,
/// raysPerSample, noiseTarget). Throws haze::Error when cancelled (naming
/// `where`).
PlannedProjection planProjection(Field& field, const ProjectionTarget& target,
                                 const BakeParameters& parameters, double sigmaT, int threads,
                                 const std::atomic<bool>* cancel, const std::string& where);

/// The rays per sample a fixed ray count means (two replicates of two
/// strategies: a multiple of 4).
int effectiveRays(int raysPerSample);

} // namespace haze::bake
