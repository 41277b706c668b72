#pragma once
// Helpers of the viewer tests that bake a scene in-process and measure the
// fields against the reference: the assets of a bake, the FieldSet of a
// scene's objects among them, the airlight error, and a two-seed reference.

#include <filesystem>
#include <string>
#include <vector>

#include "haze/bake/bake.h"
#include "haze/format/asset_name.h"
#include "haze/format/field_io.h"
#include "haze/view/compare.h"
#include "haze/view/render.h"

namespace haze::test {

/// Bakes `s` with `parameters` into `dir` (2 threads; unchanged assets are
/// kept by the bake's key) and reads every SRF and OOF it holds for the
/// objects of `s`.
inline std::vector<view::NamedField> bakeAssets(const scene::Scene& s, const bake::BakeParameters& parameters,
                                          const std::filesystem::path& dir) {
    bake::RunOptions options;
    options.threads = 2;
    bake::bake(s, parameters, dir.string(), options);
    std::vector<view::NamedField> out;
    for (const scene::Object& object : s.objects)
        for (FieldKind kind : {FieldKind::SourceRadiance, FieldKind::ObjectOcclusion}) {
            const std::filesystem::path file = dir / haze::assetFileName(object.name, kind);
            if (std::filesystem::exists(file)) out.push_back({file.string(), haze::readField(file.string())});
        }
    return out;
}

/// The assets of the objects of `s` among `all`, matched to `s`.
inline view::FieldSet fieldsOf(const scene::Scene& s, const std::vector<view::NamedField>& all, double sigmaT) {
    std::vector<view::NamedField> fields;
    for (const view::NamedField& f : all)
        for (const scene::Object& object : s.objects)
            if (f.field.metadata.nodeName == object.name) fields.push_back(f);
    view::FieldSet::Options options;
    options.sigmaT = sigmaT;
    return view::FieldSet::fromFields(s, std::move(fields), options);
}

/// Relative RMSE of `layer` of `a` against `b` (compareImages).
inline double relativeRmse(const view::Image& a, const view::Image& b, const std::string& layer = "airlight") {
    view::CompareOptions options;
    options.layers = {layer};
    return view::compareImages(a, b, options, "fields", "reference").find(layer)->relativeRmse;
}

/// The mean of two reference renders (seeds 1 and 2) and its relative
/// airlight noise, 0.5 × RMSE(seed 1, seed 2): the mean has half the
/// variance of one render, their difference twice it.
struct Reference {
    view::Image image, first, second;
    double noise = 0;
};
inline Reference referenceMean(const scene::Scene& s, view::RenderSettings r) {
    Reference out;
    r.method = view::RenderMethod::Reference;
    r.seed = 1;
    out.first = view::renderReference(s, r);
    r.seed = 2;
    out.second = view::renderReference(s, r);
    out.image = out.first;
    for (view::Layer& layer : out.image.layers) {
        const view::Layer* other = out.second.find(layer.name);
        for (std::size_t i = 0; i < layer.pixels.size(); ++i)
            layer.pixels[i] = 0.5f * (layer.pixels[i] + other->pixels[i]);
    }
    out.noise = 0.5 * relativeRmse(out.first, out.second);
    return out;
}

} // namespace haze::test
