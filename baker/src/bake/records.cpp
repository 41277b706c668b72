// What a bake records: the cache key and the parameters of each asset (two
// views of one AssetRecipe), manifest.json, the --json events, the report.
#include <fstream>

#include "bake_internal.h"
#include "haze/format/error.h"
#include "haze/format/hash.h"
#include "haze/format/version.h"

namespace haze::bake::detail {
namespace {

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

} // namespace

// Derived layout numbers are included so the record is complete.
Json AssetRecipe::parametersJson(const ShellLayout& layout, int rays, const PlannedProjection& planned) const {
    const BakeParameters& p = parameters;
    Json j;
    // The newest format the asset may be written in (an SRF of one colour is
    // 2.0 unless scalar_srf is off), so both settings have their own cache key.
    j["format_version"] = std::to_string(p.scalarSrf ? kFieldFormatMajorScalarSrf : kFieldFormatMajorInitial) + "." +
                          std::to_string(p.proxies ? kFieldFormatMinorProxies : kFieldFormatMinorInitial);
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
    j["seed"] = p.seed;
    if (kind == FieldKind::SourceRadiance) {
        j["sigma_t"] = sigmaT;
        j["srf_cutoff"] = p.srfCutoff;
    }
    return j;
}

std::string AssetRecipe::cacheKey() const {
    const BakeParameters& p = parameters;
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
    j["proxies"] = p.proxies;
    j["half"] = p.halfStorage;
    j["storage_tolerance"] = p.storageTolerance;
    if (kind == FieldKind::SourceRadiance) {
        j["sigma_t"] = sigmaT;
        j["srf_cutoff"] = p.srfCutoff;
        j["scalar_srf"] = p.scalarSrf;
    }
    // Assets baked before the estimator choice, by another estimator or with
    // another seed have other bytes: a new key rebakes them.
    j["estimator"] = toString(p.estimator);
    j["seed"] = p.seed;
    // OOFs baked with proxies on before occluder proxies were fitted carry none.
    if (kind == FieldKind::ObjectOcclusion && p.proxies) j["occluder_proxy"] = true;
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

} // namespace haze::bake::detail

namespace haze::bake {

using detail::Json;
using detail::repairJson;
namespace fs = std::filesystem;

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
    if (!a.proxy.empty()) j["proxy"] = a.proxy;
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

} // namespace haze::bake
