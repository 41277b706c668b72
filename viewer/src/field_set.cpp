// FieldSet: matching field assets to scene objects (name, kind, mesh hash,
// σt, the memory budget) and handing them, with each object's pose and
// bounds, to haze::FieldEvaluator (format/), which evaluates them.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <map>
#include <utility>

#include "haze/format/asset_name.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/resources.h"
#include "haze/format/text.h"
#include "haze/view/render.h"

namespace haze::view {

namespace {

std::string describe(FieldKind kind) {
    return kind == FieldKind::SourceRadiance ? "an SRF (source radiance field)" : "an OOF (object occlusion field)";
}

} // namespace

FieldSet::FieldSet(FieldEvaluator evaluator) : mEvaluator(std::move(evaluator)) {}

FieldSet FieldSet::load(const scene::Scene& scene, const std::string& dir, const Options& options) {
    std::vector<NamedField> fields;
    // The budget is checked from the metadata alone, before any coefficient is read.
    std::uint64_t needBytes = 0;
    for (const scene::Object& object : scene.objects)
        for (FieldKind kind : {FieldKind::SourceRadiance, FieldKind::ObjectOcclusion}) {
            const std::string path = assetPath(dir, object.name, kind);
            std::error_code ec;
            if (!std::filesystem::is_regular_file(path, ec)) continue; // reported below
            const FieldFileInfo info = readFieldInfo(path);
            needBytes += std::uint64_t(info.header.layout.sampleCount()) * std::uint64_t(info.header.sampleStride()) * 4;
        }
    const std::uint64_t budget = memoryBudget(options.maxMemoryBytes);
    if (needBytes > budget)
        throw Error(dir + ": the assets need " + formatGiB(needBytes) + " of coefficients in memory, above the memory "
                    "budget of " + formatGiB(budget) + " (--max-memory)");
    for (const scene::Object& object : scene.objects) {
        std::vector<FieldKind> kinds{FieldKind::ObjectOcclusion};
        if (object.isLight(scene.materials)) kinds.insert(kinds.begin(), FieldKind::SourceRadiance);
        for (FieldKind kind : kinds) {
            const std::string path = assetPath(dir, object.name, kind);
            std::error_code ec;
            if (!std::filesystem::is_regular_file(path, ec))
                throw Error(path + ": missing asset for " +
                            (kind == FieldKind::SourceRadiance ? "light \"" : "object \"") + object.name +
                            "\" (" + (kind == FieldKind::SourceRadiance ? "every light needs an SRF"
                                                                         : "every object needs an OOF") +
                            "; bake it with haze-bake)");
            fields.push_back({path, readField(path)});
        }
    }
    return fromFields(scene, std::move(fields), options, dir);
}

FieldSet FieldSet::fromFields(const scene::Scene& scene, std::vector<NamedField> fields, const Options& options,
                              const std::string& dir) {
    std::map<std::string, int> byName;
    std::vector<FieldEvaluator::Object> objects(scene.objects.size());
    for (std::size_t o = 0; o < scene.objects.size(); ++o) {
        FieldEvaluator::Object& slot = objects[o];
        slot.name = scene.objects[o].name;
        slot.worldFromObject = scene.objects[o].worldFromObject;
        slot.bounds = boundsOfPoints(scene::worldPositions(scene.objects[o]));
        byName[scene.objects[o].name] = int(o);
    }
    std::vector<std::uint8_t> haveSrf(objects.size(), 0), haveOof(objects.size(), 0);
    auto warn = [&](const std::string& m) {
        if (options.log) options.log(m);
    };

    for (NamedField& nf : fields) {
        std::string name;
        FieldKind kind = nf.field.kind;
        if (!parseAssetFileName(nf.path, name, kind)) name = nf.field.metadata.nodeName;
        if (nf.field.kind != kind)
            throw Error(nf.path + ": wrong kind: expected " + describe(kind) + " for object \"" + name +
                        "\", the file holds " + describe(nf.field.kind));
        auto it = byName.find(name);
        if (it == byName.end()) {
            warn(nf.path + ": no object named \"" + name + "\" in the scene; asset ignored");
            continue;
        }
        const std::size_t o = std::size_t(it->second);
        const scene::Object& object = scene.objects[o];
        FieldEvaluator::Object& slot = objects[o];
        const bool light = object.isLight(scene.materials);
        if (kind == FieldKind::SourceRadiance && !light) {
            warn(nf.path + ": object \"" + name + "\" is not emissive in the scene; its SRF is ignored");
            continue;
        }
        if (!nf.field.metadata.nodeName.empty() && nf.field.metadata.nodeName != name)
            throw Error(nf.path + ": the asset was baked for object \"" + nf.field.metadata.nodeName +
                        "\", not \"" + name + "\"");
        const std::string hash = scene::meshHash(object, scene.materials);
        if (nf.field.metadata.sourceMeshHash != hash)
            throw Error(nf.path + ": stale asset for object \"" + name + "\": mesh changed since the bake (hash " +
                        (nf.field.metadata.sourceMeshHash.empty() ? std::string("<none>")
                                                                  : nf.field.metadata.sourceMeshHash) +
                        " != " + hash + "); rebake it");
        if (kind == FieldKind::SourceRadiance) {
            const double baked = nf.field.metadata.sigmaT, wanted = options.sigmaT;
            if (std::abs(baked - wanted) > 1e-6 * std::max(std::abs(wanted), 1e-6)) {
                const std::string message = nf.path + ": light \"" + name + "\" was baked with sigma_t = " +
                                            formatNumber(baked, 9) + " 1/m but the render uses sigma_t = " +
                                            formatNumber(wanted, 9) + " 1/m";
                if (!options.allowSigmaMismatch)
                    throw Error(message + "; rebake it or pass --allow-sigma-mismatch");
                warn(message + " (allowed: the attenuation inside the SRF is wrong)");
            }
        }
        const bool srf = kind == FieldKind::SourceRadiance;
        std::uint8_t& have = srf ? haveSrf[o] : haveOof[o];
        std::string& label = srf ? slot.srfLabel : slot.oofLabel;
        if (have) throw Error(nf.path + ": duplicate asset for object \"" + name + "\" (also " + label + ")");
        have = 1;
        label = nf.path;
        if (srf)
            slot.srf = std::move(nf.field);
        else
            slot.oof = std::move(nf.field);
    }

    for (std::size_t o = 0; o < scene.objects.size(); ++o) {
        const scene::Object& object = scene.objects[o];
        const bool light = object.isLight(scene.materials);
        if (light && !haveSrf[o])
            throw Error(assetPath(dir, object.name, FieldKind::SourceRadiance) + ": missing asset for light \"" +
                        object.name + "\" (every light needs an SRF; bake it with haze-bake)");
        if (!haveOof[o])
            throw Error(assetPath(dir, object.name, FieldKind::ObjectOcclusion) + ": missing asset for object \"" +
                        object.name + "\" (every object needs an OOF; bake it with haze-bake)");
    }
    return FieldSet(FieldEvaluator(std::move(objects)));
}


} // namespace haze::view
