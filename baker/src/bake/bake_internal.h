#pragma once
// The pieces of a bake run (not a public header): preparation.cpp readies
// objects and plans layouts, asset_bake.cpp bakes and writes one asset,
// records.cpp turns assets and jobs into cache keys, parameter records and
// JSON, and bake.cpp runs them (shards, cache hits, concurrency).

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "estimator_plan.h"
#include "haze/bake/bake.h"
#include "haze/format/field.h"

namespace haze::bake::detail {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using Json = nlohmann::json;

/// The metadata key under which every asset records its cache key.
constexpr const char* kCacheKeyMetadata = "haze:cache_key";

inline double secondsSince(Clock::time_point start) {
    return std::chrono::duration<double>(Clock::now() - start).count();
}

// ---- Preparation (preparation.cpp) -------------------------------------------

/// One object ready to bake: repaired, in world space, with its bounds.
struct PreparedObject {
    scene::Object repaired;
    scene::RepairReport repair;
    std::vector<Vec3> worldPositions;
    Vec3 centre;
    double radius = 0;
};

/// Repairs `object` (unless parameters.repair is off), measures its
/// centroid and bounding radius, and logs the repair; throws haze::Error for
/// a degenerate object. `log` may be empty.
PreparedObject prepareObject(const scene::Scene& scene, const scene::Object& object, const BakeParameters& parameters,
                             const std::function<void(LogLevel, const std::string&)>& log);

/// Closed objects whose surface stays within this fraction of the bounding
/// radius from the centre (spheres, rounded bulbs) fill their bounding sphere.
constexpr double kFillsBoundingSphere = 0.9;
/// Their default r_min, × the bounding radius: the first shell just outside
/// the surface (samples inside an opaque object never light the fog).
constexpr double kRMinOutsideFilled = 1.02;
/// Whether `object` is closed, contains its centre, and no point of its
/// surface is nearer the centre than kFillsBoundingSphere × its radius.
bool fillsBoundingSphere(const PreparedObject& object);

/// SRF r_max: where an upper bound of the DC term falls below `cutoff` of its peak.
double srfOuterRadius(double radius, double sigmaT, double cutoff);

/// The shells of one asset; throws haze::Error (prefixed by `where`) for a bad layout.
ShellLayout planLayout(const PreparedObject& object, const BakeParameters& p, FieldKind kind, double sigmaT,
                       const std::string& where);

/// The rays per sample as given (0, automatic, counts as kDefaultRaysPerSample
/// for cost estimates), rounded up to the projection's multiple of 4
/// (bake::effectiveRays, estimator_plan.h).
int effectiveRays(const BakeParameters& p);

/// Removes temporaries left in `folder` by processes that no longer run.
void removeStaleTemporaries(const std::string& folder);

// ---- What shapes an asset (records.cpp) --------------------------------------

/// Everything that shapes one asset's bytes, known before any repair or ray
/// casting. The cache key and the parameters recorded in the asset are two
/// views of this one struct.
struct AssetRecipe {
    FieldKind kind = FieldKind::ObjectOcclusion;
    BakeParameters parameters;
    double sigmaT = 0;
    std::string meshHash, objectName, scenePath;
    Affine worldFromObject;

    /// `haze:cache_key` (format/SPEC.md §6.4 extras): SHA-256 of everything
    /// the asset's bytes depend on, so a cache hit costs one metadata read.
    std::string cacheKey() const;
    /// `haze:bake_parameters`: the canonical parameters with the layout,
    /// the estimator and the ray count the bake resolved.
    Json parametersJson(const ShellLayout& layout, int rays, const PlannedProjection& planned) const;
};

// ---- A run's state (bake.cpp) ------------------------------------------------

struct JobState {
    BakeJob job;
    scene::Scene ownedScene;        ///< batch jobs load their own scene
    const scene::Scene* scene = nullptr;
    double sigmaT = 0;
    std::string error;              ///< the first failure of this job
    bool prepareFailed = false;     ///< an object could not be prepared: nothing of this job is baked
    bool failureReported = false;
};

struct ObjectState {
    JobState* job = nullptr;
    const scene::Object* object = nullptr;
    std::string meshHash;
    std::unique_ptr<PreparedObject> prepared;
    std::string error;
};

struct AssetTask {
    ObjectState* object = nullptr;
    AssetRecipe recipe;
    std::string path;
    std::string cacheKey;
    double cost = 0;
    ShellLayout layout;          ///< planned before anything is written
    AssetRecord record;
};

// ---- One asset (asset_bake.cpp) ----------------------------------------------

/// What bakeAsset() needs from the run.
struct AssetBakeContext {
    int threads = 1;
    const std::atomic<bool>* cancel = nullptr;
    std::function<void(LogLevel, const std::string&)> log;  ///< may be empty
    std::function<void(double fraction)> progress;           ///< this asset's fraction done; may be empty
};

/// Projects, finishes (one-colour SRF, far field, metadata) and writes the
/// asset of `task` (prepared and planned), and fills its record; throws
/// haze::Error naming the object, also when cancelled.
void bakeAsset(AssetTask& task, const AssetBakeContext& context);

// ---- Records (records.cpp) ---------------------------------------------------

/// SHA-256 of a file and its size; throws haze::Error when unreadable.
std::string fileSha256(const std::string& path, std::int64_t& size);
/// manifest.json of a run.
Json manifestJson(const std::vector<JobState*>& jobs, const std::vector<AssetTask>& tasks, const RunOptions& options,
                  double totalSeconds, bool batch);
BakeReport report(const std::vector<JobState*>& jobs, const std::vector<AssetTask>& tasks);

} // namespace haze::bake::detail
