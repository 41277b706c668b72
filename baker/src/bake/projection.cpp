#include "projection.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>

#include "direction_set.h"
#include "haze/format/error.h"
#include "haze/format/parallel.h"
#include "haze/format/sh.h"
#include "silhouette_cells.h"
#include "srf_quadrature.h"

namespace haze::bake {
namespace {

constexpr int kRayBatch = 256;

// Cap-local Fibonacci directions for one ray count, without the per-sample
// azimuth offset: u_n in (0,1) (the cos θ stratum) and the unit azimuth.
// The float copies feed the cone-only occlusion estimator, which builds its
// directions in float, as they are traced.
struct LocalDirections {
    std::vector<double> stratum, cosPhi, sinPhi;
    std::vector<float> stratumF, cosPhiF, sinPhiF;
    explicit LocalDirections(int count)
        : stratum(count), cosPhi(count), sinPhi(count), stratumF(count), cosPhiF(count), sinPhiF(count) {
        constexpr double kGoldenFraction = 0.6180339887498948482;
        for (int n = 0; n < count; ++n) {
            stratum[n] = (n + 0.5) / count;
            double turns = n * kGoldenFraction;
            turns -= std::floor(turns);
            cosPhi[n] = std::cos(2 * M_PI * turns);
            sinPhi[n] = std::sin(2 * M_PI * turns);
            stratumF[n] = float(stratum[n]), cosPhiF[n] = float(cosPhi[n]), sinPhiF[n] = float(sinPhi[n]);
        }
    }
};

/// The surface the second strategy samples: every triangle (OOF) or the
/// emitting ones (SRF), with an area CDF.
struct SurfaceSampler {
    std::vector<std::uint32_t> triangle; // primitive ids
    std::vector<double> cdf;             // cumulative area / total, size + 1
    std::vector<double> inverseSpan;     // 1 / (cdf[t+1] − cdf[t]), 0 for an empty span
    std::vector<Vec3> v0, e1, e2, normal; // normal: unit, counter-clockwise
    double area = 0;

    SurfaceSampler(const ProjectionTarget& target, bool emittingOnly) {
        for (std::size_t t = 0; t < target.triangles.size(); ++t) {
            if (emittingOnly && target.triangleEmission[t] == Vec3{}) continue;
            const auto& tri = target.triangles[t];
            const Vec3 a = target.positions[tri[0]], b = target.positions[tri[1]], c = target.positions[tri[2]];
            const Vec3 n = cross(b - a, c - a);
            const double triArea = 0.5 * length(n);
            if (!(triArea > 0)) continue;
            triangle.push_back(std::uint32_t(t));
            v0.push_back(a);
            e1.push_back(b - a);
            e2.push_back(c - a);
            normal.push_back(n / (2 * triArea));
            cdf.push_back(area);
            area += triArea;
        }
        for (double& c : cdf) c /= area;
        cdf.push_back(1.0);
        inverseSpan.resize(triangle.size());
        for (std::size_t t = 0; t < triangle.size(); ++t) {
            const double span = cdf[t + 1] - cdf[t];
            inverseSpan[t] = span > 0 ? 1 / span : 0;
        }
    }
    bool empty() const { return triangle.empty(); }

