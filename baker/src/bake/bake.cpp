#include "haze/bake/bake.h"

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <thread>

#include <nlohmann/json.hpp>

#include "haze/bake/job_manifest.h"
#include "haze/format/atomic_file.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/hash.h"
#include "haze/format/sh.h"
#include "haze/format/version.h"
#include "haze/scene/ray_tracer.h"
#include "estimator_plan.h"
#include "projection.h"

namespace haze::bake {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using Json = nlohmann::json;

constexpr const char* kCacheKeyMetadata = "haze:cache_key";
constexpr double kSqrtFourPi = 3.5449077018110320546;

double secondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

std::string formatNumber(double v) {
    char text[64];
    std::snprintf(text, sizeof text, "%g", v);
    return text;
}

/// One object ready to bake: repaired, in world space, with its bounds.
struct PreparedObject {
    scene::Object repaired;
    scene::RepairReport repair;
    std::vector<Vec3> worldPositions;
    Vec3 centre;
    double radius = 0;
};

double triangleArea(const Vec3& a, const Vec3& b, const Vec3& c) { return 0.5 * length(cross(b - a, c - a)); }

PreparedObject prepare(const scene::Scene& scene, const scene::Object& object, const BakeParameters& parameters,
                       const BakeCallbacks& callbacks, std::mutex& callbackMutex) {
    const std::string where = scene.sourcePath + ": object \"" + object.name + "\"";
    PreparedObject prepared;
    prepared.repaired = object;
    if (parameters.repair) prepared.repair = scene::repairObject(prepared.repaired, scene.sourcePath);
    const scene::Object& mesh = prepared.repaired;
    const bool isLight = mesh.isLight(scene.materials);
    prepared.worldPositions = scene::worldPositions(mesh);

    // Area-weighted centroid of the surface (DESIGN.md §4).
    double area = 0, emissiveArea = 0;
    Vec3 weighted;
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
        const auto& tri = mesh.triangles[t];
        const Vec3 &a = prepared.worldPositions[tri[0]], &b = prepared.worldPositions[tri[1]],
                   &c = prepared.worldPositions[tri[2]];
        const double triArea = triangleArea(a, b, c);
        area += triArea;
        weighted += (a + b + c) * (triArea / 3);
        const std::uint32_t m = mesh.triangleMaterials[t];
        if (m < scene.materials.size() && scene.materials[m].isEmissive()) emissiveArea += triArea;
    }
    if (isLight && !(emissiveArea > 0))
        throw Error(where + ": emitter has zero area (its emissive triangles are degenerate)");
    if (!(area > 0) || !std::isfinite(area)) throw Error(where + ": mesh has zero surface area");
    prepared.centre = weighted / area;
    for (const auto& tri : mesh.triangles)
        for (std::uint32_t v : tri)
            prepared.radius = std::max(prepared.radius, length(prepared.worldPositions[v] - prepared.centre));
    if (!(prepared.radius > 0)) throw Error(where + ": mesh has zero extent");

    if (callbacks.log && parameters.repair) {
        const scene::RepairReport& r = prepared.repair;
        char text[512];
        std::snprintf(text, sizeof text,
                      "%s: repair: %lld vertices merged, %lld degenerate and %lld duplicate faces removed, %lld faces "
                      "flipped; %lld non-manifold edges, %lld holes, %lld self-intersections; %s",
                      where.c_str(), (long long)r.mergedVertices, (long long)r.removedDegenerateFaces,
                      (long long)r.removedDuplicateFaces, (long long)r.flippedFaces, (long long)r.nonManifoldEdges,
                      (long long)r.holes, (long long)r.selfIntersections, r.closed ? "closed" : "open");
        std::lock_guard lock(callbackMutex);
        callbacks.log(r.anyChange() ? LogLevel::Info : LogLevel::Detail, text);
        if (isLight && r.orientationChanged)
            callbacks.log(LogLevel::Warning,
                          where + ": repair flipped " + std::to_string(r.flippedFaces) +
                              " faces of an emitter: this changes which side emits (use --no-repair to keep the "
                              "file's winding)");
    }
    return prepared;
}

/// SRF r_max (DESIGN.md §4): the smallest r where an upper bound of the DC
/// term, relative to its peak, falls below the cutoff. The bound is the
/// bounding sphere's cap fully lit and attenuated from its surface:
/// f(r) = (1 − √(1 − (R/r)²)) · e^(−σt·(r − R)).
double srfOuterRadius(double radius, double sigmaT, double cutoff) {
    auto fraction = [&](double r) {
        const double s = radius / r;
        return (1 - std::sqrt(std::max(0.0, 1 - s * s))) * std::exp(-sigmaT * (r - radius));
    };
    double lo = radius, hi = radius * 2;
    while (fraction(hi) > cutoff && hi < radius * 1e6) hi *= 2;
    for (int iteration = 0; iteration < 200 && hi - lo > 1e-12 * hi; ++iteration) {
        const double mid = 0.5 * (lo + hi);
        (fraction(mid) > cutoff ? lo : hi) = mid;
    }
    return hi;
}

/// The rays per sample as given (0, automatic, counts as kDefaultRaysPerSample
/// for cost estimates).
int effectiveRays(const BakeParameters& p) { return bake::effectiveRays(p.raysPerSample); }

