#include "estimator_plan.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "haze/format/error.h"

namespace haze::bake {
namespace {

constexpr int kPilotRays = 1024, kMaxAutoRays = 1 << 16;
// The settings aim at this fraction of the target, for the scatter of the
// pilot's own estimate (a subset of the samples) and of the model that
// extrapolates it.
constexpr double kSafety = 0.5;
// Work per unit, relative to one cone occlusion ray of the Monte Carlo OOF
// on a mesh of a few triangles (examples/table, one thread, perf profiles of
// each estimator): the automatic choice's cost model.
constexpr double kMisRayWork =
    3.0; // an SRF's MIS ray: intersect, hit shading, and its share of the surface rays
constexpr double kNodeWork = 2.5;     // a quadrature node: Arvo's map, one exp, the SH basis
constexpr double kFaceWork = 25;      // an exact face projection (Wang–Ramamoorthi, all bands)
constexpr double kCellWork = 4;       // a direction cell visited, with its arc tests
constexpr double kEdgeWork = 0.5;     // an edge classified for the silhouette
constexpr double kExactCellWork = 30; // an exact leaf: its grid, its two side integrals

/// Tracing cost grows with the BVH's depth.
double rayWork(std::size_t triangles) {
    return 1 + std::log2(1.0 + double(triangles)) / 8;
}

/// Pilot samples: every stride-th, at least 16 per shell, at most every 16th
/// sample (64 per shell at the paper's layout).
int pilotStride(const ShellLayout& layout) {
    const int perShell = layout.nTheta * layout.nPhi;
    return std::clamp(perShell / 16, 1, 16);
}

void pilot(Field& field, const ProjectionTarget& target, const ProjectionPlan& plan, double sigmaT,
           int threads, const std::atomic<bool>* cancel, const std::string& where, int stride,
           ProjectionStatistics& statistics) {
    if (!projectField(field, target, plan, sigmaT, threads, {}, cancel, statistics, stride))
        throw Error(where + ": bake cancelled");
}

double projectedSamples(const ProjectionStatistics& s) {
    double n = 0;
    for (int count : s.shellSamples)
        n += count;
    return std::max(n, 1.0);
}

/// Monte Carlo: rays as given, or enough for the target by a pilot at
/// kPilotRays. Randomised QMC error falls at least like N^−0.75 for these
/// discontinuous integrands: that rate is assumed for an SRF (MIS: measured
/// 0.84–1.07 on examples/table, so it errs towards more rays) and N^−0.7 for
/// an OOF, whose cone-only estimator measured 0.75–0.78 (at 0.75 the pilot's
/// own scatter left Table at 8 × 16 × 16 at 1.05e-3 for a 1e-3 target).
PlannedProjection monteCarlo(Field& field, const ProjectionTarget& target, const BakeParameters& p,
                             double sigmaT, int threads, const std::atomic<bool>* cancel,
                             const std::string& where) {
    const bool srf = field.kind == FieldKind::SourceRadiance;
    PlannedProjection out;
    out.plan.method = ProjectionPlan::Method::MonteCarlo;
    out.plan.oofEstimator = OofEstimator::ConeOcclusion;
    out.plan.seed = std::uint32_t(p.seed);
    out.estimator = srf ? "monte-carlo-mis" : "monte-carlo-cone";
    out.directionSet = "spherical-fibonacci-bounding-cone";
    if (p.raysPerSample > 0) {
        out.plan.raysPerSample = effectiveRays(p.raysPerSample);
        out.predictedNoise = std::numeric_limits<double>::quiet_NaN(); // not piloted
    } else {
        ProjectionPlan pilotPlan = out.plan;
        pilotPlan.raysPerSample = kPilotRays;
        ProjectionStatistics statistics;
        pilot(field, target, pilotPlan, sigmaT, threads, cancel, where, pilotStride(field.layout),
              statistics);
        const double rate = srf ? 0.75 : 0.7;
        const double ratio = statistics.relativeNoise / p.noiseTarget;
        double rays = kPilotRays * (ratio > 1 ? std::pow(ratio, 1 / rate) : 1.0);
        rays = std::clamp(std::ceil(rays / 256) * 256, double(kPilotRays), double(kMaxAutoRays));
        out.plan.raysPerSample = int(rays);
        out.predictedNoise = statistics.relativeNoise * std::pow(kPilotRays / rays, rate);
    }
    out.predictedWork = double(field.layout.sampleCount()) * out.plan.raysPerSample *
                        rayWork(target.triangles.size()) * (srf ? kMisRayWork : 1.0);
    return out;
}

/// Quadrature SRF: per-shell tolerances from a first pilot's RMS DC term,
/// then a pilot at those tolerances for the noise and the work.
PlannedProjection quadratureSrf(Field& field, const ProjectionTarget& target, const BakeParameters& p,
                                double sigmaT, int threads, const std::atomic<bool>* cancel,
                                const std::string& where) {
    const ShellLayout& layout = field.layout;
    const int stride = pilotStride(layout);
    PlannedProjection out;
    out.plan.method = ProjectionPlan::Method::Quadrature;
    out.estimator = "quadrature";
    out.plan.seed = std::uint32_t(p.seed);
    out.directionSet = "spherical-triangles-gauss-legendre";
    ProjectionPlan first = out.plan;
    first.shellTolerance.assign(std::size_t(layout.nShells), std::numeric_limits<double>::infinity());
    ProjectionStatistics dc;
    pilot(field, target, first, sigmaT, threads, cancel, where, stride, dc);
    // A sample whose error norm is at most τ keeps its shell's noise at most
    // τ / (√3 · RMS DC) (three channels): τ from the target per shell.
    double largestDc = 0;
    for (double d : dc.shellRmsDc)
        largestDc = std::max(largestDc, d);
    out.plan.shellTolerance.resize(std::size_t(layout.nShells));
    for (int i = 0; i < layout.nShells; ++i) {
        const double rms =
            dc.shellRmsDc[std::size_t(i)] > 0 ? dc.shellRmsDc[std::size_t(i)] : 1e-3 * largestDc;
        out.plan.shellTolerance[std::size_t(i)] = kSafety * p.noiseTarget * std::sqrt(3.0) * rms;
    }
    ProjectionStatistics statistics;
    pilot(field, target, out.plan, sigmaT, threads, cancel, where, stride, statistics);
    out.predictedNoise = statistics.relativeNoise;
    out.predictedWork =
        double(layout.sampleCount()) / projectedSamples(statistics) *
        (double(statistics.quadratureNodes) * kNodeWork + double(statistics.facesProjected) * kFaceWork +
         double(statistics.raysTraced) * rayWork(target.triangles.size()));
    return out;
}

/// Silhouette-cell OOF: a pilot at one leaf size, the leaf size per shell
/// from it (the random leaves' error falls like their area, h²), checked
/// and corrected by pilots at the chosen sizes.
PlannedProjection silhouetteCells(Field& field, const ProjectionTarget& target, const BakeParameters& p,
                                  int threads, const std::atomic<bool>* cancel, const std::string& where) {
    constexpr double kFirstLeaf = 0.05, kSmallestLeaf = 1e-4, kLargestLeaf = 0.5;
    const ShellLayout& layout = field.layout;
    const int stride = pilotStride(layout);
    PlannedProjection out;
    out.plan.method = ProjectionPlan::Method::Quadrature;
    out.estimator = "silhouette-cells";
    out.plan.seed = std::uint32_t(p.seed);
    out.directionSet = "silhouette-cells-bounding-cone";
    out.plan.shellLeafSize.assign(std::size_t(layout.nShells), kFirstLeaf);
    ProjectionStatistics statistics;
    pilot(field, target, out.plan, 0.0, threads, cancel, where, stride, statistics);
    for (int round = 0; round < 3; ++round) {
        bool changed = false;
        for (int i = 0; i < layout.nShells; ++i) {
            const double noise = statistics.shellNoise[std::size_t(i)];
            // After the first correction, shells between a fifth and 0.8 of
            // the target stay (closer would cost pilots for little).
            if (round > 0 && noise <= 0.8 * p.noiseTarget && noise >= 0.2 * p.noiseTarget)
                continue;
            double& leaf = out.plan.shellLeafSize[std::size_t(i)];
            const double next = noise > 0 ? std::clamp(leaf * std::sqrt(kSafety * p.noiseTarget / noise),
                                                       kSmallestLeaf, kLargestLeaf)
                                          : kLargestLeaf;
            if (next != leaf)
                leaf = next, changed = true;
        }
        if (!changed)
            break;
        pilot(field, target, out.plan, 0.0, threads, cancel, where, stride, statistics);
    }
    out.predictedNoise = statistics.relativeNoise;
    out.predictedWork =
        double(layout.sampleCount()) / projectedSamples(statistics) *
        (double(statistics.raysTraced) * rayWork(target.triangles.size()) +
         double(statistics.cellsVisited) * kCellWork + double(statistics.edgesClassified) * kEdgeWork +
         double(statistics.exactCells) * kExactCellWork);
    return out;
}

std::string describe(const PlannedProjection& c) {
    char text[256];
    const bool monteCarlo = c.plan.method == ProjectionPlan::Method::MonteCarlo;
    if (std::isnan(c.predictedNoise))
        std::snprintf(text, sizeof text, "%s %d rays, work %.3g", c.estimator.c_str(), c.plan.raysPerSample,
                      c.predictedWork);
    else if (monteCarlo)
        std::snprintf(text, sizeof text, "%s %d rays, predicted noise %.3g, work %.3g", c.estimator.c_str(),
                      c.plan.raysPerSample, c.predictedNoise, c.predictedWork);
    else
        std::snprintf(text, sizeof text, "%s, predicted noise %.3g, work %.3g", c.estimator.c_str(),
                      c.predictedNoise, c.predictedWork);
    return text;
}

} // namespace

int effectiveRays(int raysPerSample) {
    const int rays = raysPerSample > 0 ? raysPerSample : kDefaultRaysPerSample;
    return (rays + 3) / 4 * 4; // two replicates of two strategies (projection.cpp)
}

PlannedProjection planProjection(Field& field, const ProjectionTarget& target, const BakeParameters& p,
                                 double sigmaT, int threads, const std::atomic<bool>* cancel,
                                 const std::string& where) {
    const bool srf = field.kind == FieldKind::SourceRadiance;
    auto quadrature = [&] {
        return srf ? quadratureSrf(field, target, p, sigmaT, threads, cancel, where)
                   : silhouetteCells(field, target, p, threads, cancel, where);
    };
    if (p.estimator == Estimator::MonteCarlo ||
        (p.estimator == Estimator::Automatic && p.raysPerSample > 0)) {
        PlannedProjection only = monteCarlo(field, target, p, sigmaT, threads, cancel, where);
        only.summary = describe(only);
        return only;
    }
    if (p.estimator == Estimator::Quadrature) {
        PlannedProjection only = quadrature();
        only.summary = describe(only);
        return only;
    }
    PlannedProjection b = monteCarlo(field, target, p, sigmaT, threads, cancel, where);
    // The quadrature estimator's work is at least its per-sample loop over
    // the faces (SRF) or edges (OOF): no pilot when that alone exceeds Monte
    // Carlo's (a large mesh).
    std::size_t emitting = 0;
    for (const Vec3& e : target.triangleEmission)
        emitting += e == Vec3{} ? 0 : 1;
    const double leastWork =
        double(field.layout.sampleCount()) *
        (srf ? double(emitting) * 0.5 * kFaceWork : 1.5 * double(target.triangles.size()) * kEdgeWork);
    if (b.predictedNoise <= p.noiseTarget && leastWork > b.predictedWork) {
        char text[96];
        std::snprintf(text, sizeof text, " (chosen; quadrature not piloted: its %s loop alone is work %.3g)",
                      srf ? "face" : "edge", leastWork);
        b.summary = describe(b) + text;
        return b;
    }
    PlannedProjection a = quadrature();
    const bool aMeets = a.predictedNoise <= p.noiseTarget, bMeets = b.predictedNoise <= p.noiseTarget;
    const bool chooseA = aMeets != bMeets ? aMeets
                                          : (aMeets ? a.predictedWork <= b.predictedWork
                                                    : a.predictedNoise <= b.predictedNoise);
    PlannedProjection& chosen = chooseA ? a : b;
    const PlannedProjection& other = chooseA ? b : a;
    chosen.summary = describe(chosen) + " (chosen; " + describe(other) + ")";
    return chosen;
}

} // namespace haze::bake