    /// Point of the stratified unit square (u, v) on the surface: u picks the
    /// triangle by area and, rescaled, places the point in it with v.
    /// `cursor` (the previous point's triangle, kNoCursor to start) makes a
    /// run of slowly increasing u cost O(1) per point: a few steps forward
    /// from it, else the binary search. The triangle is the last t with
    /// cdf[t] <= u either way, so the point is the same.
    static constexpr std::size_t kNoCursor = ~std::size_t(0);
    std::size_t locate(double u, double v, Vec3& point, std::size_t& cursor) const {
        constexpr int kMaxSteps = 8;
        const std::size_t last = triangle.size() - 1;
        std::size_t t = cursor;
        bool found = false;
        if (t != kNoCursor && cdf[t] <= u) {
            for (int step = 0; step < kMaxSteps && !found; ++step) {
                if (t < last && cdf[t + 1] <= u) ++t;
                else found = true;
            }
        }
        if (!found)
            t = std::min<std::size_t>(std::upper_bound(cdf.begin(), cdf.end() - 1, u) - cdf.begin() - 1, last);
        cursor = t;
        const double w = inverseSpan[t] > 0 ? std::clamp((u - cdf[t]) * inverseSpan[t], 0.0, 1.0) : 0.5;
        const double s = std::sqrt(w);
        point = v0[t] + e1[t] * (s * (1 - v)) + e2[t] * (s * v);
        return t;
    }
};

/// Per triangle of the target, what a hit needs: the unit normal (the MIS
/// weight's cosine), computed once instead of a normalize(cross()) per hit.
struct TriangleNormals {
    std::vector<Vec3> unit;
    explicit TriangleNormals(const ProjectionTarget& target) : unit(target.triangles.size()) {
        for (std::size_t t = 0; t < target.triangles.size(); ++t) {
            const auto& tri = target.triangles[t];
            const Vec3& a = target.positions[tri[0]];
            unit[t] = normalize(cross(target.positions[tri[1]] - a, target.positions[tri[2]] - a));
        }
    }
};

/// One thread's estimator: projects one sample into `out` (float, as
/// stored), with the squared norm of its error estimate and its squared DC
/// terms (summed over channels).
class SampleProjector {
public:
    virtual ~SampleProjector() = default;
    virtual void projectSample(int i, int j, int k, float* out, double& errorSquared, double& dcSquared) = 0;
    virtual void addCounters(ProjectionStatistics&) const {}
};

/// The seed of one sample's randomisation (Monte Carlo replicates,
/// silhouette-cell leaves) for the bake's `seed` (BakeParameters::seed): seed
/// 0 gives the sequence of bakes before the parameter existed.
std::uint32_t sampleSeed(std::uint32_t sampleId, std::uint32_t seed) {
    const std::uint32_t base = hash32(sampleId * 2654435761u + 0x9e3779b9u);
    return seed == 0 ? base : hash32(base ^ hash32(seed * 0x85ebca6bu + 0x6a09e667u));
}

/// Rounds a sample's double coefficients to float32 as stored; returns the
/// squared rounding error, which is part of the stored values' error.
double storeRounded(const double* values, int count, float* out) {
    double squared = 0;
    for (int c = 0; c < count; ++c) {
        out[c] = static_cast<float>(values[c]);
        const double rounding = values[c] - double(out[c]);
        squared += rounding * rounding;
    }
    return squared;
}

struct Worker final : SampleProjector {
    Worker(const Field& f, const ProjectionTarget& t, const SurfaceSampler& s, const TriangleNormals& n,
           const LocalDirections& l, int r, double sigma, bool isSrf, bool cone, int o, int cc, int ch,
           std::uint32_t bakeSeed)
        : field(f), target(t), surface(s), normals(n), local(l), rays(r), sigmaT(sigma), srf(isSrf), coneOnly(cone),
          order(o), coefficientCount(cc), channels(ch), seed(bakeSeed) {}
    const Field& field;
    const ProjectionTarget& target;
    const SurfaceSampler& surface;
    const TriangleNormals& normals;
    const LocalDirections& local;
    int rays;
    double sigmaT;
    bool srf;
    bool coneOnly; // OofEstimator::ConeOcclusion for an OOF
    int order, coefficientCount, channels;
    std::uint32_t seed; // BakeParameters::seed

    std::vector<scene::Ray> rayBatch = std::vector<scene::Ray>(kRayBatch);
    std::vector<Vec3> directions = std::vector<Vec3>(kRayBatch);
    std::vector<double> distances = std::vector<double>(kRayBatch);
    std::vector<std::uint32_t> sampled = std::vector<std::uint32_t>(kRayBatch);
    std::vector<scene::Hit> hits = std::vector<scene::Hit>(kRayBatch);
    std::vector<std::uint8_t> occluded = std::vector<std::uint8_t>(kRayBatch);

    // The rays of one batch that carry something, as structure of arrays:
    // unit direction and value x MIS weight per channel. Projected together
    // (accumulateBatch) so that the basis evaluation and the sums vectorise.
    std::vector<float> contributionX = std::vector<float>(kRayBatch), contributionY = contributionX,
                       contributionZ = contributionX;
    std::vector<float> contributionWeight = std::vector<float>(3 * kRayBatch);
    std::vector<float> basis = std::vector<float>(std::size_t(sh::kMaxOrder * sh::kMaxOrder) * kRayBatch);
    int contributions = 0;
    // Cone-only occlusion: one batch of directions in the tracer's SoA layout.
    std::vector<float> directionX = std::vector<float>(kRayBatch), directionY = directionX, directionZ = directionX;