/// The canonical parameters of one asset, as recorded in it. Derived layout
/// numbers are included so the record is complete.
Json parametersJson(FieldKind kind, const BakeParameters& p, const ShellLayout& layout, double sigmaT, int rays,
                    const PlannedProjection& planned) {
    Json j;
    // The newest format the asset may be written in (an SRF of one colour is
    // 2.0 unless scalar_srf is off), so both settings have their own cache key.
    j["format_version"] = p.scalarSrf ? std::to_string(kFieldFormatMajor) + "." + std::to_string(kFieldFormatMinor)
                                      : std::to_string(kFieldFormatMajorInitial) + "." +
                                            std::to_string(kFieldFormatMinorInitial);
    j["kind"] = std::string(toString(kind));
    j["sh_order"] = p.shOrder;
    j["n_shells"] = layout.nShells;
    j["n_theta"] = layout.nTheta;
    j["n_phi"] = layout.nPhi;
    j["r_min"] = layout.rMin;
    j["r_max"] = layout.rMax;
    j["rays_per_sample"] = rays;
    j["rays_auto"] = p.raysPerSample == 0;
    if (p.raysPerSample == 0) j["noise_target"] = p.noiseTarget;
    j["repair"] = p.repair;
    j["storage"] = p.storageTolerance > 0 ? "quantized" : (p.halfStorage ? "float16" : "float32");
    if (p.storageTolerance > 0) j["storage_tolerance"] = p.storageTolerance;
    j["direction_set"] = planned.directionSet;
    j["estimator"] = planned.estimator;
    j["estimator_requested"] = toString(p.estimator);
    if (kind == FieldKind::SourceRadiance) {
        j["sigma_t"] = sigmaT;
        j["srf_cutoff"] = p.srfCutoff;
    }
    return j;
}

/// A light whose emitting triangles all have one emission e has an SRF that
/// is e times one scalar field (paper eq. 1: L_e is constant over the
/// emitter). The projection sums each channel separately, so its channels
/// agree with that only to float rounding; they are made exactly colour[c] ·
/// s (s: the channel of e's largest component, colour = e / that component
/// in float32, SPEC §6.8), a change of one rounding (~6e-8 relative), and
/// the colour recorded, so the writer can store s once.
void makeMonochrome(Field& field, const ProjectionTarget& target) {
    const Vec3* emission = nullptr;
    for (const Vec3& e : target.triangleEmission) {
        if (e == Vec3{}) continue;
        if (emission && !(e == *emission)) return; // several colours: RGB
        emission = &e;
    }
    if (!emission) return;
    const double components[3] = {emission->x, emission->y, emission->z};
    const int reference = components[0] >= components[1] && components[0] >= components[2] ? 0 : (components[1] >= components[2] ? 1 : 2);
    if (!(components[reference] > 0) || !std::isfinite(components[reference])) return;
    std::array<float, 3> colour{};
    for (int c = 0; c < 3; ++c) colour[std::size_t(c)] = c == reference ? 1.f : float(components[c] / components[reference]);
    const std::size_t n = std::size_t(field.coefficientCount()), samples = field.layout.sampleCount();
    for (std::size_t s = 0; s < samples; ++s) {
        float* v = field.coefficients.data() + s * 3 * n;
        for (std::size_t k = 0; k < n; ++k)
            for (int c = 0; c < 3; ++c)
                if (c != reference) v[std::size_t(c) * n + k] = colour[std::size_t(c)] * v[std::size_t(reference) * n + k];
    }
    field.metadata.srfColour = colour;
}

/// The cache key of an asset (format/SPEC.md, `haze:cache_key`): everything
/// its bytes depend on, known before repair or ray casting, so a cache hit
/// costs one metadata read.
std::string cacheKey(FieldKind kind, const std::string& meshHash, const Affine& worldFromObject,
                     const BakeParameters& p, double sigmaT, const std::string& objectName,
                     const std::string& scenePath) {
    Json j;
    j["format"] = std::to_string(kFieldFormatMajor) + "." + std::to_string(kFieldFormatMinor);
    j["generator"] = kHazeVersion;
    j["kind"] = std::string(toString(kind));
    j["mesh"] = meshHash;
    j["object"] = objectName;
    j["scene"] = scenePath;
    j["world_from_object"] = worldFromObject.toMatrix4();
    j["sh_order"] = p.shOrder;
    j["n_shells"] = p.nShells;
    j["n_theta"] = p.nTheta;
    j["n_phi"] = p.nPhi;
    j["rays"] = p.raysPerSample == 0 ? Json("auto") : Json(effectiveRays(p));
    if (p.raysPerSample == 0) j["noise_target"] = p.noiseTarget;
    j["r_min"] = p.rMin ? Json(*p.rMin) : Json();
    j["r_max"] = p.rMax ? Json(*p.rMax) : Json();
    j["repair"] = p.repair;
    j["half"] = p.halfStorage;
    j["storage_tolerance"] = p.storageTolerance;
    if (kind == FieldKind::SourceRadiance) {
        j["sigma_t"] = sigmaT;
        j["srf_cutoff"] = p.srfCutoff;
        j["scalar_srf"] = p.scalarSrf;
    }
    // Assets baked before the estimator choice (or by another estimator)
    // have other bytes: a new key rebakes them.
    j["estimator"] = toString(p.estimator);
    return sha256Hex(j.dump());
}

