// A bake run: jobs → objects → assets; shards, cache hits, concurrency
// (one haze::parallelFor over the assets), then the records. The pieces are
// preparation.cpp, asset_bake.cpp and records.cpp (bake_internal.h).
#include "haze/bake/bake.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "bake_internal.h"
#include "haze/bake/job_manifest.h"
#include "haze/format/asset_name.h"
#include "haze/format/atomic_file.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/parallel.h"
#include "haze/format/resources.h"
#include "haze/format/text.h"

namespace haze::bake {
namespace {

using namespace detail;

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
        mThreadsPerAsset = std::max(1, resolveThreadCount(options.threads) / options.jobs);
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
                task.recipe = {kind, p, job.sigmaT, object->meshHash, object->object->name, job.job.scenePath,
                               object->object->worldFromObject};
                task.path = assetPath(job.job.outputDirectory, object->object->name, kind);
                task.cacheKey = task.recipe.cacheKey();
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
                    o.prepared = std::make_unique<PreparedObject>(prepareObject(
                        *o.job->scene, *o.object, o.job->job.parameters,
                        [this](LogLevel level, const std::string& message) { log(level, message); }));
                t.layout = planLayout(*o.prepared, o.job->job.parameters, t.recipe.kind, o.job->sigmaT,
                                      o.job->scene->sourcePath + ": object \"" + o.object->name + "\"");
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
        const std::uint64_t budget = memoryBudget(mOptions.maxMemoryBytes);
        const PreparedObject& object = *t.object->prepared;
        const std::uint64_t need =
            estimateBakeMemory(t.layout, t.recipe.kind, t.object->job->job.parameters.shOrder,
                               object.repaired.triangles.size(), object.repaired.positions.size()) *
            std::uint64_t(mOptions.jobs);
        if (need > budget)
            throw Error(t.object->job->scene->sourcePath + ": object \"" + t.object->object->name + "\": " +
                        std::string(toString(t.recipe.kind)) + " needs " + formatGiB(need) + " to bake (" +
                        std::to_string(mOptions.jobs) + " concurrent), above the memory budget of " +
                        formatGiB(budget) + " (--max-memory)");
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
        // `jobs` assets at once; each asset's projection shares the threads.
        ParallelOptions parallel;
        parallel.threads = mOptions.jobs;
        parallel.cancel = mCallbacks.cancel;
        parallelFor(mTasks.size(), parallel, [&](std::size_t begin, std::size_t end, int) {
            for (std::size_t t = begin; t < end; ++t) runTask(mTasks[t]);
        });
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
            bakeAsset(t, contextFor(t));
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

    /// The run's side of one asset's bake: its progress in the run's
    /// progress, its log lines under the callback lock.
    AssetBakeContext contextFor(const AssetTask& t) {
        AssetBakeContext context;
        context.threads = mThreadsPerAsset;
        context.cancel = mCallbacks.cancel;
        context.log = [this](LogLevel level, const std::string& message) { log(level, message); };
        context.progress = [this, &t](double fraction) {
            std::lock_guard lock(mCallbackMutex);
            mAssetFractions[&t] = fraction;
            if (!mCallbacks.progress) return;
            double costDone = 0;
            for (const auto& [task, f] : mAssetFractions) costDone += f * task->cost;
            Progress progress;
            progress.jobName = t.object->job->job.name;
            progress.objectName = t.object->object->name;
            progress.kind = t.recipe.kind;
            progress.assetsDone = mDone.load();
            progress.assetCount = int(mTasks.size());
            progress.assetFraction = fraction;
            progress.overallFraction = mTotalCost > 0 ? std::min(1.0, costDone / mTotalCost) : 1.0;
            progress.elapsedSeconds = secondsSince(mStart);
            mCallbacks.progress(progress);
        };
        return context;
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

} // namespace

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