    static void setRay(scene::Ray& ray, const Vec3& origin, const Vec3& d, float tFar) {
        ray.origin[0] = float(origin.x), ray.origin[1] = float(origin.y), ray.origin[2] = float(origin.z);
        ray.direction[0] = float(d.x), ray.direction[1] = float(d.y), ray.direction[2] = float(d.z);
        ray.tNear = 0;
        ray.tFar = tFar;
    }

    /// The radiance (SRF, per channel) or occlusion (OOF: 1) carried along a
    /// direction that first meets the surface on primitive `t` at distance
    /// `d`, from its front side or not. False when it carries nothing.
    bool value(std::uint32_t t, double d, bool frontFacing, double out[3]) const {
        if (!srf) {
            out[0] = 1;
            return true;
        }
        const Vec3& emission = target.triangleEmission[t];
        if (emission == Vec3{}) return false; // a non-emitting part of the light occludes it
        if (!frontFacing && !target.triangleDoubleSided[t]) return false;
        const double attenuation = std::exp(-sigmaT * d);
        out[0] = emission.x * attenuation;
        out[1] = emission.y * attenuation;
        out[2] = emission.z * attenuation;
        return true;
    }

    void addContribution(const Vec3& d, const double v[3], double weight) {
        const int b = contributions++;
        contributionX[b] = float(d.x), contributionY[b] = float(d.y), contributionZ[b] = float(d.z);
        for (int ch = 0; ch < channels; ++ch) contributionWeight[ch * kRayBatch + b] = float(v[ch] * weight);
    }

    /// half[ch*N + n] += sum_b weight_ch[b] * y_n(w_b) over the batch's
    /// contributions: the basis for all of them at once in float (SoA), each
    /// sum over the batch in kLanes float partial sums (independent, so the
    /// compiler vectorises without reassociating), added to the double
    /// accumulator once per batch. Float rounding over <= 256 rays stays
    /// ~1e-6 relative, far below the projection noise.
    void accumulateBatch(double* half) {
        constexpr int kLanes = 8;
        if (contributions == 0) return;
        const int padded = (contributions + kLanes - 1) / kLanes * kLanes;
        for (int b = contributions; b < padded; ++b) { // zero weight on a valid unit vector
            contributionX[b] = 0, contributionY[b] = 0, contributionZ[b] = 1;
            for (int ch = 0; ch < channels; ++ch) contributionWeight[ch * kRayBatch + b] = 0;
        }
        contributions = 0;
        sh::evaluateBasisBatch(order, std::size_t(padded), contributionX.data(), contributionY.data(),
                               contributionZ.data(), basis.data(), kRayBatch);
        for (int ch = 0; ch < channels; ++ch) {
            const float* weight = contributionWeight.data() + ch * kRayBatch;
            double* acc = half + ch * coefficientCount;
            for (int n = 0; n < coefficientCount; ++n) {
                const float* y = basis.data() + std::size_t(n) * kRayBatch;
                float lane[kLanes] = {};
                for (int b = 0; b < padded; b += kLanes)
                    for (int l = 0; l < kLanes; ++l) lane[l] += weight[b + l] * y[b + l];
                double sum = 0;
                for (int l = 0; l < kLanes; ++l) sum += lane[l];
                acc[n] += sum;
            }
        }
    }