std::string fileSha256(const std::string& path, std::int64_t& size) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error(path + ": cannot read back the written file");
    Sha256 hash;
    std::vector<char> buffer(1 << 16);
    size = 0;
    while (in) {
        in.read(buffer.data(), std::streamsize(buffer.size()));
        hash.update(buffer.data(), static_cast<std::size_t>(in.gcount()));
        size += in.gcount();
    }
    return hash.hexDigest();
}

Json repairJson(const scene::RepairReport& r, bool enabled) {
    return {{"enabled", enabled},
            {"merged_vertices", r.mergedVertices},
            {"removed_degenerate_faces", r.removedDegenerateFaces},
            {"removed_duplicate_faces", r.removedDuplicateFaces},
            {"flipped_faces", r.flippedFaces},
            {"non_manifold_edges", r.nonManifoldEdges},
            {"boundary_edges", r.boundaryEdges},
            {"holes", r.holes},
            {"self_intersections", r.selfIntersections},
            {"closed", r.closed},
            {"orientation_changed", r.orientationChanged}};
}

/// Removes temporaries left in `folder` by processes that no longer run
/// (a killed bake); a live process's temporaries are left alone, so two
/// bakers can share a folder.
void removeStaleTemporaries(const std::string& folder) {
    std::error_code ec;
    if (!fs::is_directory(folder, ec)) return;
    for (const auto& entry : fs::directory_iterator(folder, ec)) {
        const std::string name = entry.path().filename().string();
        const auto at = name.rfind(".tmp-");
        if (at == std::string::npos) continue;
        const long pid = std::strtol(name.c_str() + at + 5, nullptr, 10);
        if (pid <= 0) continue;
        if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM) continue; // still running
        fs::remove(entry.path(), ec);
    }
}

// ---------------------------------------------------------------------------
// A run: jobs → objects → assets.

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
    std::once_flag once;
    std::unique_ptr<PreparedObject> prepared;
    std::string error;
};

struct AssetTask {
    ObjectState* object = nullptr;
    FieldKind kind = FieldKind::ObjectOcclusion;
    std::string path;
    std::string cacheKey;
    double cost = 0;
    ShellLayout layout;          ///< planned before anything is written
    AssetRecord record;
};

class Run {
public:
    Run(const RunOptions& options, const BakeCallbacks& callbacks) : mOptions(options), mCallbacks(callbacks) {
        if (options.shardCount < 1 || options.shardIndex < 0 || options.shardIndex >= options.shardCount)
            throw Error("shard " + std::to_string(options.shardIndex) + "/" + std::to_string(options.shardCount) +
                        ": must be I/N with 0 <= I < N");
        if (options.jobs < 1 || options.jobs > 256)
            throw Error("jobs: must be 1..256 (got " + std::to_string(options.jobs) + ")");
        if (options.threads < 0 || options.threads > 1024)
            throw Error("threads: must be 0..1024 (got " + std::to_string(options.threads) + ")");
        const int cores = std::max(1u, std::thread::hardware_concurrency());
        mThreadsPerAsset = std::max(1, (options.threads > 0 ? options.threads : cores) / options.jobs);
    }

    void event(BakeEvent::Type type, const JobState& job, const AssetRecord* asset = nullptr, const std::string& error = {}) {
        if (!mCallbacks.event) return;
        BakeEvent e;
        e.type = type;
        e.jobName = job.job.name;
        e.scenePath = job.job.scenePath;
        e.error = error;
        e.asset = asset;
        std::lock_guard lock(mCallbackMutex);
        mCallbacks.event(e);
    }
    void log(LogLevel level, const std::string& message) {
        if (!mCallbacks.log) return;
        std::lock_guard lock(mCallbackMutex);
        mCallbacks.log(level, message);
    }
    bool cancelled() const { return mCallbacks.cancel && mCallbacks.cancel->load(); }

