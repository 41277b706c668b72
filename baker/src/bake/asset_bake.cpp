// Baking one asset: the projection target, the estimator and its settings
// (pilot bakes when automatic, estimator_plan.h), the projection, the one-colour SRF and the OOF's far field,
// the metadata, the file, the record.
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "bake_internal.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/hash.h"
#include "haze/format/scalar_srf.h"
#include "haze/format/sh.h"
#include "haze/format/text.h"
#include "haze/format/version.h"
#include "haze/scene/proxy_fit.h"
#include "haze/scene/ray_tracer.h"
#include "projection.h"

namespace haze::bake::detail {
namespace {

/// The object as the projection sees it, traced by `tracer` (built here).
ProjectionTarget projectionTarget(const PreparedObject& object, const scene::Scene& scene, scene::RayTracer& tracer) {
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
    return target;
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
    int reference = 0;
    const std::optional<std::array<float, 3>> colour = srfColourOfEmission(*emission, reference);
    if (!colour) return;
    const std::vector<float> scalar = srfScalarChannel(field, reference);
    setSrfChannels(field, *colour, scalar.data());
    field.metadata.srfColour = *colour;
}

/// Far field of an OOF (format/SPEC.md §5.2): a sphere whose solid angle
/// matches the mean occlusion of the outermost shell, so the DC term is
/// continuous across r_max.
void setFarFieldCap(Field& field) {
    const ShellLayout& layout = field.layout;
    const int outer = layout.nShells - 1;
    double occludedSolidAngle = 0;
    for (int j = 0; j < layout.nTheta; ++j)
        for (int k = 0; k < layout.nPhi; ++k)
            occludedSolidAngle += 4 * M_PI - field.sample(outer, j, k)[0] * sh::kSqrt4Pi;
    occludedSolidAngle = std::clamp(occludedSolidAngle / (layout.nTheta * layout.nPhi), 0.0, 2 * M_PI);
    const double c = 1 - occludedSolidAngle / (2 * M_PI);
    field.metadata.farField = FarField::Cap;
    field.metadata.farFieldRadius = layout.rMax * std::sqrt(std::max(0.0, 1 - c * c));
}

/// Provenance and bake facts recorded in the asset (format/SPEC.md §6.2).
void setMetadata(Field& field, const AssetTask& t, int rays, const PlannedProjection& planned, double projectionNoise) {
    const ObjectState& o = *t.object;
    const bool srf = t.recipe.kind == FieldKind::SourceRadiance;
    FieldMetadata& meta = field.metadata;
    meta.generator = std::string("haze-bake ") + kHazeVersion;
    meta.sourceFile = o.job->scene->sourcePath;
    meta.nodeName = o.object->name;
    meta.sourceMeshHash = o.meshHash;
    meta.bakeParametersJson = t.recipe.parametersJson(field.layout, rays, planned).dump();
    meta.bakeParametersHash = sha256Hex(meta.bakeParametersJson);
    meta.worldFromObject = o.object->worldFromObject;
    meta.sigmaT = srf ? t.recipe.sigmaT : 0.0;
    meta.raysPerSample = rays;
    meta.projectionNoise = projectionNoise;
    meta.extra[kCacheKeyMetadata] = t.cacheKey;
}

FieldWriteOptions writeOptions(const BakeParameters& p) {
    FieldWriteOptions options;
    // Quantised storage asks for float16; the writer keeps float32 for
    // each grid where half rounding alone would break the bound somewhere.
    options.precision = p.halfStorage || p.storageTolerance > 0 ? StoragePrecision::Float16 : StoragePrecision::Float32;
    options.relativeTolerance = p.storageTolerance;
    options.scalarSrf = p.scalarSrf;
    return options;
}

void logBake(const AssetTask& t, const PlannedProjection& planned, const AssetBakeContext& context) {
    if (!context.log) return;
    const AssetRecord& record = t.record;
    const BakeParameters& p = t.recipe.parameters;
    char text[512];
    std::snprintf(text, sizeof text, "%s: %s, %lld rays in %.2f s (%.1f M rays/s), projection noise %.2e of DC",
                  t.path.c_str(), planned.estimator.c_str(), (long long)record.raysTraced, record.bakeSeconds,
                  record.raysTraced / std::max(record.bakeSeconds, 1e-9) * 1e-6, record.projectionNoise);
    context.log(LogLevel::Info, text);
    if (!record.proxy.empty())
        context.log(record.proxyMissing ? LogLevel::Warning : LogLevel::Info,
                    t.path + ": proxy " + record.proxy +
                        (!record.proxyMissing ? ""
                         : t.recipe.kind == FieldKind::SourceRadiance
                             ? " (renderers use the plain SH path for this light)"
                             : " (its OOF alone stands for this occluder)"));
    if (record.projectionNoise <= p.noiseTarget) return;
    const bool monteCarlo = planned.plan.method == ProjectionPlan::Method::MonteCarlo;
    const std::string remedy = monteCarlo && p.raysPerSample > 0 ? "; raise --rays"
                               : monteCarlo ? " (the automatic ray count is capped at 65536)"
                                            : " (" + planned.estimator +
                                                  " reached its finest settings; try --estimator monte-carlo)";
    context.log(LogLevel::Warning, t.path + ": projection noise " + formatNumber(record.projectionNoise) +
                                       " of the DC term is above the target " + formatNumber(p.noiseTarget) + remedy);
}

} // namespace

void bakeAsset(AssetTask& t, const AssetBakeContext& context) {
    const auto assetStart = Clock::now();
    const ObjectState& o = *t.object;
    const PreparedObject& object = *o.prepared;
    const BakeParameters& p = t.recipe.parameters;
    const bool srf = t.recipe.kind == FieldKind::SourceRadiance;
    const double sigmaT = srf ? t.recipe.sigmaT : 0.0;
    const std::string where = o.job->scene->sourcePath + ": object \"" + o.object->name + "\"";
    auto cancelled = [&] { return context.cancel && context.cancel->load(); };

    Field field;
    field.kind = t.recipe.kind;
    field.shOrder = p.shOrder;
    field.layout = t.layout;
    field.allocate();
    scene::RayTracer tracer;
    const ProjectionTarget target = projectionTarget(object, *o.job->scene, tracer);
    const PlannedProjection planned =
        planProjection(field, target, p, sigmaT, context.threads, context.cancel, where);
    if (context.log) context.log(LogLevel::Detail, t.path + ": estimator " + planned.summary);
    const double samples = double(field.layout.sampleCount());
    auto onProgress = [&](std::int64_t done) {
        if (context.progress) context.progress(double(done) / samples);
    };
    ProjectionStatistics statistics;
    if (!projectField(field, target, planned.plan, sigmaT, context.threads, onProgress, context.cancel, statistics))
        throw Error(where + ": bake cancelled before " + t.path + " was written");
    onProgress(std::int64_t(samples));
    if (srf) makeMonochrome(field, target);
    if (srf && p.proxies) field.metadata.lightProxy = scene::fitLightProxy(object.repaired, o.job->scene->materials);
    // Every OOF, a light's too: an emitter occludes the other lights.
    if (!srf && p.proxies) field.metadata.occluderProxy = scene::fitOccluderProxy(object.repaired);
    // Monte Carlo: its ray count; the others: the rays they traced, per sample.
    const int rays = planned.plan.method == ProjectionPlan::Method::MonteCarlo
                         ? planned.plan.raysPerSample
                         : int(std::ceil(double(statistics.raysTraced) / samples));
    const double bakeSeconds = secondsSince(assetStart);
    setMetadata(field, t, rays, planned, statistics.relativeNoise);
    if (!srf) setFarFieldCap(field);

    if (cancelled()) throw Error(where + ": bake cancelled before " + t.path + " was written");
    const auto writeStart = Clock::now();
    writeField(field, t.path, writeOptions(p));

    AssetRecord& record = t.record;
    record.fileSha256 = fileSha256(t.path, record.fileSizeBytes);
    record.parametersHash = field.metadata.bakeParametersHash;
    record.parametersJson = field.metadata.bakeParametersJson;
    record.repair = object.repair;
    record.raysPerSample = rays;
    record.raysTraced = statistics.raysTraced;
    record.projectionNoise = statistics.relativeNoise;
    record.bakeSeconds = bakeSeconds;
    record.writeSeconds = secondsSince(writeStart);
    if (const std::optional<LightProxy>& proxy = field.metadata.lightProxy) {
        record.proxy = describe(*proxy);
        record.proxyMissing = proxy->shape == LightProxy::Shape::None;
    }
    if (const std::optional<OccluderProxy>& proxy = field.metadata.occluderProxy) {
        record.proxy = describe(*proxy);
        record.proxyMissing = proxy->method == OccluderProxy::Method::None;
    }
    logBake(t, planned, context);
}

} // namespace haze::bake::detail
