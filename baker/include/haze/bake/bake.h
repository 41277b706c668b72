#pragma once
/// \file bake.h
/// haze::bake — turns scenes into field assets: one SRF per light and one
/// OOF per object (a light gets both: it shadows other lights). haze-bake is
/// a thin main over bake() and bakeBatch(); a DCC plug-in or pipeline
/// service can call them in-process.
///
/// Guarantees: the same inputs and parameters give byte-identical assets,
/// whatever the thread or job count; every file is written to a unique
/// temporary beside it and renamed, and manifest.json is written last, so a
/// killed or cancelled bake never leaves a partial asset; an asset whose cache
/// key (mesh, transform, parameters, format version) is unchanged is not
/// baked again unless `force` is set.

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "haze/format/field.h"
#include "haze/scene/repair.h"
#include "haze/scene/scene.h"

namespace haze::bake {

/// How each asset's SH projection is estimated. Every estimator records the
/// same quantity, `haze:projection_noise` (format/SPEC.md §6.2): its
/// estimated RMS projection error over the RMS DC term, in the worst shell.
enum class Estimator {
    /// "auto" (the default): with rays_per_sample 0, pilot bakes of every
    /// estimator that applies and the one predicted to meet noise_target at
    /// the least cost (counted work, not time, so the choice is the same on
    /// every machine); with rays_per_sample > 0, Monte Carlo with that many rays.
    Automatic,
    /// "quadrature": an SRF face by face over each face's spherical triangle
    /// (exact without attenuation, Gauss quadrature of the attenuated
    /// remainder; rays only where a non-convex light can hide part of
    /// itself); an OOF by silhouette cells (rays only in the direction
    /// cells the object's silhouette crosses). Settings from noise_target;
    /// rays_per_sample must be 0.
    Quadrature,
    /// "monte-carlo": randomised quasi-Monte Carlo over the bounding cone
    /// (SRF: with points on the emitting surface, by MIS), rays_per_sample
    /// rays or enough for noise_target.
    MonteCarlo,
};
/// "auto", "quadrature", "monte-carlo" (the names of the parameter table,
/// parameters.h).
const char* toString(Estimator estimator);
/// The estimator named `name` (as toString gives it); false if there is none.
bool parseEstimator(const std::string& name, Estimator& estimator);

/// Every parameter that shapes an asset. Absent optionals take the
/// documented defaults. Ranges are checked by bake() (and by the job
/// manifest parser, naming the JSON path).
struct BakeParameters {
    std::optional<double> sigmaT;   ///< sigma_t: extinction (1/m), ≥ 0; else scene.medium.sigmaT; required with lights
    int nShells = 32;               ///< n_shells: 2..1024
    int nTheta = 32;                ///< n_theta: 1..1024
    int nPhi = 32;                  ///< n_phi: 1..2048
    int shOrder = 4;                ///< sh_order: L, 2..8
    int raysPerSample = 0;          ///< rays_per_sample: 0 (automatic: enough for noise_target) or 16..2^22 (Monte Carlo)
    /// noise_target: the automatic settings aim at this estimated RMS
    /// projection error / RMS DC term in every shell (haze:projection_noise).
    double noiseTarget = 1e-3;
    Estimator estimator = Estimator::Automatic; ///< estimator: "auto", "quadrature" or "monte-carlo"
    /// seed: 0..2^31−1, randomises the Monte Carlo rays and the silhouette
    /// cells' random leaves (pilots included); another seed gives an
    /// independent estimate of the same asset (a reference for measuring
    /// true error). 0, the default, keeps the randomisation of earlier bakes.
    int seed = 0;
    std::optional<double> rMin;     ///< r_min: metres; default 0.2·R
    std::optional<double> rMax;     ///< r_max: metres; default 8·R (OOF), from srf_cutoff (SRF)
    /// srf_cutoff: SRF r_max is where the light's DC bound falls below this
    /// fraction of its peak. 1e-5: toward the light an HG phase of g = 0.9
    /// weighs the in-scatter up to 190x the isotropic 1/4π, so the fog beyond
    /// r_max must carry far less than the DC bound alone suggests.
    double srfCutoff = 1e-5;
    bool repair = true;             ///< repair: CGAL repair before baking
    /// storage_tolerance: ε of error-bounded quantisation (format/SPEC.md §6.7),
    /// 0..0.01. > 0 (the default): every stored coefficient is within ε·D of
    /// the bake, D = mean |DC| of its shell and channel, half rounding
    /// included; each coefficient grid stored as float16 where that holds in
    /// every shell, else float32; Blosc. 0: lossless float32, or plain float16 with halfStorage.
    double storageTolerance = 1e-3;
    bool halfStorage = false;       ///< half: with storage_tolerance 0, plain float16 (|error| ≤ 2⁻¹¹·|x|)
    /// scalar_srf: the SRF of a light of one emission colour is written as
    /// its colour and one scalar field (format 2.0, format/SPEC.md §6.8: a
    /// third of the values); false: RGB grids, format 1.0, for 1.x readers.
    /// OOFs and SRFs of several colours are 1.0 files either way.
    bool scalarSrf = true;
    /// proxies: fit and store a light proxy with every SRF and an occluder
    /// proxy with every OOF (format 1.1 / 2.1, format/SPEC.md §6.9; the
    /// renderer's default method uses them); false: x.0 files without them.
    bool proxies = true;
    std::vector<std::string> only;  ///< only: object names to bake; empty: all
};

/// With BakeParameters::raysPerSample = 0 (the default) each asset chooses
/// its own settings: pilot bakes of a subset of the samples (every 16th at
/// the paper's layout) measure the projection noise of each estimator, and
/// the settings are raised (Monte Carlo: rays up to 65536) so that the full
/// bake meets noiseTarget (default 1e-3 of the RMS DC term) in every shell.
/// The estimate is honest (replicate differences or the difference of two
/// quadrature orders, see projection.h) and recorded in every asset
/// (`haze:projection_noise`). This constant is only the cost assumed for
/// automatic assets when balancing shards.
constexpr int kDefaultRaysPerSample = 4096;

/// How a bake runs; none of it changes the assets' bytes.
struct RunOptions {
    int threads = 0;       ///< worker threads in all (0: all cores)
    int jobs = 1;          ///< assets baked concurrently; threads are shared among them
    int shardIndex = 0;    ///< this shard, 0 ≤ shardIndex < shardCount
    int shardCount = 1;    ///< bake only the assets of shard shardIndex of shardCount (balanced by estimated cost)
    bool force = false;    ///< rebake even when the asset's cache key is unchanged
    /// Memory budget in bytes (0: haze::memoryBudget's default, half the
    /// memory this process may use: physical memory capped by the cgroup). An
    /// asset whose bake would need more (coefficients, per-sample noise
    /// sums, ray tracer; times `jobs` for concurrent assets) is refused
    /// before anything is allocated, naming both figures.
    std::uint64_t maxMemoryBytes = 0;
};

/// The memory a bake of one asset needs, in bytes (an upper estimate).
std::uint64_t estimateBakeMemory(const ShellLayout& layout, FieldKind kind, int shOrder, std::size_t triangles,
                                 std::size_t vertices);

enum class LogLevel { Detail, Info, Warning };

/// Reported while baking. Callbacks are never called concurrently, but with
/// jobs > 1 they may run on worker threads.
struct Progress {
    std::string jobName;
    std::string objectName;
    FieldKind kind = FieldKind::ObjectOcclusion;
    int assetsDone = 0, assetCount = 0; ///< finished (written, skipped or failed) of all assets of this run
    double assetFraction = 0;           ///< 0..1 within this asset
    double overallFraction = 0;         ///< 0..1 over the whole run (by estimated cost)
    double elapsedSeconds = 0;
};

/// One asset of a run: written, skipped (cache hit) or failed.
struct AssetRecord {
    std::string jobName;
    std::string objectName;
    std::string nodeName;
    FieldKind kind = FieldKind::ObjectOcclusion;
    std::string path;            ///< as written
    std::string status;          ///< "written", "skipped" or "failed"
    std::string error;           ///< when failed
    std::string cacheKey;
    std::string fileSha256;
    std::string meshHash;
    std::string parametersHash;
    std::string parametersJson;  ///< canonical JSON of the parameters that shaped this asset
    bool repairEnabled = true;
    scene::RepairReport repair;
    std::int64_t raysPerSample = 0;
    std::int64_t raysTraced = 0;
    double projectionNoise = 0;
    /// The proxy written with the asset (proxy.h describe(): "polygons (…)",
    /// "none: <reason>"); empty when none was fitted (proxies off).
    std::string proxy;
    bool proxyMissing = false; ///< a proxy was fitted but none fits ("none: …")
    double bakeSeconds = 0;
    double writeSeconds = 0;
    std::int64_t fileSizeBytes = 0;
};

/// One line of `haze-bake --json`.
struct BakeEvent {
    enum class Type { JobStarted, JobFailed, AssetWritten, AssetSkipped, AssetFailed };
    Type type = Type::JobStarted;
    std::string jobName;
    std::string scenePath;
    std::string error;           ///< JobFailed
    const AssetRecord* asset = nullptr; ///< Asset* events
};

struct BakeCallbacks {
    std::function<void(const Progress&)> progress;
    std::function<void(LogLevel, const std::string&)> log;
    std::function<void(const BakeEvent&)> event;
    /// Polled often; when it becomes true the bake stops, removes its
    /// temporary files and throws haze::Error("... cancelled"). Assets
    /// already written stay (each is complete); the manifest is not written.
    const std::atomic<bool>* cancel = nullptr;
};

/// One job of a run: a scene, its parameters, where its assets go.
struct BakeJob {
    std::string name;            ///< unique in the run; names the output subfolder in batch runs
    std::string scenePath;
    std::string outputDirectory; ///< this job's assets go here
    BakeParameters parameters;
    std::string where;           ///< for messages, e.g. "jobs.json: jobs[3]"
};

struct JobResult {
    std::string name;
    std::string scenePath;
    std::string error;           ///< non-empty when the job failed (its scene could not be loaded or prepared, or an asset failed)
    double sigmaT = 0;
    std::vector<AssetRecord> assets;
};

struct BakeReport {
    std::vector<JobResult> jobs;
    std::string manifestPath;
    double totalSeconds = 0;
    int written = 0, skipped = 0, failed = 0;
    bool allSucceeded() const { return failed == 0; }
};

/// Bakes one scene into `outputDirectory` (created if missing):
/// `<name>.srf.vdb`, `<name>.oof.vdb`, then `manifest.json`. Throws
/// haze::Error naming the file, object and problem for bad input (no objects,
/// zero-area emitter, missing σt with lights, bad parameters) before any
/// asset is written, and for any failure while baking.
BakeReport bake(const scene::Scene& scene, const BakeParameters& parameters, const std::string& outputDirectory,
                const RunOptions& options = {}, const BakeCallbacks& callbacks = {});

/// Bakes many jobs (loading each scene itself): assets of job J go to
/// job.outputDirectory; the run's manifest goes to `manifestPath` (written
/// last, atomically). A job that fails does not stop the others: the report
/// says which failed. Throws haze::Error only for a bad run (no jobs,
/// duplicate job names, bad options) or when cancelled.
BakeReport bakeBatch(const std::vector<BakeJob>& jobs, const std::string& manifestPath, const RunOptions& options = {},
                     const BakeCallbacks& callbacks = {});

/// The shard (0..shardCount−1) of every item, given estimated costs:
/// longest-processing-time-first onto the least loaded shard, ties broken by
/// index, so every process that sees the same costs computes the same split.
std::vector<int> assignShards(const std::vector<double>& costs, int shardCount);

/// One asset as the JSON object of manifest.json (and of haze-bake --json events).
std::string assetRecordJson(const AssetRecord& record);
/// One event as a single-line JSON object: {"event": "...", ...}.
std::string eventJson(const BakeEvent& event);

} // namespace haze::bake