    /// Selects the objects of a loaded job and resolves σt; throws for bad input.
    void planJob(JobState& job) {
        const BakeParameters& p = job.job.parameters;
        checkParameters(p, job.job.where.empty() ? "bake parameters" : job.job.where);
        const scene::Scene& scene = *job.scene;
        if (scene.objects.empty()) throw Error(scene.sourcePath + ": no objects to bake");
        std::set<std::string> wanted(p.only.begin(), p.only.end());
        for (const std::string& name : wanted) {
            const bool found = std::any_of(scene.objects.begin(), scene.objects.end(),
                                           [&](const scene::Object& o) { return o.name == name; });
            if (!found) {
                std::string names;
                for (const scene::Object& object : scene.objects) names += (names.empty() ? "" : ", ") + object.name;
                throw Error(scene.sourcePath + ": --only " + name + ": no such object (objects: " + names + ")");
            }
        }
        std::vector<ObjectState*> selected;
        bool anyLight = false;
        for (const scene::Object& object : scene.objects) {
            if (!wanted.empty() && !wanted.count(object.name)) continue;
            auto state = std::make_unique<ObjectState>();
            state->job = &job;
            state->object = &object;
            state->meshHash = scene::meshHash(object, scene.materials);
            anyLight = anyLight || object.isLight(scene.materials);
            selected.push_back(state.get());
            mObjects.push_back(std::move(state));
        }
        if (p.sigmaT)
            job.sigmaT = *p.sigmaT;
        else if (scene.medium.sigmaT)
            job.sigmaT = *scene.medium.sigmaT;
        else if (anyLight)
            throw Error(scene.sourcePath +
                        ": no extinction for the lights' SRFs: pass --sigma-t or set scene.extras.haze.medium.sigma_t");
        if (!(job.sigmaT >= 0) || !std::isfinite(job.sigmaT))
            throw Error(scene.sourcePath + ": scene.extras.haze.medium.sigma_t: must be a finite number >= 0 (got " +
                        formatNumber(job.sigmaT) + ")");

        const double samples = double(p.nShells) * p.nTheta * p.nPhi;
        for (ObjectState* object : selected) {
            for (FieldKind kind : {FieldKind::SourceRadiance, FieldKind::ObjectOcclusion}) {
                if (kind == FieldKind::SourceRadiance && !object->object->isLight(scene.materials)) continue;
                AssetTask task;
                task.object = object;
                task.kind = kind;
                task.path = (fs::path(job.job.outputDirectory) / assetFileName(object->object->name, kind)).string();
                task.cacheKey = cacheKey(kind, object->meshHash, object->object->worldFromObject, p, job.sigmaT,
                                         object->object->name, job.job.scenePath);
                // Ray casting dominates: samples × rays × BVH depth.
                task.cost = samples * effectiveRays(p) * (1 + std::log2(1.0 + object->object->triangles.size()));
                task.record.jobName = job.job.name;
                task.record.objectName = object->object->name;
                task.record.nodeName = object->object->nodeName;
                task.record.kind = kind;
                task.record.path = task.path;
                task.record.cacheKey = task.cacheKey;
                task.record.meshHash = object->meshHash;
                task.record.repairEnabled = p.repair;
                mTasks.push_back(std::move(task));
            }
        }
    }

    void shardAndSkip() {
        std::vector<double> costs;
        for (const AssetTask& t : mTasks) costs.push_back(t.cost);
        const std::vector<int> shards = assignShards(costs, mOptions.shardCount);
        std::vector<AssetTask> mine;
        for (std::size_t t = 0; t < mTasks.size(); ++t)
            if (shards[t] == mOptions.shardIndex) mine.push_back(std::move(mTasks[t]));
        mTasks = std::move(mine);
        for (AssetTask& t : mTasks) {
            if (mOptions.force || !fs::exists(t.path)) continue;
            try {
                const FieldFileInfo info = readFieldInfo(t.path);
                const auto it = info.header.metadata.extra.find(kCacheKeyMetadata);
                if (it != info.header.metadata.extra.end() && std::holds_alternative<std::string>(it->second) &&
                    std::get<std::string>(it->second) == t.cacheKey) {
                    t.record.status = "skipped";
                    t.record.fileSizeBytes = info.fileSizeBytes;
                    t.record.parametersHash = info.header.metadata.bakeParametersHash;
                    t.record.parametersJson = info.header.metadata.bakeParametersJson;
                    t.record.raysPerSample = info.header.metadata.raysPerSample;
                    t.record.projectionNoise = info.header.metadata.projectionNoise;
                }
            } catch (const Error& e) {
                log(LogLevel::Info, t.path + ": existing file unreadable, rebaking (" + e.what() + ")");
            }
        }
    }

    /// Repairs and measures every object that has an asset to bake; a job
    /// with a bad object fails as a whole, before any of its assets is written.
    void prepareObjects(bool throwOnError) {
        for (AssetTask& t : mTasks) {
            if (t.record.status == "skipped") continue;
            ObjectState& o = *t.object;
            if (o.job->prepareFailed || !o.error.empty()) continue;
            try {
                if (!o.prepared)
                    o.prepared = std::make_unique<PreparedObject>(
                        prepare(*o.job->scene, *o.object, o.job->job.parameters, mCallbacks, mCallbackMutex));
                t.layout = planLayout(t);
                checkMemory(t);
            } catch (const Error& e) {
                if (throwOnError) throw;
                o.error = e.what();
                o.job->prepareFailed = true;
                if (o.job->error.empty()) o.job->error = e.what();
            }
        }
    }

    void checkMemory(const AssetTask& t) const {
        const std::uint64_t budget = mOptions.maxMemoryBytes ? mOptions.maxMemoryBytes : defaultMemoryBudget();
        const PreparedObject& object = *t.object->prepared;
        const std::uint64_t need =
            estimateBakeMemory(t.layout, t.kind, t.object->job->job.parameters.shOrder,
                               object.repaired.triangles.size(), object.repaired.positions.size()) *
            std::uint64_t(mOptions.jobs);
        if (need > budget) {
            char text[160];
            std::snprintf(text, sizeof text, ": %s needs %.2f GiB to bake (%d concurrent), above the memory budget of %.2f GiB (--max-memory)",
                          std::string(toString(t.kind)).c_str(), need / 1073741824.0, mOptions.jobs, budget / 1073741824.0);
            throw Error(t.object->job->scene->sourcePath + ": object \"" + t.object->object->name + "\"" + text);
        }
    }

