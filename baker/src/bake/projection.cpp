#include "projection.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <chrono>
#include <thread>

#include "direction_set.h"
#include "haze/format/sh.h"

namespace haze::bake {
namespace {

constexpr int kRayBatch = 256;
constexpr double kSqrtFourPi = 3.5449077018110320546;

// Cap-local Fibonacci directions for one ray count, without the per-sample
// azimuth offset: u_n in (0,1) (the cos θ stratum) and the unit azimuth.
struct LocalDirections {
    std::vector<double> stratum, cosPhi, sinPhi;
    explicit LocalDirections(int count) : stratum(count), cosPhi(count), sinPhi(count) {
        constexpr double kGoldenFraction = 0.6180339887498948482;
        for (int n = 0; n < count; ++n) {
            stratum[n] = (n + 0.5) / count;
            double turns = n * kGoldenFraction;
            turns -= std::floor(turns);
            cosPhi[n] = std::cos(2 * M_PI * turns);
            sinPhi[n] = std::sin(2 * M_PI * turns);
        }
    }
};

struct Worker {
    const Field& field;
    const ProjectionTarget& target;
    const LocalDirections& local;
    int rays;
    double sigmaT;
    bool srf;
    int order, coefficientCount, channels;

    std::vector<scene::Ray> rayBatch = std::vector<scene::Ray>(kRayBatch);
    std::vector<Vec3> directions = std::vector<Vec3>(kRayBatch);
    std::vector<scene::Hit> hits = std::vector<scene::Hit>(kRayBatch);
    std::vector<std::uint8_t> occluded = std::vector<std::uint8_t>(kRayBatch);

