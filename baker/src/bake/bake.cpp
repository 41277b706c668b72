#include "haze/bake/bake.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <thread>

#include <nlohmann/json.hpp>

#include "haze/format/atomic_file.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/hash.h"
#include "haze/format/sh.h"
#include "haze/format/version.h"
#include "haze/scene/ray_tracer.h"
#include "projection.h"

namespace haze::bake {
namespace {

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point start) {
    return std::chrono::duration<double>(Clock::now() - start).count();
}

void checkRange(const char* name, double value, double lo, double hi) {
    if (!(value >= lo && value <= hi)) {
        char text[256];
        std::snprintf(text, sizeof text, "bake parameters: %s: must be %g..%g (got %g)", name, lo, hi, value);
        throw Error(text);
    }
}

void checkParameters(const BakeParameters& p) {
    checkRange("n_shells", p.nShells, 2, 1024);
    checkRange("n_theta", p.nTheta, 1, 1024);
    checkRange("n_phi", p.nPhi, 1, 2048);
    checkRange("sh_order", p.shOrder, 2, sh::kMaxOrder);
    if (p.raysPerSample != 0) checkRange("rays_per_sample", p.raysPerSample, 16, 1 << 22);
    checkRange("srf_cutoff", p.srfCutoff, 1e-9, 0.5);
    checkRange("threads", p.threads, 0, 1024);
    if (p.sigmaT) checkRange("sigma_t", *p.sigmaT, 0, 1e6);
    if (p.rMin) checkRange("r_min", *p.rMin, 1e-9, 1e9);
    if (p.rMax) checkRange("r_max", *p.rMax, 1e-9, 1e9);
    if (p.rMin && p.rMax && !(*p.rMin < *p.rMax))
        throw Error("bake parameters: r_min must be smaller than r_max (got " + std::to_string(*p.rMin) + " and " +
                    std::to_string(*p.rMax) + ")");
}

/// One object ready to bake: repaired, in world space, with its bounds.
struct PreparedObject {
    const scene::Object* source = nullptr;
    scene::Object repaired;
    scene::RepairReport repair;
    std::vector<Vec3> worldPositions;
    Vec3 centre;
    double radius = 0;
    double emissiveArea = 0;
    bool isLight = false;
    std::string meshHash;
};

double triangleArea(const Vec3& a, const Vec3& b, const Vec3& c) { return 0.5 * length(cross(b - a, c - a)); }

PreparedObject prepare(const scene::Scene& scene, const scene::Object& object, const BakeParameters& parameters,
                       const BakeCallbacks& callbacks) {
    const std::string where = scene.sourcePath + ": object \"" + object.name + "\"";
    PreparedObject prepared;
    prepared.source = &object;
    prepared.meshHash = scene::meshHash(object, scene.materials);
    prepared.repaired = object;
    if (parameters.repair) prepared.repair = scene::repairObject(prepared.repaired, scene.sourcePath);
    const scene::Object& mesh = prepared.repaired;
    prepared.isLight = mesh.isLight(scene.materials);
    prepared.worldPositions = scene::worldPositions(mesh);

    // Area-weighted centroid of the surface (DESIGN.md §4).
    double area = 0;
    Vec3 weighted;
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
        const auto& tri = mesh.triangles[t];
        const Vec3 &a = prepared.worldPositions[tri[0]], &b = prepared.worldPositions[tri[1]],
                   &c = prepared.worldPositions[tri[2]];
        const double triArea = triangleArea(a, b, c);
        area += triArea;
        weighted += (a + b + c) * (triArea / 3);
        const std::uint32_t m = mesh.triangleMaterials[t];
        if (m < scene.materials.size() && scene.materials[m].isEmissive()) prepared.emissiveArea += triArea;
    }
    if (prepared.isLight && !(prepared.emissiveArea > 0))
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
        callbacks.log(r.anyChange() ? LogLevel::Info : LogLevel::Detail, text);
        if (prepared.isLight && r.orientationChanged)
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

struct AssetPlan {
    const PreparedObject* object = nullptr;
    FieldKind kind = FieldKind::ObjectOcclusion;
    ShellLayout layout;
    double cost = 0;
};

nlohmann::json parametersJson(const AssetPlan& plan, const BakeParameters& p, int rays, double sigmaT) {
    nlohmann::json j;
    j["format_version"] = std::to_string(kFieldFormatMajor) + "." + std::to_string(kFieldFormatMinor);
    j["kind"] = std::string(toString(plan.kind));
    j["sh_order"] = p.shOrder;
    j["n_shells"] = plan.layout.nShells;
    j["n_theta"] = plan.layout.nTheta;
    j["n_phi"] = plan.layout.nPhi;
    j["r_min"] = plan.layout.rMin;
    j["r_max"] = plan.layout.rMax;
    j["rays_per_sample"] = rays;
    j["repair"] = p.repair;
    j["storage"] = p.halfStorage ? "float16" : "float32";
    j["direction_set"] = "spherical-fibonacci-bounding-cone";
    if (plan.kind == FieldKind::SourceRadiance) {
        j["sigma_t"] = sigmaT;
        j["srf_cutoff"] = p.srfCutoff;
    }
    return j;
}

std::string fileSha256(const std::string& path, std::int64_t& size) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error(path + ": cannot read back the written asset");
    Sha256 hash;
    char buffer[1 << 16];
    size = 0;
    while (in) {
        in.read(buffer, sizeof buffer);
        hash.update(buffer, static_cast<std::size_t>(in.gcount()));
        size += in.gcount();
    }
    return hash.hexDigest();
}