    /// The shells of one asset (DESIGN.md §4 defaults); throws for a bad layout.
    static ShellLayout planLayout(const AssetTask& t) {
        const PreparedObject& object = *t.object->prepared;
        const BakeParameters& p = t.object->job->job.parameters;
        const std::string where = t.object->job->scene->sourcePath + ": object \"" + t.object->object->name + "\"";
        ShellLayout layout;
        layout.centre = object.centre;
        layout.boundingRadius = object.radius;
        layout.nShells = p.nShells;
        layout.nTheta = p.nTheta;
        layout.nPhi = p.nPhi;
        layout.rMin = p.rMin.value_or(0.2 * object.radius);
        layout.rMax = p.rMax.value_or(t.kind == FieldKind::SourceRadiance
                                          ? srfOuterRadius(object.radius, t.object->job->sigmaT, p.srfCutoff)
                                          : 8 * object.radius);
        if (!(layout.rMin < layout.rMax))
            throw Error(where + ": r_min " + formatNumber(layout.rMin) + " m is not below r_max " +
                        formatNumber(layout.rMax) + " m");
        layout.check(where);
        return layout;
    }

    void bakeAll() {
        mTotalCost = 0;
        for (const AssetTask& t : mTasks)
            if (t.record.status.empty()) mTotalCost += t.cost;
        std::set<std::string> folders;
        for (const AssetTask& t : mTasks) folders.insert(fs::path(t.path).parent_path().string());
        for (const std::string& folder : folders) {
            std::error_code ec;
            fs::create_directories(folder, ec);
            if (ec) throw Error(folder + ": cannot create output folder (" + ec.message() + ")");
            removeStaleTemporaries(folder);
        }
        mStart = Clock::now();
        std::atomic<std::size_t> next{0};
        std::exception_ptr fatal;
        std::mutex fatalMutex;
        auto worker = [&] {
            for (;;) {
                const std::size_t index = next.fetch_add(1);
                if (index >= mTasks.size() || cancelled()) return;
                try {
                    runTask(mTasks[index]);
                } catch (...) {
                    std::lock_guard lock(fatalMutex);
                    if (!fatal) fatal = std::current_exception();
                    return;
                }
            }
        };
        const int workers = std::max(1, std::min<int>(mOptions.jobs, int(mTasks.size())));
        std::vector<std::thread> pool;
        for (int w = 1; w < workers; ++w) pool.emplace_back(worker);
        worker();
        for (std::thread& t : pool) t.join();
        if (fatal) std::rethrow_exception(fatal);
        if (cancelled()) throw Error("bake cancelled: " + std::to_string(mDone.load()) + " of " + std::to_string(mTasks.size()) +
                                     " assets finished; rerun to bake the rest");
    }

    std::vector<AssetTask>& tasks() { return mTasks; }
    bool throwOnAssetError = false;

private:
    void finish(AssetTask& t) {
        const JobState& job = *t.object->job;
        BakeEvent::Type type = BakeEvent::Type::AssetWritten;
        if (t.record.status == "skipped") type = BakeEvent::Type::AssetSkipped;
        if (t.record.status == "failed") type = BakeEvent::Type::AssetFailed;
        ++mDone;
        event(type, job, &t.record);
    }

    void runTask(AssetTask& t) {
        ObjectState& o = *t.object;
        if (t.record.status == "skipped") return finish(t);
        if (o.job->prepareFailed || !o.prepared) {
            t.record.status = "failed";
            t.record.error = o.error.empty() ? "not baked: " + o.job->error : o.error;
            return finish(t);
        }
        try {
            bakeAsset(t);
            t.record.status = "written";
        } catch (const Error& e) {
            if (cancelled()) return;
            if (throwOnAssetError) throw;
            t.record.status = "failed";
            t.record.error = e.what();
            std::lock_guard lock(mCallbackMutex);
            if (o.job->error.empty()) o.job->error = e.what();
        }
        finish(t);
    }