    /// Cone-only OOF estimator, one replicate: acc[n] += Σ_occluded
    /// (Ω / 2M) · y_n(ω) over the M cone directions, Ω the cone's solid angle
    /// (the even + odd replicates together make the estimate). Directions
    /// in float SoA straight into the tracer's packets; the occluded ones
    /// compacted, their basis evaluated as a batch and summed in float
    /// lanes, folded into the double accumulator once per batch.
    void accumulateConeOcclusion(const Vec3& point, const Cone& cone, const Frame& frame, double cosOffset,
                                 double sinOffset, double shiftStratum, double* acc) {
        constexpr int kLanes = 8;
        const int coneRays = int(local.stratum.size());
        const double weight = cone.solidAngle() / (2.0 * coneRays);
        const float span = float(1 - cone.cosHalfAngle), shift = float(shiftStratum / coneRays);
        const float co = float(cosOffset), so = float(sinOffset);
        const float tx = float(frame.tangent.x), ty = float(frame.tangent.y), tz = float(frame.tangent.z);
        const float bx = float(frame.bitangent.x), by = float(frame.bitangent.y), bz = float(frame.bitangent.z);
        const float ax = float(frame.axis.x), ay = float(frame.axis.y), az = float(frame.axis.z);
        const float origin[3] = {float(point.x), float(point.y), float(point.z)};
        for (int first = 0; first < coneRays; first += kRayBatch) {
            const int count = std::min(kRayBatch, coneRays - first);
            const float* __restrict stratum = local.stratumF.data() + first;
            const float* __restrict cp = local.cosPhiF.data() + first;
            const float* __restrict sp = local.sinPhiF.data() + first;
            float* __restrict dx = directionX.data();
            float* __restrict dy = directionY.data();
            float* __restrict dz = directionZ.data();
            for (int b = 0; b < count; ++b) {
                const float shifted = stratum[b] + shift;
                const float u = shifted >= 1 ? shifted - 1 : shifted;
                // 1 − cos θ directly, so that sin θ keeps its precision in
                // narrow cones: sin²θ = (1 − cos θ)(1 + cos θ) ≥ 0, as
                // 0 ≤ 1 − cos θ < span ≤ 2.
                const float oneMinusZ = span * u, z = 1 - oneMinusZ;
                const float sinTheta = std::sqrt(oneMinusZ * (2 - oneMinusZ));
                const float x = sinTheta * (cp[b] * co - sp[b] * so), y = sinTheta * (sp[b] * co + cp[b] * so);
                dx[b] = tx * x + bx * y + ax * z;
                dy[b] = ty * x + by * y + ay * z;
                dz[b] = tz * x + bz * y + az * z;
            }
            target.tracer->occluded(origin, std::size_t(count), directionX.data(), directionY.data(),
                                    directionZ.data(), 1e30f, occluded.data());
            int hits = 0;
            {
                float* __restrict cx = contributionX.data();
                float* __restrict cy = contributionY.data();
                float* __restrict cz = contributionZ.data();
                const std::uint8_t* __restrict mask = occluded.data();
                for (int b = 0; b < count; ++b) { // branchless compaction
                    cx[hits] = dx[b], cy[hits] = dy[b], cz[hits] = dz[b];
                    hits += mask[b];
                }
            }
            if (hits == 0) continue;
            sh::evaluateBasisBatch(order, std::size_t(hits), contributionX.data(), contributionY.data(),
                                   contributionZ.data(), basis.data(), kRayBatch);
            const int full = hits / kLanes * kLanes;
            for (int n = 0; n < coefficientCount; ++n) {
                const float* y = basis.data() + std::size_t(n) * kRayBatch;
                float lane[kLanes] = {};
                for (int b = 0; b < full; b += kLanes)
                    for (int l = 0; l < kLanes; ++l) lane[l] += y[b + l];
                double sum = 0;
                for (int l = 0; l < kLanes; ++l) sum += lane[l];
                for (int b = full; b < hits; ++b) sum += y[b];
                acc[n] += weight * sum;
            }
        }
    }

    /// The MIS weight of a ray of either strategy (balance heuristic over
    /// all rays of both replicates; p_surface(ω) = d² / (|cos θ| · area)).
    struct MisWeight {
        int coneRays, surfaceRays;
        double conePdf, area;
        double operator()(double d, double cosine) const {
            const double surfacePdf = surfaceRays > 0 && cosine > 0 ? d * d / (cosine * area) : 0.0;
            return 1 / (2 * coneRays * conePdf + 2 * surfaceRays * surfacePdf);
        }
    };