nlohmann::json repairJson(const scene::RepairReport& r, bool enabled) {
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

std::string assetFileName(const std::string& objectName, FieldKind kind) {
    return objectName + "." + std::string(toString(kind)) + ".vdb";
}

nlohmann::json recordJson(const AssetRecord& a);

BakeReport bake(const scene::Scene& scene, const BakeParameters& parameters, const std::string& outputDirectory,
                const BakeCallbacks& callbacks) {
    const auto start = Clock::now();
    checkParameters(parameters);
    if (scene.objects.empty()) throw Error(scene.sourcePath + ": no objects to bake");

    // Select objects.
    std::vector<const scene::Object*> selected;
    {
        std::set<std::string> wanted(parameters.only.begin(), parameters.only.end());
        for (const scene::Object& object : scene.objects)
            if (wanted.empty() || wanted.count(object.name)) selected.push_back(&object);
        for (const std::string& name : wanted) {
            bool found = false;
            for (const scene::Object& object : scene.objects) found = found || object.name == name;
            if (!found) {
                std::string names;
                for (const scene::Object& object : scene.objects) names += (names.empty() ? "" : ", ") + object.name;
                throw Error(scene.sourcePath + ": --only " + name + ": no such object (objects: " + names + ")");
            }
        }
    }

    // Everything is checked before the first asset is written.
    std::vector<PreparedObject> prepared;
    prepared.reserve(selected.size());
    for (const scene::Object* object : selected) prepared.push_back(prepare(scene, *object, parameters, callbacks));
    const bool anyLight = std::any_of(prepared.begin(), prepared.end(), [](const PreparedObject& p) { return p.isLight; });
    double sigmaT = 0;
    if (parameters.sigmaT)
        sigmaT = *parameters.sigmaT;
    else if (scene.medium.sigmaT)
        sigmaT = *scene.medium.sigmaT;
    else if (anyLight)
        throw Error(scene.sourcePath +
                    ": no extinction for the lights' SRFs: pass --sigma-t or set scene.extras.haze.medium.sigma_t");
    if (!(sigmaT >= 0) || !std::isfinite(sigmaT))
        throw Error(scene.sourcePath + ": scene.extras.haze.medium.sigma_t: must be a finite number >= 0");
    const int rays = parameters.raysPerSample > 0 ? parameters.raysPerSample : kDefaultRaysPerSample;
    // Even and odd rays form the two halves of the noise estimate.
    const int raysEven = rays + (rays & 1);

    std::vector<AssetPlan> plans;
    for (const PreparedObject& object : prepared) {
        for (FieldKind kind : {FieldKind::SourceRadiance, FieldKind::ObjectOcclusion}) {
            if (kind == FieldKind::SourceRadiance && !object.isLight) continue;
            AssetPlan plan;
            plan.object = &object;
            plan.kind = kind;
            ShellLayout& layout = plan.layout;
            layout.centre = object.centre;
            layout.boundingRadius = object.radius;
            layout.nShells = parameters.nShells;
            layout.nTheta = parameters.nTheta;
            layout.nPhi = parameters.nPhi;
            layout.rMin = parameters.rMin.value_or(0.2 * object.radius);
            layout.rMax = parameters.rMax.value_or(kind == FieldKind::SourceRadiance
                                                       ? srfOuterRadius(object.radius, sigmaT, parameters.srfCutoff)
                                                       : 8 * object.radius);
            if (!(layout.rMin < layout.rMax))
                throw Error(scene.sourcePath + ": object \"" + object.source->name + "\": r_min " +
                            std::to_string(layout.rMin) + " m is not below r_max " + std::to_string(layout.rMax) +
                            " m");
            layout.check(scene.sourcePath + ": object \"" + object.source->name + "\"");
            plan.cost = double(layout.sampleCount()) * raysEven;
            plans.push_back(plan);
        }
    }
    double totalCost = 0;
    for (const AssetPlan& plan : plans) totalCost += plan.cost;

    std::error_code ec;
    std::filesystem::create_directories(outputDirectory, ec);
    if (ec) throw Error(outputDirectory + ": cannot create output folder (" + ec.message() + ")");

    const int threads = parameters.threads > 0 ? parameters.threads
                                               : std::max(1u, std::thread::hardware_concurrency());
    BakeReport report;
    double costDone = 0;
    for (std::size_t a = 0; a < plans.size(); ++a) {
        const AssetPlan& plan = plans[a];
        const PreparedObject& object = *plan.object;
        const auto assetStart = Clock::now();

        scene::RayTracer tracer;
        tracer.addMesh(0, object.worldPositions, object.repaired.triangles);
        tracer.commit();
        ProjectionTarget target;
        target.tracer = &tracer;
        target.centre = object.centre;
        target.radius = object.radius;
        for (std::uint32_t m : object.repaired.triangleMaterials) {
            const scene::Material& material = scene.materials.at(m);
            target.triangleEmission.push_back(material.emission);
            target.triangleDoubleSided.push_back(material.doubleSided ? 1 : 0);
        }

        Field field;
        field.kind = plan.kind;
        field.shOrder = parameters.shOrder;
        field.layout = plan.layout;
        field.allocate();

        Progress progress;
        progress.objectName = object.source->name;
        progress.kind = plan.kind;
        progress.assetIndex = int(a);
        progress.assetCount = int(plans.size());
        const double samples = double(plan.layout.sampleCount());
        auto onProgress = [&](std::int64_t done) {
            if (!callbacks.progress) return;
            progress.assetFraction = done / samples;
            progress.overallFraction = (costDone + progress.assetFraction * plan.cost) / totalCost;
            progress.elapsedSeconds = secondsSince(start);
            callbacks.progress(progress);
        };
        ProjectionStatistics statistics;
        const bool srf = plan.kind == FieldKind::SourceRadiance;
        if (!projectField(field, target, raysEven, srf ? sigmaT : 0.0, threads, onProgress, callbacks.cancel,
                          statistics))
            throw Error(scene.sourcePath + ": bake cancelled before object \"" + object.source->name + "\" (" +
                        std::string(toString(plan.kind)) + ") was written");
        onProgress(std::int64_t(samples));
        const double bakeSeconds = secondsSince(assetStart);

        FieldMetadata& meta = field.metadata;
        meta.generator = std::string("haze-bake ") + kHazeVersion;
        meta.sourceFile = scene.sourcePath;
        meta.nodeName = object.source->name;
        meta.sourceMeshHash = object.meshHash;
        const nlohmann::json parametersDoc = parametersJson(plan, parameters, raysEven, sigmaT);
        meta.bakeParametersJson = parametersDoc.dump();
        meta.bakeParametersHash = sha256Hex(meta.bakeParametersJson);
        meta.worldFromObject = object.source->worldFromObject;
        meta.sigmaT = srf ? sigmaT : 0.0;
        meta.raysPerSample = raysEven;
        meta.projectionNoise = statistics.relativeNoise;
        if (!srf) {
            // Far field (format/SPEC.md): a sphere whose solid angle matches
            // the mean occlusion of the outermost shell, so the DC term is
            // continuous across r_max.
            const int outer = plan.layout.nShells - 1;
            double occludedSolidAngle = 0;
            for (int j = 0; j < plan.layout.nTheta; ++j)
                for (int k = 0; k < plan.layout.nPhi; ++k)
                    occludedSolidAngle += 4 * M_PI - field.sample(outer, j, k)[0] * 3.5449077018110320546;
            occludedSolidAngle = std::clamp(occludedSolidAngle / (plan.layout.nTheta * plan.layout.nPhi), 0.0,
                                            2 * M_PI);
            const double c = 1 - occludedSolidAngle / (2 * M_PI);
            meta.farField = FarField::Cap;
            meta.farFieldRadius = plan.layout.rMax * std::sqrt(std::max(0.0, 1 - c * c));
        }

        const std::string path = (std::filesystem::path(outputDirectory) / assetFileName(object.source->name, plan.kind)).string();
        const auto writeStart = Clock::now();
        FieldWriteOptions options;
        options.precision = parameters.halfStorage ? StoragePrecision::Float16 : StoragePrecision::Float32;
        if (callbacks.cancel && callbacks.cancel->load())
            throw Error(scene.sourcePath + ": bake cancelled before " + path + " was written");
        writeField(field, path, options);

        AssetRecord record;
        record.objectName = object.source->name;
        record.nodeName = object.source->nodeName;
        record.kind = plan.kind;
        record.path = path;
        record.fileSha256 = fileSha256(path, record.fileSizeBytes);
        record.meshHash = object.meshHash;
        record.parametersHash = meta.bakeParametersHash;
        record.parametersJson = meta.bakeParametersJson;
        record.repairEnabled = parameters.repair;
        record.repair = object.repair;
        record.raysPerSample = raysEven;
        record.raysTraced = statistics.raysTraced;
        record.projectionNoise = statistics.relativeNoise;
        record.bakeSeconds = bakeSeconds;
        record.writeSeconds = secondsSince(writeStart);
        report.assets.push_back(record);
        costDone += plan.cost;
        if (callbacks.log) {
            char text[512];
            std::snprintf(text, sizeof text, "%s: %lld rays in %.2f s (%.1f M rays/s), projection noise %.2e of DC",
                          path.c_str(), (long long)record.raysTraced, bakeSeconds,
                          record.raysTraced / std::max(bakeSeconds, 1e-9) * 1e-6, record.projectionNoise);
            callbacks.log(LogLevel::Info, text);
            if (record.projectionNoise > 1e-3)
                callbacks.log(LogLevel::Warning, path + ": projection noise above 1e-3 of the DC term; raise --rays");
        }
        if (callbacks.assetWritten) callbacks.assetWritten(record);
    }

    // The manifest is written last, atomically: a folder with a manifest is complete.
    nlohmann::json manifest;
    manifest["generator"] = std::string("haze-bake ") + kHazeVersion;
    manifest["schema_version"] = kJsonSchemaVersion;
    manifest["scene"] = scene.sourcePath;
    // A scene built in memory by a caller has no file to hash.
    if (std::filesystem::is_regular_file(scene.sourcePath)) {
        std::int64_t size = 0;
        manifest["scene_sha256"] = fileSha256(scene.sourcePath, size);
    }
    manifest["sigma_t"] = sigmaT;
    manifest["assets"] = nlohmann::json::array();
    for (const AssetRecord& record : report.assets) manifest["assets"].push_back(recordJson(record));
    report.totalSeconds = secondsSince(start);
    manifest["total_seconds"] = report.totalSeconds;
    report.manifestPath = (std::filesystem::path(outputDirectory) / "manifest.json").string();
    writeTextFileAtomically(report.manifestPath, manifest.dump(2) + "\n");
    return report;
}

nlohmann::json recordJson(const AssetRecord& a) {
    return {{"name", a.objectName},
            {"node", a.nodeName},
            {"kind", std::string(toString(a.kind))},
            {"path", std::filesystem::path(a.path).filename().string()},
            {"file_sha256", a.fileSha256},
            {"file_size_bytes", a.fileSizeBytes},
            {"mesh_hash", a.meshHash},
            {"parameters_hash", a.parametersHash},
            {"parameters", nlohmann::json::parse(a.parametersJson)},
            {"repair", repairJson(a.repair, a.repairEnabled)},
            {"rays_per_sample", a.raysPerSample},
            {"rays_traced", a.raysTraced},
            {"projection_noise", a.projectionNoise},
            {"bake_seconds", a.bakeSeconds},
            {"write_seconds", a.writeSeconds}};
}

std::string assetRecordJson(const AssetRecord& record) { return recordJson(record).dump(); }

} // namespace haze::bake