    void bakeAsset(AssetTask& t) {
        const auto assetStart = Clock::now();
        const ObjectState& o = *t.object;
        const PreparedObject& object = *o.prepared;
        const JobState& job = *o.job;
        const BakeParameters& p = job.job.parameters;
        const scene::Scene& scene = *job.scene;
        const bool srf = t.kind == FieldKind::SourceRadiance;
        const std::string where = scene.sourcePath + ": object \"" + o.object->name + "\"";

        Field field;
        field.kind = t.kind;
        field.shOrder = p.shOrder;
        field.layout = t.layout;
        const ShellLayout& layout = field.layout;
        field.allocate();

        scene::RayTracer tracer;
        tracer.addMesh(0, object.worldPositions, object.repaired.triangles);
        tracer.commit();
        ProjectionTarget target;
        target.tracer = &tracer;
        target.positions = object.worldPositions;
        target.triangles = object.repaired.triangles;
        target.centre = object.centre;
        target.radius = object.radius;
        for (std::uint32_t m : object.repaired.triangleMaterials) {
            const scene::Material& material = scene.materials.at(m);
            target.triangleEmission.push_back(material.emission);
            target.triangleDoubleSided.push_back(material.doubleSided ? 1 : 0);
        }

        const PlannedProjection planned =
            planProjection(field, target, p, srf ? job.sigmaT : 0.0, mThreadsPerAsset, mCallbacks.cancel, where);
        log(LogLevel::Detail, t.path + ": estimator " + planned.summary);
        const double samples = double(layout.sampleCount());
        auto onProgress = [&](std::int64_t done) {
            const double fraction = done / samples;
            std::lock_guard lock(mCallbackMutex);
            mAssetFractions[&t] = fraction;
            if (!mCallbacks.progress) return;
            double costDone = 0;
            for (const auto& [task, f] : mAssetFractions) costDone += f * task->cost;
            Progress progress;
            progress.jobName = job.job.name;
            progress.objectName = o.object->name;
            progress.kind = t.kind;
            progress.assetsDone = mDone.load();
            progress.assetCount = int(mTasks.size());
            progress.assetFraction = fraction;
            progress.overallFraction = mTotalCost > 0 ? std::min(1.0, costDone / mTotalCost) : 1.0;
            progress.elapsedSeconds = secondsSince(mStart);
            mCallbacks.progress(progress);
        };
        ProjectionStatistics statistics;
        if (!projectField(field, target, planned.plan, srf ? job.sigmaT : 0.0, mThreadsPerAsset, onProgress,
                          mCallbacks.cancel, statistics))
            throw Error(where + ": bake cancelled before " + t.path + " was written");
        onProgress(std::int64_t(samples));
        if (srf) makeMonochrome(field, target);
        // Monte Carlo: its ray count; the others: the rays they traced, per sample.
        const int rays = planned.plan.method == ProjectionPlan::Method::MonteCarlo
                             ? planned.plan.raysPerSample
                             : int(std::ceil(double(statistics.raysTraced) / samples));
        const double bakeSeconds = secondsSince(assetStart);

        FieldMetadata& meta = field.metadata;
        meta.generator = std::string("haze-bake ") + kHazeVersion;
        meta.sourceFile = scene.sourcePath;
        meta.nodeName = o.object->name;
        meta.sourceMeshHash = o.meshHash;
        meta.bakeParametersJson = parametersJson(t.kind, p, layout, job.sigmaT, rays, planned).dump();
        meta.bakeParametersHash = sha256Hex(meta.bakeParametersJson);
        meta.worldFromObject = o.object->worldFromObject;
        meta.sigmaT = srf ? job.sigmaT : 0.0;
        meta.raysPerSample = rays;
        meta.projectionNoise = statistics.relativeNoise;
        meta.extra[kCacheKeyMetadata] = t.cacheKey;
        if (!srf) {
            // Far field (format/SPEC.md): a sphere whose solid angle matches
            // the mean occlusion of the outermost shell, so the DC term is
            // continuous across r_max.
            const int outer = layout.nShells - 1;
            double occludedSolidAngle = 0;
            for (int j = 0; j < layout.nTheta; ++j)
                for (int k = 0; k < layout.nPhi; ++k)
                    occludedSolidAngle += 4 * M_PI - field.sample(outer, j, k)[0] * kSqrtFourPi;
            occludedSolidAngle = std::clamp(occludedSolidAngle / (layout.nTheta * layout.nPhi), 0.0, 2 * M_PI);
            const double c = 1 - occludedSolidAngle / (2 * M_PI);
            meta.farField = FarField::Cap;
            meta.farFieldRadius = layout.rMax * std::sqrt(std::max(0.0, 1 - c * c));
        }

        if (cancelled()) throw Error(where + ": bake cancelled before " + t.path + " was written");
        const auto writeStart = Clock::now();
        FieldWriteOptions options;
        // Quantised storage asks for float16; the writer keeps float32 for
        // each grid where half rounding alone would break the bound somewhere.
        options.precision = p.halfStorage || p.storageTolerance > 0 ? StoragePrecision::Float16
                                                                    : StoragePrecision::Float32;
        options.relativeTolerance = p.storageTolerance;
        options.scalarSrf = p.scalarSrf;
        writeField(field, t.path, options);

        AssetRecord& record = t.record;
        record.fileSha256 = fileSha256(t.path, record.fileSizeBytes);
        record.parametersHash = meta.bakeParametersHash;
        record.parametersJson = meta.bakeParametersJson;
        record.repair = object.repair;
        record.raysPerSample = rays;
        record.raysTraced = statistics.raysTraced;
        record.projectionNoise = statistics.relativeNoise;
        record.bakeSeconds = bakeSeconds;
        record.writeSeconds = secondsSince(writeStart);
        char text[512];
        std::snprintf(text, sizeof text, "%s: %s, %lld rays in %.2f s (%.1f M rays/s), projection noise %.2e of DC",
                      t.path.c_str(), planned.estimator.c_str(), (long long)record.raysTraced, bakeSeconds,
                      record.raysTraced / std::max(bakeSeconds, 1e-9) * 1e-6, record.projectionNoise);
        log(LogLevel::Info, text);
        if (record.projectionNoise > p.noiseTarget) {
            const bool fixedRays = planned.plan.method == ProjectionPlan::Method::MonteCarlo && p.raysPerSample > 0;
            const bool capped = planned.plan.method == ProjectionPlan::Method::MonteCarlo;
            log(LogLevel::Warning,
                t.path + ": projection noise " + formatNumber(record.projectionNoise) + " of the DC term is above the target " +
                    formatNumber(p.noiseTarget) +
                    (fixedRays ? "; raise --rays"
                               : (capped ? " (the automatic ray count is capped at 65536)"
                                         : " (" + planned.estimator + " reached its finest settings; try --estimator monte-carlo)")));
        }
    }