    /// MIS, strategy 1 of one replicate: the cone directions, intersected.
    void accumulateConeMis(const Vec3& point, const Cone& cone, const Frame& frame, double cosOffset, double sinOffset,
                           double shiftStratum, const MisWeight& misWeight, double* bucket) {
        const int coneRays = int(local.stratum.size());
        for (int first = 0; first < coneRays; first += kRayBatch) {
            const int count = std::min(kRayBatch, coneRays - first);
            for (int b = 0; b < count; ++b) {
                const int n = first + b;
                double stratum = local.stratum[n] + shiftStratum / coneRays;
                if (stratum >= 1) stratum -= 1;
                const double z = 1 - (1 - cone.cosHalfAngle) * stratum;
                const double sinTheta = std::sqrt(std::max(0.0, 1 - z * z));
                const double c = local.cosPhi[n] * cosOffset - local.sinPhi[n] * sinOffset;
                const double s = local.sinPhi[n] * cosOffset + local.cosPhi[n] * sinOffset;
                // Unit by construction (orthonormal frame, z^2 + sin^2 = 1):
                // no normalize per ray.
                directions[b] = frame.toWorld(sinTheta * c, sinTheta * s, z);
                setRay(rayBatch[b], point, directions[b], 1e30f);
            }
            target.tracer->intersect(std::span<const scene::Ray>(rayBatch.data(), count),
                                     std::span<scene::Hit>(hits.data(), count));
            for (int b = 0; b < count; ++b) {
                const scene::Hit& hit = hits[b];
                if (!hit.hit()) continue;
                double v[3];
                if (!value(hit.primitiveId, hit.t, hit.frontFacing, v)) continue;
                const Vec3& d = directions[b];
                const double cosine = std::abs(dot(normals.unit[hit.primitiveId], d));
                addContribution(d, v, misWeight(hit.t, cosine));
            }
            accumulateBatch(bucket);
        }

    }

    /// MIS, strategy 2 of one replicate: points on the surface, a rank-1
    /// lattice in the unit square, traced for visibility.
    void accumulateSurfaceMis(const Vec3& point, int surfaceRays, double shiftU, double shiftV,
                              const MisWeight& misWeight, double* bucket) {
        std::size_t cursor = SurfaceSampler::kNoCursor;
        for (int first = 0; first < surfaceRays; first += kRayBatch) {
            const int count = std::min(kRayBatch, surfaceRays - first);
            int live = 0;
            for (int b = 0; b < count; ++b) {
                // A rank-1 lattice in the unit square (Fibonacci / Korobov).
                const int n = first + b;
                double u = (n + 0.5) / surfaceRays + shiftU;
                double v = n * 0.6180339887498948482 + shiftV;
                u -= std::floor(u);
                v -= std::floor(v);
                Vec3 x;
                const std::size_t t = surface.locate(u, v, x, cursor);
                // The offset in float, as the ray is traced: one float
                // square root and one division per ray (the divider is
                // what this loop waits on; double costs twice as much).
                const float ox = float(x.x - point.x), oy = float(x.y - point.y), oz = float(x.z - point.z);
                const float squared = ox * ox + oy * oy + oz * oz;
                if (!(squared > 1e-18f)) continue;
                const float inverse = 1.0f / std::sqrt(squared);
                const double d = double(squared * inverse);
                directions[live] = Vec3(ox * inverse, oy * inverse, oz * inverse);
                distances[live] = d;
                sampled[live] = std::uint32_t(t);
                // Visible when nothing lies between the sample and the point.
                setRay(rayBatch[live], point, directions[live], float(d * (1 - 1e-4)));
                ++live;
            }
            target.tracer->occluded(std::span<const scene::Ray>(rayBatch.data(), live),
                                    std::span<std::uint8_t>(occluded.data(), live));
            for (int b = 0; b < live; ++b) {
                if (occluded[b]) continue;
                const std::size_t t = sampled[b];
                const Vec3& d = directions[b];
                const double cosine = dot(surface.normal[t], d);
                double v[3];
                if (!value(surface.triangle[t], distances[b], cosine < 0, v)) continue;
                addContribution(d, v, misWeight(distances[b], std::abs(cosine)));
            }
            accumulateBatch(bucket);
        }
    }

