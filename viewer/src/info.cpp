// `haze-view info`: builds the report from readFieldInfo (metadata and grid
// descriptors) and, unless metadata-only, readField (statistics, data checks).
#include "haze/view/info.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <variant>
#include <sstream>

#include <nlohmann/json.hpp>

#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/proxy.h"
#include "haze/format/sh.h"
#include "haze/format/version.h"

namespace haze::view {
namespace {

using Json = nlohmann::ordered_json; // keeps "generator" and "schema_version" first

struct Statistics {
    std::vector<std::vector<double>> bandEnergy; // [band][channel]: mean over samples of Σ_m c²
    std::vector<std::vector<double>> minimum, maximum; // [coefficient][channel]
};

Statistics computeStatistics(const Field& f) {
    const int order = f.shOrder, channels = f.channelCount(), nCoeff = f.coefficientCount();
    Statistics s;
    s.bandEnergy.assign(std::size_t(order), std::vector<double>(std::size_t(channels), 0.0));
    s.minimum.assign(std::size_t(nCoeff), std::vector<double>(std::size_t(channels), std::numeric_limits<double>::infinity()));
    s.maximum.assign(std::size_t(nCoeff), std::vector<double>(std::size_t(channels), -std::numeric_limits<double>::infinity()));
    const std::size_t samples = f.layout.sampleCount();
    for (std::size_t n = 0; n < samples; ++n) {
        const float* sample = f.coefficients.data() + n * std::size_t(f.sampleStride());
        for (int c = 0; c < channels; ++c)
            for (int i = 0; i < nCoeff; ++i) {
                const double v = sample[c * nCoeff + i];
                s.bandEnergy[std::size_t(sh::bandOf(i))][std::size_t(c)] += v * v;
                s.minimum[std::size_t(i)][std::size_t(c)] = std::min(s.minimum[std::size_t(i)][std::size_t(c)], v);
                s.maximum[std::size_t(i)][std::size_t(c)] = std::max(s.maximum[std::size_t(i)][std::size_t(c)], v);
            }
    }
    for (auto& band : s.bandEnergy)
        for (double& e : band) e /= double(samples);
    return s;
}

Json extraToJson(const MetadataValue& value) {
    return std::visit(
        [](const auto& v) -> Json {
            using T = std::decay_t<decltype(v)>;
            if constexpr (std::is_same_v<T, Vec3>) return Json::array({v.x, v.y, v.z});
            else return Json(v);
        },
        value);
}

std::string storageOf(const FieldFileInfo& info) {
    const auto half = std::count_if(info.grids.begin(), info.grids.end(), [](const GridInfo& g) { return g.savedAsHalf; });
    return half == 0 ? "float32" : (std::size_t(half) == info.grids.size() ? "float16" : "mixed");
}

/// " (k of N grids float16)" for a file that mixes precisions (format/SPEC.md §6.5).
std::string halfGridCount(const FieldFileInfo& info) {
    const auto half = std::count_if(info.grids.begin(), info.grids.end(), [](const GridInfo& g) { return g.savedAsHalf; });
    if (half == 0 || std::size_t(half) == info.grids.size()) return "";
    return " (" + std::to_string(half) + " of " + std::to_string(info.grids.size()) + " grids float16)";
}

Json toJson(const FieldFileInfo& info, const Statistics* stats, bool valid, const std::vector<ValidationIssue>& issues,
            bool dataChecked) {
    const Field& f = info.header;
    const ShellLayout& g = f.layout;
    const FieldMetadata& m = f.metadata;
    Json j;
    j["generator"] = std::string("haze-view ") + kHazeVersion;
    j["schema_version"] = kJsonSchemaVersion;
    j["path"] = info.path;
    j["file_size_bytes"] = info.fileSizeBytes;
    j["format"] = {{"name", kFieldFormatName}, {"version_major", info.versionMajor}, {"version_minor", info.versionMinor}};
    j["kind"] = std::string(toString(f.kind));
    j["sh_order"] = f.shOrder;
    j["coefficient_count"] = f.coefficientCount();
    j["channels"] = f.channelCount();
    j["storage"] = storageOf(info);
    j["quantization_tolerance"] = f.metadata.quantizationTolerance;
    j["compression"] = info.compression;
    if (f.metadata.srfColour) {
        const std::array<float, 3>& c = *f.metadata.srfColour;
        j["srf_colour"] = {c[0], c[1], c[2]};
    }
    j["layout"] = {{"centre", {g.centre.x, g.centre.y, g.centre.z}},
                   {"bounding_radius", g.boundingRadius},
                   {"n_shells", g.nShells},
                   {"n_theta", g.nTheta},
                   {"n_phi", g.nPhi},
                   {"r_min", g.rMin},
                   {"r_max", g.rMax},
                   {"radial_spacing", "geometric"},
                   {"polar_axis", "+Y"},
                   {"azimuth_zero", "+Z"},
                   {"sample_count", g.sampleCount()}};
    const auto matrix = m.worldFromObject.toMatrix4();
    j["provenance"] = {{"generator", m.generator},
                       {"source_file", m.sourceFile},
                       {"node_name", m.nodeName},
                       {"source_mesh_hash", m.sourceMeshHash},
                       {"bake_parameters_hash", m.bakeParametersHash},
                       {"bake_parameters", m.bakeParametersJson},
                       {"world_from_object", Json(std::vector<double>(matrix.begin(), matrix.end()))},
                       {"sigma_t", m.sigmaT},
                       {"rays_per_sample", m.raysPerSample},
                       {"projection_noise", m.projectionNoise},
                       {"far_field", m.farField == FarField::Cap ? "cap" : "none"},
                       {"far_field_radius", m.farFieldRadius}};
    // The proxy: its shape, or null with the reason renderers fall back (format/SPEC.md §6.9).
    const auto proxyJson = [](const auto& proxy, const char* fallback, bool none, const std::string& encoded) {
        return Json{{"summary", describe(proxy)},
                    {"renderers_use", none ? fallback : "proxy"},
                    {"value", Json::parse(encoded)}};
    };
    if (m.lightProxy)
        j["light_proxy"] = proxyJson(*m.lightProxy, "plain SH path", m.lightProxy->shape == LightProxy::Shape::None,
                                     encodeLightProxy(*m.lightProxy));
    if (m.occluderProxy)
        j["occluder_proxy"] = proxyJson(*m.occluderProxy, "OOF only", m.occluderProxy->method == OccluderProxy::Method::None,
                                        encodeOccluderProxy(*m.occluderProxy));
    Json extra = Json::object();
    for (const auto& [key, value] : m.extra) extra[key] = extraToJson(value);
    j["extra"] = extra;
    Json grids = Json::array();
    for (const GridInfo& gi : info.grids)
        grids.push_back({{"name", gi.name},
                         {"value_type", gi.valueType},
                         {"active_voxels", gi.activeVoxels},
                         {"bbox_min", {gi.bboxMin[0], gi.bboxMin[1], gi.bboxMin[2]}},
                         {"bbox_max", {gi.bboxMax[0], gi.bboxMax[1], gi.bboxMax[2]}},
                         {"saved_as_half", gi.savedAsHalf}});
    j["grids"] = grids;
    if (!info.gridsUnread.empty()) j["grids_unread"] = info.gridsUnread;
    if (stats) {
        Json range = Json::array();
        for (std::size_t i = 0; i < stats->minimum.size(); ++i)
            range.push_back({{"grid", info.grids.size() > i ? info.grids[i].name : ""},
                             {"min", stats->minimum[i]},
                             {"max", stats->maximum[i]}});
        j["statistics"] = {{"band_energy", stats->bandEnergy}, {"coefficient_range", range}};
    } else {
        j["statistics"] = nullptr;
    }
    Json list = Json::array();
    for (const auto& issue : issues) list.push_back({{"where", issue.where}, {"message", issue.message}});
    j["validation"] = {{"valid", valid}, {"coefficients_checked", dataChecked}, {"issues", list}};
    return j;
}

std::string number(double v) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%.6g", v);
    return buffer;
}

std::string channelList(const std::vector<double>& values) {
    std::string s;
    for (std::size_t c = 0; c < values.size(); ++c) {
        if (c) s += ' ';
        s += number(values[c]);
    }
    return s;
}

std::string toText(const FieldFileInfo& info, const Statistics* stats, bool valid,
                   const std::vector<ValidationIssue>& issues, bool dataChecked) {
    const Field& f = info.header;
    const ShellLayout& g = f.layout;
    const FieldMetadata& m = f.metadata;
    std::ostringstream o;
    o << "file:              " << info.path << " (" << info.fileSizeBytes << " bytes)\n";
    o << "format:            " << kFieldFormatName << " " << info.versionMajor << "." << info.versionMinor << ", "
      << storageOf(info) << halfGridCount(info)
      << (m.quantizationTolerance > 0 ? " quantized (error <= " + number(m.quantizationTolerance) + " x shell mean |DC|)"
                                       : std::string())
      << ", " << (info.compression.empty() ? "unknown" : info.compression) << " compression\n";
    o << "kind:              " << toString(f.kind)
      << (f.kind == FieldKind::ObjectOcclusion ? std::string(" (object occlusion, 1 channel)")
          : f.metadata.srfColour
              ? " (source radiance, RGB stored as colour (" + number((*f.metadata.srfColour)[0]) + ", " +
                    number((*f.metadata.srfColour)[1]) + ", " + number((*f.metadata.srfColour)[2]) + ") x scalar)"
              : std::string(" (source radiance, RGB)"))
      << ", SH order " << f.shOrder << " (" << f.coefficientCount() << " coefficients)\n";
    o << "layout:            " << g.nShells << " shells x " << g.nTheta << " theta x " << g.nPhi << " phi = "
      << g.sampleCount() << " samples; r " << number(g.rMin) << " .. " << number(g.rMax)
      << " m geometric; polar axis +Y, azimuth 0 at +Z\n";
    o << "centre:            (" << number(g.centre.x) << ", " << number(g.centre.y) << ", " << number(g.centre.z)
      << "), bounding radius " << number(g.boundingRadius) << " m\n";
    o << "generator:         " << m.generator << "\n";
    o << "node:              " << m.nodeName << " from " << (m.sourceFile.empty() ? "(unknown)" : m.sourceFile) << "\n";
    o << "source mesh hash:  " << m.sourceMeshHash << "\n";
    o << "bake params hash:  " << m.bakeParametersHash << "\n";
    o << "bake parameters:   " << m.bakeParametersJson << "\n";
    const auto matrix = m.worldFromObject.toMatrix4();
    for (int r = 0; r < 3; ++r) {
        o << (r == 0 ? "world_from_object: " : "                   ");
        for (int c = 0; c < 4; ++c) o << (c ? " " : "") << number(matrix[std::size_t(r * 4 + c)]);
        o << "\n";
    }
    o << "sigma_t:           " << number(m.sigmaT) << " 1/m\n";
    o << "rays per sample:   " << m.raysPerSample << ", projection noise " << number(m.projectionNoise) << "\n";
    o << "far field:         "
      << (m.farField == FarField::Cap ? "cap, radius " + number(m.farFieldRadius) + " m" : std::string("none")) << "\n";
    if (f.kind == FieldKind::SourceRadiance)
        o << "light proxy:       "
          << (!m.lightProxy ? std::string("none stored (format 1.0/2.0): renderers use the plain SH path")
              : m.lightProxy->shape == LightProxy::Shape::None
                  ? describe(*m.lightProxy) + " (renderers use the plain SH path)"
                  : describe(*m.lightProxy))
          << "\n";
    if (m.occluderProxy) o << "occluder proxy:    " << describe(*m.occluderProxy) << "\n";
    for (const auto& [key, value] : m.extra) {
        o << "extra:             " << key << " = ";
        std::visit(
            [&](const auto& v) {
                using T = std::decay_t<decltype(v)>;
                if constexpr (std::is_same_v<T, Vec3>) o << "(" << number(v.x) << ", " << number(v.y) << ", " << number(v.z) << ")";
                else if constexpr (std::is_same_v<T, std::string>) o << '"' << v << '"';
                else if constexpr (std::is_same_v<T, bool>) o << (v ? "true" : "false");
                else o << v;
            },
            value);
        o << "\n";
    }
    o << "grids:\n";
    if (!info.gridsUnread.empty()) o << "  (not read: " << info.gridsUnread << ")\n";
    for (std::size_t i = 0; i < info.grids.size(); ++i) {
        const GridInfo& gi = info.grids[i];
        o << "  " << gi.name << "  " << gi.valueType << "  " << gi.activeVoxels << " voxels  [" << gi.bboxMin[0] << ","
          << gi.bboxMin[1] << "," << gi.bboxMin[2] << "]-[" << gi.bboxMax[0] << "," << gi.bboxMax[1] << ","
          << gi.bboxMax[2] << "]" << (gi.savedAsHalf ? "  half" : "");
        if (stats)
            o << "  min " << channelList(stats->minimum[i]) << "  max " << channelList(stats->maximum[i]);
        o << "\n";
    }
    if (stats) {
        o << "band energy (mean over samples of sum_m c^2, per channel):\n";
        for (std::size_t l = 0; l < stats->bandEnergy.size(); ++l)
            o << "  l=" << l << "  " << channelList(stats->bandEnergy[l]) << "\n";
    }
    o << "validation:        " << (valid ? "OK" : "FAILED")
      << (dataChecked ? "" : " (metadata only; coefficients not checked)") << "\n";
    for (const auto& issue : issues) o << "  " << issue.where << ": " << issue.message << "\n";
    return o.str();
}

} // namespace

InfoReport describeFieldFile(const std::string& path, const InfoOptions& options) {
    const FieldFileInfo info = readFieldInfo(path);
    std::vector<ValidationIssue> issues;
    std::optional<Statistics> stats;
    if (!options.metadataOnly) {
        try {
            const Field field = readField(path);
            issues = validate(field);
            stats = computeStatistics(field);
        } catch (const Error& e) {
            issues.push_back({"file", e.what()});
        }
    }
    InfoReport report;
    report.valid = issues.empty();
    if (!issues.empty()) report.problem = issues.front().where + ": " + issues.front().message;
    const Statistics* s = stats ? &*stats : nullptr;
    report.output = options.json ? toJson(info, s, report.valid, issues, !options.metadataOnly).dump(2) + "\n"
                                 : toText(info, s, report.valid, issues, !options.metadataOnly);
    return report;
}

} // namespace haze::view