    RunOptions mOptions;
    const BakeCallbacks& mCallbacks;
    std::mutex mCallbackMutex;
    int mThreadsPerAsset = 1;
    std::vector<std::unique_ptr<ObjectState>> mObjects;
    std::vector<AssetTask> mTasks;
    std::map<const AssetTask*, double> mAssetFractions;
    double mTotalCost = 0;
    std::atomic<int> mDone{0};
    Clock::time_point mStart = Clock::now();
};

Json manifestJson(const std::vector<JobState*>& jobs, const std::vector<AssetTask>& tasks, const RunOptions& options,
                  double totalSeconds, bool batch) {
    Json manifest;
    manifest["generator"] = std::string("haze-bake ") + kHazeVersion;
    manifest["schema_version"] = kJsonSchemaVersion;
    if (options.shardCount > 1) manifest["shard"] = {{"index", options.shardIndex}, {"count", options.shardCount}};
    manifest["jobs"] = Json::array();
    for (const JobState* job : jobs) {
        Json j;
        j["name"] = job->job.name;
        j["scene"] = job->job.scenePath;
        // A scene built in memory by a caller has no file to hash.
        if (fs::is_regular_file(job->job.scenePath)) {
            std::int64_t size = 0;
            j["scene_sha256"] = fileSha256(job->job.scenePath, size);
        }
        j["output"] = batch ? job->job.name : ".";
        j["sigma_t"] = job->sigmaT;
        j["status"] = job->error.empty() ? "ok" : "failed";
        if (!job->error.empty()) j["error"] = job->error;
        j["assets"] = Json::array();
        for (const AssetTask& t : tasks)
            if (t.object->job == job) j["assets"].push_back(Json::parse(assetRecordJson(t.record)));
        manifest["jobs"].push_back(j);
    }
    manifest["total_seconds"] = totalSeconds;
    return manifest;
}

BakeReport report(const std::vector<JobState*>& jobs, const std::vector<AssetTask>& tasks) {
    BakeReport r;
    for (const JobState* job : jobs) {
        JobResult result;
        result.name = job->job.name;
        result.scenePath = job->job.scenePath;
        result.error = job->error;
        result.sigmaT = job->sigmaT;
        for (const AssetTask& t : tasks)
            if (t.object->job == job) {
                result.assets.push_back(t.record);
                r.written += t.record.status == "written";
                r.skipped += t.record.status == "skipped";
                r.failed += t.record.status == "failed";
            }
        if (!job->error.empty() && result.assets.empty()) ++r.failed;
        r.jobs.push_back(std::move(result));
    }
    return r;
}

} // namespace

std::string assetFileName(const std::string& objectName, FieldKind kind) {
    return objectName + "." + std::string(toString(kind)) + ".vdb";
}

std::uint64_t estimateBakeMemory(const ShellLayout& layout, FieldKind kind, int shOrder, std::size_t triangles,
                                 std::size_t vertices) {
    const std::uint64_t samples = layout.sampleCount();
    const std::uint64_t channels = kind == FieldKind::SourceRadiance ? 3 : 1;
    const std::uint64_t coefficients = samples * channels * std::uint64_t(shOrder) * shOrder;
    // float coefficients, twice (the field and the writer's grids), two
    // double noise sums per sample, and the mesh copies plus Embree's BVH
    // (~200 bytes a triangle is generous for Embree 3's high-quality build).
    return coefficients * 4 * 2 + samples * 16 + std::uint64_t(triangles) * 256 + std::uint64_t(vertices) * 64 +
           (64u << 20);
}

std::uint64_t defaultMemoryBudget() {
    const long pages = ::sysconf(_SC_PHYS_PAGES), pageSize = ::sysconf(_SC_PAGE_SIZE);
    if (pages <= 0 || pageSize <= 0) return std::uint64_t(4) << 30;
    return std::uint64_t(pages) * std::uint64_t(pageSize) / 2;
}

std::vector<int> assignShards(const std::vector<double>& costs, int shardCount) {
    if (shardCount < 1) throw Error("assignShards: shard count must be >= 1");
    std::vector<std::size_t> order(costs.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return costs[a] > costs[b]; });
    std::vector<double> load(shardCount, 0.0);
    std::vector<int> shard(costs.size(), 0);
    for (std::size_t i : order) {
        const int target = int(std::min_element(load.begin(), load.end()) - load.begin());
        shard[i] = target;
        load[target] += costs[i];
    }
    return shard;
}