    // Returns Σ‖Δ‖² and writes the coefficients; also the DC² sum.
    void projectSample(int i, int j, int k, float* out, double& deltaSquared, double& dcSquared) {
        const ShellLayout& layout = field.layout;
        const Vec3 point = layout.samplePosition(i, j, k);
        // A margin on the radius keeps grazing triangles inside the cone
        // despite float rounding of ray origins and directions.
        const Cone cone = boundingCone(point, target.centre, target.radius * (1 + 1e-4) + 1e-6);
        const Frame frame(cone.axis);
        const std::uint32_t sampleId = static_cast<std::uint32_t>(layout.sampleIndex(i, j, k));
        const double offset = 2 * M_PI * (hash32(sampleId * 2654435761u + 0x9e3779b9u) * (1.0 / 4294967296.0));
        const double cosOffset = std::cos(offset), sinOffset = std::sin(offset);
        const double weight = cone.solidAngle() / rays;

        // Even- and odd-indexed rays accumulate separately: their difference
        // estimates the projection noise at no extra cost.
        std::array<double, 2 * 3 * sh::kMaxOrder * sh::kMaxOrder> sums{};
        double basis[sh::kMaxOrder * sh::kMaxOrder];

        for (int first = 0; first < rays; first += kRayBatch) {
            const int count = std::min(kRayBatch, rays - first);
            for (int b = 0; b < count; ++b) {
                const int n = first + b;
                const double z = 1 - (1 - cone.cosHalfAngle) * local.stratum[n];
                const double sinTheta = std::sqrt(std::max(0.0, 1 - z * z));
                const double c = local.cosPhi[n] * cosOffset - local.sinPhi[n] * sinOffset;
                const double s = local.sinPhi[n] * cosOffset + local.cosPhi[n] * sinOffset;
                const Vec3 d = normalize(frame.toWorld(sinTheta * c, sinTheta * s, z));
                directions[b] = d;
                scene::Ray& ray = rayBatch[b];
                ray.origin[0] = float(point.x), ray.origin[1] = float(point.y), ray.origin[2] = float(point.z);
                ray.direction[0] = float(d.x), ray.direction[1] = float(d.y), ray.direction[2] = float(d.z);
                ray.tNear = 0;
                ray.tFar = 1e30f;
            }
            const std::span<const scene::Ray> batch(rayBatch.data(), count);
            if (srf)
                target.tracer->intersect(batch, std::span<scene::Hit>(hits.data(), count));
            else
                target.tracer->occluded(batch, std::span<std::uint8_t>(occluded.data(), count));

            for (int b = 0; b < count; ++b) {
                double value[3];
                if (srf) {
                    const scene::Hit& hit = hits[b];
                    if (!hit.hit()) continue;
                    const Vec3& emission = target.triangleEmission[hit.primitiveId];
                    if (emission == Vec3{}) continue; // a non-emitting part of the light occludes it
                    if (!hit.frontFacing && !target.triangleDoubleSided[hit.primitiveId]) continue;
                    const double attenuation = std::exp(-sigmaT * double(hit.t));
                    value[0] = emission.x * attenuation;
                    value[1] = emission.y * attenuation;
                    value[2] = emission.z * attenuation;
                } else {
                    if (!occluded[b]) continue;
                    value[0] = 1;
                }
                const Vec3& d = directions[b];
                sh::evaluateBasis(order, d.x, d.y, d.z, basis);
                double* half = sums.data() + ((first + b) & 1) * channels * coefficientCount;
                for (int ch = 0; ch < channels; ++ch) {
                    double* acc = half + ch * coefficientCount;
                    const double v = value[ch];
                    for (int n = 0; n < coefficientCount; ++n) acc[n] += v * basis[n];
                }
            }
        }

        const double* even = sums.data();
        const double* odd = sums.data() + channels * coefficientCount;
        deltaSquared = 0;
        dcSquared = 0;
        for (int ch = 0; ch < channels; ++ch) {
            for (int n = 0; n < coefficientCount; ++n) {
                const int at = ch * coefficientCount + n;
                const double occludedOrRadiance = weight * (even[at] + odd[at]);
                // OOF: visibility = 1 − occlusion; ∫ y_n over S² is √(4π) δ_n0,
                // so directions outside the cone are accounted exactly.
                const double value = srf ? occludedOrRadiance : (n == 0 ? kSqrtFourPi : 0.0) - occludedOrRadiance;
                out[at] = static_cast<float>(value);
                const double delta = weight * (even[at] - odd[at]);
                deltaSquared += delta * delta;
                if (n == 0) dcSquared += value * value;
            }
        }
    }
};

} // namespace

bool projectField(Field& field, const ProjectionTarget& target, int raysPerSample, double sigmaT, int threads,
                  const std::function<void(std::int64_t)>& onProgress, const std::atomic<bool>* cancel,
                  ProjectionStatistics& statistics) {
    std::atomic<std::int64_t> progress{0};
    const ShellLayout& layout = field.layout;
    const LocalDirections local(raysPerSample);
    const std::size_t samples = layout.sampleCount();
    std::vector<double> deltaSquared(samples), dcSquared(samples);
    const int rows = layout.nShells * layout.nTheta;
    std::atomic<int> nextRow{0};
    const bool srf = field.kind == FieldKind::SourceRadiance;

    auto run = [&]() {
        Worker worker{field, target, local, raysPerSample, sigmaT, srf, field.shOrder, field.coefficientCount(),
                      field.channelCount()};
        for (;;) {
            if (cancel && cancel->load(std::memory_order_relaxed)) return;
            const int row = nextRow.fetch_add(1);
            if (row >= rows) return;
            const int i = row / layout.nTheta, j = row % layout.nTheta;
            for (int k = 0; k < layout.nPhi; ++k) {
                const std::size_t s = layout.sampleIndex(i, j, k);
                worker.projectSample(i, j, k, field.sample(i, j, k), deltaSquared[s], dcSquared[s]);
            }
            progress.fetch_add(layout.nPhi, std::memory_order_relaxed);
        }
    };
    // The calling thread only reports progress, so callbacks run where the
    // caller expects them.
    const int workerCount = std::max(1, std::min(threads, rows));
    std::atomic<int> running{workerCount};
    std::vector<std::thread> pool;
    for (int t = 0; t < workerCount; ++t)
        pool.emplace_back([&] {
            run();
            running.fetch_sub(1);
        });
    while (running.load() > 0) {
        if (onProgress) onProgress(progress.load(std::memory_order_relaxed));
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    for (std::thread& t : pool) t.join();
    if (cancel && cancel->load()) return false;

    double deltaSum = 0, dcSum = 0;
    for (std::size_t s = 0; s < samples; ++s) {
        deltaSum += deltaSquared[s];
        dcSum += dcSquared[s];
    }
    statistics.raysTraced = std::int64_t(samples) * raysPerSample;
    statistics.relativeNoise = dcSum > 0 ? std::sqrt(deltaSum / dcSum) : 0.0;
    return true;
}

} // namespace haze::bake