    void projectSample(int i, int j, int k, float* out, double& deltaSquared, double& dcSquared) override {
        const ShellLayout& layout = field.layout;
        const Vec3 point = layout.samplePosition(i, j, k);
        // A margin on the radius keeps grazing triangles inside the cone
        // despite float rounding of ray origins and directions.
        const Cone cone = boundingCone(point, target.centre, target.radius * (1 + 1e-4) + 1e-6);
        const Frame frame(cone.axis);
        const std::uint32_t sampleId = static_cast<std::uint32_t>(layout.sampleIndex(i, j, k));

        // Two independently randomised replicates of each point set (a
        // random rotation about the cone axis and Cranley–Patterson shifts,
        // seeded by the sample index and the bake's seed): their mean is the
        // estimate, and half their difference is an honest estimate of its
        // error (randomised quasi-Monte Carlo, Owen 1997) at no extra cost.
        const int coneRays = int(local.stratum.size());        // per replicate
        const int surfaceRays = surface.empty() ? 0 : rays / 4; // per replicate
        const MisWeight misWeight{coneRays, surfaceRays, 1 / cone.solidAngle(), surface.area};
        std::array<double, 2 * 3 * sh::kMaxOrder * sh::kMaxOrder> sums{};
        const int stride = channels * coefficientCount;

        std::uint32_t state = sampleSeed(sampleId, seed);
        auto uniform = [&state] {
            state = hash32(state + 0x6d2b79f5u);
            return state * (1.0 / 4294967296.0);
        };
        for (int replicate = 0; replicate < 2; ++replicate) {
            double* bucket = sums.data() + replicate * stride;
            const double offset = 2 * M_PI * uniform();
            const double shiftStratum = uniform(), shiftU = uniform(), shiftV = uniform();
            const double cosOffset = std::cos(offset), sinOffset = std::sin(offset);
            if (coneOnly) {
                accumulateConeOcclusion(point, cone, frame, cosOffset, sinOffset, shiftStratum, bucket);
                continue;
            }

            accumulateConeMis(point, cone, frame, cosOffset, sinOffset, shiftStratum, misWeight, bucket);
            accumulateSurfaceMis(point, surfaceRays, shiftU, shiftV, misWeight, bucket);
        }

        const double* even = sums.data();
        const double* odd = sums.data() + stride;
        deltaSquared = 0;
        dcSquared = 0;
        for (int ch = 0; ch < channels; ++ch) {
            for (int n = 0; n < coefficientCount; ++n) {
                const int at = ch * coefficientCount + n;
                const double estimate = even[at] + odd[at];
                // OOF: visibility = 1 − occlusion; ∫ y_n over S² is √(4π) δ_n0,
                // so directions outside the cone are accounted exactly.
                const double result = srf ? estimate : (n == 0 ? sh::kSqrt4Pi : 0.0) - estimate;
                deltaSquared += storeRounded(&result, 1, out + at);
                const double delta = even[at] - odd[at];
                deltaSquared += delta * delta;
                if (n == 0) dcSquared += result * result;
            }
        }
    }
};

/// The quadrature SRF (srf_quadrature.h) at the plan's per-shell tolerance.
class QuadratureSrfProjector final : public SampleProjector {
public:
    QuadratureSrfProjector(const Field& field, const EmitterFaces& faces, const ProjectionTarget& target,
                           const ProjectionPlan& plan, double sigmaT)
        : mField(field), mPlan(plan), mQuadrature(faces, *target.tracer, field.shOrder, sigmaT) {}
    void projectSample(int i, int j, int k, float* out, double& errorSquared, double& dcSquared) override {
        const int n = mField.coefficientCount();
        std::array<double, 3 * sh::kMaxOrder * sh::kMaxOrder> values{}, error{};
        mQuadrature.project(mField.layout.samplePosition(i, j, k), mPlan.shellTolerance[std::size_t(i)], values.data(),
                            error.data(), mCounters);
        errorSquared = storeRounded(values.data(), 3 * n, out);
        dcSquared = 0;
        for (int c = 0; c < 3 * n; ++c) errorSquared += error[std::size_t(c)] * error[std::size_t(c)];
        for (int ch = 0; ch < 3; ++ch) dcSquared += values[std::size_t(ch * n)] * values[std::size_t(ch * n)];
    }
    void addCounters(ProjectionStatistics& s) const override {
        s.quadratureNodes += mCounters.nodes;
        s.raysTraced += mCounters.rays;
        s.facesProjected += mCounters.faces;
    }

private:
    const Field& mField;
    const ProjectionPlan& mPlan;
    SrfQuadrature mQuadrature;
    QuadratureCounters mCounters;
};

/// The silhouette-cell OOF (silhouette_cells.h) at the plan's per-shell leaf size.
class SilhouetteCellProjector final : public SampleProjector {
public:
    SilhouetteCellProjector(const Field& field, const SilhouetteMesh& mesh, const ProjectionTarget& target,
                            const ProjectionPlan& plan)
        : mField(field), mTarget(target), mPlan(plan), mCells(mesh, *target.tracer, field.shOrder) {}
    void projectSample(int i, int j, int k, float* out, double& errorSquared, double& dcSquared) override {
        const ShellLayout& layout = mField.layout;
        const int n = mField.coefficientCount();
        const Vec3 point = layout.samplePosition(i, j, k);
        // The Monte Carlo estimator's cone (same margin for rounding).
        const Cone cone = boundingCone(point, mTarget.centre, mTarget.radius * (1 + 1e-4) + 1e-6);
        const Frame frame(cone.axis);
        const std::uint32_t sampleId = static_cast<std::uint32_t>(layout.sampleIndex(i, j, k));
        std::array<double, sh::kMaxOrder * sh::kMaxOrder> mean{}, delta{};
        double systematicSquared = 0;
        mCells.project(point, cone, frame, mPlan.shellLeafSize[std::size_t(i)], mPlan.raysPerLeaf,
                       sampleSeed(sampleId, mPlan.seed), mean.data(), delta.data(), systematicSquared,
                       mCounters);
        errorSquared = storeRounded(mean.data(), n, out) + systematicSquared;
        for (int c = 0; c < n; ++c) errorSquared += delta[std::size_t(c)] * delta[std::size_t(c)];
        dcSquared = mean[0] * mean[0];
    }
    void addCounters(ProjectionStatistics& s) const override {
        s.raysTraced += mCounters.rays;
        s.cellsVisited += mCounters.cells;
        s.edgesClassified += mCounters.edges;
        s.exactCells += mCounters.exactCells;
    }

private:
    const Field& mField;
    const ProjectionTarget& mTarget;
    const ProjectionPlan& mPlan;
    SilhouetteCells mCells;
    CellCounters mCounters;
};

} // namespace

bool projectField(Field& field, const ProjectionTarget& target, const ProjectionPlan& plan, double sigmaT, int threads,
                  const std::function<void(std::int64_t)>& onProgress, const std::atomic<bool>* cancel,
                  ProjectionStatistics& statistics, int sampleStride) {
    const ShellLayout& layout = field.layout;
    const bool srf = field.kind == FieldKind::SourceRadiance;
    const bool quadrature = plan.method == ProjectionPlan::Method::Quadrature;
    const std::vector<double>& perShell = srf ? plan.shellTolerance : plan.shellLeafSize;
    if (quadrature && perShell.size() != std::size_t(layout.nShells))
        throw Error("projectField: the quadrature plan has " + std::to_string(perShell.size()) + " shell settings for " +
                    std::to_string(layout.nShells) + " shells");
    const int raysPerSample = plan.raysPerSample;
    const bool coneOnly = !srf && plan.oofEstimator == OofEstimator::ConeOcclusion;
    // What the estimator needs of the object, built once and shared (read-only).
    const bool monteCarlo = !quadrature;
    const SurfaceSampler surface = !monteCarlo || coneOnly ? SurfaceSampler(ProjectionTarget{}, false)
                                                           : SurfaceSampler(target, srf);
    const TriangleNormals normals(!monteCarlo || coneOnly ? ProjectionTarget{} : target);
    // Per replicate: a quarter of the rays over the cone and a quarter over
    // the surface (all of a half over the cone when there is no surface).
    const LocalDirections local(!monteCarlo ? 0 : (surface.empty() ? raysPerSample / 2 : raysPerSample / 4));
    std::unique_ptr<EmitterFaces> emitter;
    std::unique_ptr<SilhouetteMesh> silhouette;
    if (quadrature && srf) emitter = std::make_unique<EmitterFaces>(target);
    if (quadrature && !srf) silhouette = std::make_unique<SilhouetteMesh>(target.positions, target.triangles);
    auto makeProjector = [&]() -> std::unique_ptr<SampleProjector> {
        if (quadrature && srf) return std::make_unique<QuadratureSrfProjector>(field, *emitter, target, plan, sigmaT);
        if (quadrature) return std::make_unique<SilhouetteCellProjector>(field, *silhouette, target, plan);
        return std::make_unique<Worker>(field, target, surface, normals, local, raysPerSample, sigmaT, srf, coneOnly,
                                        field.shOrder, field.coefficientCount(), field.channelCount(), plan.seed);
    };

    const std::size_t samples = layout.sampleCount();
    std::vector<double> deltaSquared(samples), dcSquared(samples);
    const std::size_t rows = std::size_t(layout.nShells) * std::size_t(layout.nTheta);
    // One projector (its ray, basis and quadrature buffers) per worker slot,
    // built on the slot's first chunk and reused for all its later ones.
    std::vector<std::unique_ptr<SampleProjector>> projectors(std::size_t(std::max(1, resolveThreadCount(threads))));
    ParallelOptions parallel;
    parallel.threads = threads;
    parallel.cancel = cancel;
    parallel.progressSeconds = 0.05;
    if (onProgress)
        parallel.progress = [&](std::size_t done, std::size_t) { onProgress(std::int64_t(done) * layout.nPhi); };
    const bool finished = parallelFor(rows, parallel, [&](std::size_t begin, std::size_t end, int slot) {
        std::unique_ptr<SampleProjector>& worker = projectors[std::size_t(slot)];
        if (!worker) worker = makeProjector();
        for (std::size_t row = begin; row < end; ++row) {
            const int i = int(row) / layout.nTheta, j = int(row) % layout.nTheta;
            for (int k = 0; k < layout.nPhi; ++k) {
                const std::size_t s = layout.sampleIndex(i, j, k);
                if (s % std::size_t(sampleStride) != 0) continue;
                worker->projectSample(i, j, k, field.sample(i, j, k), deltaSquared[s], dcSquared[s]);
            }
        }
    });
    if (!finished) return false;

    // Per shell, in sample order.
    const std::size_t perShellSamples = std::size_t(layout.nTheta) * layout.nPhi;
    statistics.shellNoise.assign(std::size_t(layout.nShells), 0.0);
    statistics.shellRmsDc.assign(std::size_t(layout.nShells), 0.0);
    statistics.shellSamples.assign(std::size_t(layout.nShells), 0);
    statistics.relativeNoise = 0;
    std::vector<double> shellDelta(std::size_t(layout.nShells)), shellDc(std::size_t(layout.nShells));
    double largestDc = 0;
    for (int i = 0; i < layout.nShells; ++i) {
        double deltaSum = 0, dcSum = 0;
        int projected = 0;
        for (std::size_t s = std::size_t(i) * perShellSamples; s < std::size_t(i + 1) * perShellSamples; ++s) {
            if (s % std::size_t(sampleStride) != 0) continue;
            deltaSum += deltaSquared[s];
            dcSum += dcSquared[s];
            ++projected;
        }
        const std::size_t at = std::size_t(i);
        shellDelta[at] = deltaSum, shellDc[at] = dcSum;
        statistics.shellSamples[at] = projected;
        statistics.shellRmsDc[at] = projected > 0 ? std::sqrt(dcSum / (double(projected) * field.channelCount())) : 0.0;
        largestDc = std::max(largestDc, statistics.shellRmsDc[at]);
    }
    for (int i = 0; i < layout.nShells; ++i) {
        // A shell without a DC term (inside a closed occluder: V = 0) has no
        // relative error: its rounding over its rounding is no measure.
        const std::size_t at = std::size_t(i);
        if (!(statistics.shellRmsDc[at] > 1e-9 * largestDc)) continue;
        statistics.shellNoise[at] = std::sqrt(shellDelta[at] / shellDc[at]);
        statistics.relativeNoise = std::max(statistics.relativeNoise, statistics.shellNoise[at]);
    }
    statistics.raysTraced = 0;
    statistics.quadratureNodes = statistics.facesProjected = statistics.cellsVisited = statistics.edgesClassified = 0;
    statistics.exactCells = 0;
    if (monteCarlo) statistics.raysTraced = std::int64_t((samples + sampleStride - 1) / sampleStride) * raysPerSample;
    for (const auto& projector : projectors)
        if (projector) projector->addCounters(statistics);
    return true;
}

bool projectField(Field& field, const ProjectionTarget& target, int raysPerSample, double sigmaT, int threads,
                  const std::function<void(std::int64_t)>& onProgress, const std::atomic<bool>* cancel,
                  ProjectionStatistics& statistics, int sampleStride, OofEstimator oofEstimator) {
    ProjectionPlan plan;
    plan.raysPerSample = raysPerSample;
    plan.oofEstimator = oofEstimator;
    return projectField(field, target, plan, sigmaT, threads, onProgress, cancel, statistics, sampleStride);
}

} // namespace haze::bake