std::string assetRecordJson(const AssetRecord& a) {
    Json j = {{"name", a.objectName},
              {"node", a.nodeName},
              {"kind", std::string(toString(a.kind))},
              {"path", fs::path(a.path).filename().string()},
              {"status", a.status},
              {"cache_key", a.cacheKey},
              {"mesh_hash", a.meshHash}};
    if (a.status == "failed") {
        j["error"] = a.error;
        return j.dump();
    }
    if (!a.fileSha256.empty()) j["file_sha256"] = a.fileSha256;
    j["file_size_bytes"] = a.fileSizeBytes;
    j["parameters_hash"] = a.parametersHash;
    j["parameters"] = a.parametersJson.empty() ? Json::object() : Json::parse(a.parametersJson);
    if (a.status == "written") j["repair"] = repairJson(a.repair, a.repairEnabled);
    j["rays_per_sample"] = a.raysPerSample;
    j["rays_traced"] = a.raysTraced;
    j["projection_noise"] = a.projectionNoise;
    j["bake_seconds"] = a.bakeSeconds;
    j["write_seconds"] = a.writeSeconds;
    return j.dump();
}

std::string eventJson(const BakeEvent& e) {
    Json j;
    switch (e.type) {
    case BakeEvent::Type::JobStarted: j["event"] = "job_started"; break;
    case BakeEvent::Type::JobFailed: j["event"] = "job_failed"; break;
    case BakeEvent::Type::AssetWritten: j["event"] = "asset_written"; break;
    case BakeEvent::Type::AssetSkipped: j["event"] = "asset_skipped"; break;
    case BakeEvent::Type::AssetFailed: j["event"] = "asset_failed"; break;
    }
    j["generator"] = std::string("haze-bake ") + kHazeVersion;
    j["schema_version"] = kJsonSchemaVersion;
    j["job"] = e.jobName;
    j["scene"] = e.scenePath;
    if (!e.error.empty()) j["error"] = e.error;
    if (e.asset) j["asset"] = Json::parse(assetRecordJson(*e.asset));
    return j.dump();
}

BakeReport bake(const scene::Scene& scene, const BakeParameters& parameters, const std::string& outputDirectory,
                const RunOptions& options, const BakeCallbacks& callbacks) {
    const auto start = Clock::now();
    Run run(options, callbacks);
    run.throwOnAssetError = true;
    JobState job;
    job.job.name = fs::path(scene.sourcePath).stem().string();
    job.job.scenePath = scene.sourcePath;
    job.job.outputDirectory = outputDirectory;
    job.job.parameters = parameters;
    job.scene = &scene;
    run.planJob(job);
    run.shardAndSkip();
    run.prepareObjects(/*throwOnError=*/true); // bad input fails before anything is written
    run.event(BakeEvent::Type::JobStarted, job);
    run.bakeAll();
    std::vector<JobState*> jobs = {&job};
    BakeReport r = report(jobs, run.tasks());
    r.totalSeconds = secondsSince(start);
    r.manifestPath = (fs::path(outputDirectory) / (options.shardCount > 1
                                                       ? "manifest.shard-" + std::to_string(options.shardIndex) +
                                                             "-of-" + std::to_string(options.shardCount) + ".json"
                                                       : std::string("manifest.json")))
                         .string();
    fs::create_directories(outputDirectory);
    writeTextFileAtomically(r.manifestPath, manifestJson(jobs, run.tasks(), options, r.totalSeconds, false).dump(2) + "\n");
    return r;
}

BakeReport bakeBatch(const std::vector<BakeJob>& jobs, const std::string& manifestPath, const RunOptions& options,
                     const BakeCallbacks& callbacks) {
    const auto start = Clock::now();
    if (jobs.empty()) throw Error(manifestPath + ": no jobs");
    std::set<std::string> names;
    for (const BakeJob& job : jobs)
        if (!names.insert(job.name).second) throw Error(job.where + ": duplicate job name \"" + job.name + "\"");
    Run run(options, callbacks);
    std::vector<std::unique_ptr<JobState>> states;
    std::vector<JobState*> order;
    for (const BakeJob& job : jobs) {
        auto state = std::make_unique<JobState>();
        state->job = job;
        run.event(BakeEvent::Type::JobStarted, *state);
        try {
            state->ownedScene = scene::loadScene(job.scenePath);
            state->scene = &state->ownedScene;
            run.planJob(*state);
        } catch (const Error& e) {
            state->error = e.what();
            state->failureReported = true;
            run.event(BakeEvent::Type::JobFailed, *state, nullptr, state->error);
        }
        order.push_back(state.get());
        states.push_back(std::move(state));
    }
    run.shardAndSkip();
    run.prepareObjects(/*throwOnError=*/false);
    for (JobState* job : order)
        if (job->prepareFailed && !job->failureReported) {
            job->failureReported = true;
            run.event(BakeEvent::Type::JobFailed, *job, nullptr, job->error);
        }
    run.bakeAll();
    BakeReport r = report(order, run.tasks());
    r.totalSeconds = secondsSince(start);
    r.manifestPath = manifestPath;
    const fs::path folder = fs::path(manifestPath).parent_path();
    if (!folder.empty()) fs::create_directories(folder);
    writeTextFileAtomically(manifestPath, manifestJson(order, run.tasks(), options, r.totalSeconds, true).dump(2) + "\n");
    return r;
}

} // namespace haze::bake
