// The metadata key table (metadata_keys.h) and the member each key fills.
#include "metadata_keys.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <set>
#include <sstream>

#include "haze/format/error.h"
#include "haze/format/proxy.h"
#include "haze/format/scalar_srf.h"
#include "haze/format/sh.h"
#include "haze/format/version.h"

namespace haze::detail {
namespace {

constexpr const char* kShBasisName = "real-orthonormal-condon-shortley-zpolar";

template <class T> const T& as(const MetadataValue& v) { return std::get<T>(v); }

std::string versionText(int major, int minor) { return std::to_string(major) + "." + std::to_string(minor); }

void issue(std::vector<ValidationIssue>& issues, const char* key, std::string message) {
    issues.push_back({std::string("metadata ") + key, std::move(message)});
}

void requireNonEmpty(const std::string& value, const char* key, std::vector<ValidationIssue>& issues) {
    if (value.empty()) issue(issues, key, "missing (empty)");
}

bool finiteNonNegative(double v) { return std::isfinite(v) && v >= 0; }

// ---- Reads: one member per key ---------------------------------------------

void readFormat(const MetadataValue& v, ReadContext& c) {
    if (as<std::string>(v) != kFieldFormatName)
        throw Error(c.path + ": not a haze field asset (" + kKeyFormat + " = \"" + as<std::string>(v) +
                    "\", expected \"" + kFieldFormatName + "\")");
}

/// The one place where files of older versions are brought up to the
/// current in-memory model (SPEC §8). 1.0 needs nothing: 2.0 only adds a
/// way to store an SRF (no haze:srf_colour: RGB grids, as in 1.0); a later
/// minor adds a `minor < …` branch here that fills in its keys. Libraries do
/// not log: callers that care see the version in FieldFileInfo.
void upgradeMetadata(int major, int minor, const std::string& path) {
    if (major < kFieldFormatMajorInitial || major > kFieldFormatMajor || minor < kFieldFormatMinorInitial)
        throw Error(path + ": cannot upgrade format version " + versionText(major, minor));
}

void readMinor(const MetadataValue& v, ReadContext& c) {
    c.header.minor = as<std::int32_t>(v);
    const int major = c.header.major, minor = c.header.minor;
    const std::string supported = versionText(kFieldFormatMajor, kFieldFormatMinor);
    if (major > kFieldFormatMajor)
        throw Error(c.path + ": format version " + versionText(major, minor) +
                    " is newer than this reader supports (" + supported + ")");
    if (major < kFieldFormatMajorInitial || minor < 0)
        throw Error(c.path + ": format version " + versionText(major, minor) +
                    " is not supported by this reader (" + supported + ")");
    upgradeMetadata(major, minor, c.path);
}

void readShOrder(const MetadataValue& v, ReadContext& c) {
    c.field.shOrder = as<std::int32_t>(v);
    if (c.field.shOrder < 1 || c.field.shOrder > sh::kMaxOrder)
        throw Error(c.path + ": metadata haze:sh_order = " + std::to_string(c.field.shOrder) + " outside [1, " +
                    std::to_string(sh::kMaxOrder) + "]");
}

void readFarField(const MetadataValue& v, ReadContext& c) {
    const std::string& text = as<std::string>(v);
    if (text == "none") c.field.metadata.farField = FarField::None;
    else if (text == "cap") c.field.metadata.farField = FarField::Cap;
    else
        throw Error(c.path + ": metadata haze:far_field = \"" + text +
                    "\" is not supported (expected \"none\" or \"cap\")");
}

void readSrfColour(const MetadataValue& v, ReadContext& c) {
    const Vec3& value = as<Vec3>(v);
    std::array<float, 3> colour{};
    for (int a = 0; a < 3; ++a) {
        colour[std::size_t(a)] = float(value[a]);
        // float32 values exactly, so the channels are one float multiply (SPEC §6.8)
        if (!(double(colour[std::size_t(a)]) == value[a]))
            throw Error(c.path + ": metadata haze:srf_colour component " + std::to_string(a) + " = " +
                        std::to_string(value[a]) + " is not a float32 value");
    }
    c.field.metadata.srfColour = colour; // the rest is checked by validate()
}

void readLightProxy(const MetadataValue& v, ReadContext& c) {
    c.field.metadata.lightProxy = decodeLightProxy(as<std::string>(v), c.path + ": metadata haze:light_proxy");
}

void readOccluderProxy(const MetadataValue& v, ReadContext& c) {
    c.field.metadata.occluderProxy = decodeOccluderProxy(as<std::string>(v), c.path + ": metadata haze:occluder_proxy");
}

void readStorage(const MetadataValue& v, ReadContext& c) {
    const std::string& storage = as<std::string>(v);
    if (storage != "float32" && storage != "float16")
        throw Error(c.path + ": metadata haze:storage = \"" + storage +
                    "\" is not supported (expected \"float32\" or \"float16\")");
    c.header.savedAsHalf = storage == "float16";
}

// ---- Checks (validate()) -----------------------------------------------------

bool layoutValid(const ShellLayout& layout) {
    try {
        layout.check("layout");
        return true;
    } catch (const Error&) {
        return false; // reported by validate() itself
    }
}

void checkSigmaT(const Field& f, std::vector<ValidationIssue>& issues) {
    const double sigmaT = f.metadata.sigmaT;
    if (!finiteNonNegative(sigmaT))
        issue(issues, "haze:sigma_t", "σt = " + std::to_string(sigmaT) + " is not a finite number ≥ 0");
    else if (f.kind == FieldKind::ObjectOcclusion && sigmaT != 0)
        issue(issues, "haze:sigma_t", "an OOF does not depend on σt; it must be 0, not " + std::to_string(sigmaT));
}

void checkFarField(const Field& f, std::vector<ValidationIssue>& issues) {
    const FieldMetadata& m = f.metadata;
    if (m.farField == FarField::Cap) {
        if (f.kind != FieldKind::ObjectOcclusion)
            issue(issues, "haze:far_field", "the cap far-field model applies to OOFs only");
        if (!std::isfinite(m.farFieldRadius) || !(m.farFieldRadius > 0))
            issue(issues, "haze:far_field_radius",
                  "cap radius must be finite and > 0, not " + std::to_string(m.farFieldRadius));
        else if (m.farFieldRadius > f.layout.rMax && layoutValid(f.layout))
            issue(issues, "haze:far_field_radius", "cap radius " + std::to_string(m.farFieldRadius) +
                                                       " exceeds r_max = " + std::to_string(f.layout.rMax));
    } else if (!finiteNonNegative(m.farFieldRadius)) {
        issue(issues, "haze:far_field_radius", "not a finite number ≥ 0");
    }
}

void checkSrfColour(const Field& f, std::vector<ValidationIssue>& issues) {
    if (!f.metadata.srfColour) return;
    const std::array<float, 3>& colour = *f.metadata.srfColour;
    if (f.kind != FieldKind::SourceRadiance) {
        issue(issues, "haze:srf_colour", "applies to SRFs only");
    } else if (!validSrfColour(colour)) {
        std::ostringstream message; // (not string concatenation: GCC 12's -Wrestrict false positive)
        message << "(" << colour[0] << ", " << colour[1] << ", " << colour[2]
                << ") must be finite and ≥ 0 with its largest component exactly 1";
        issue(issues, "haze:srf_colour", message.str());
    }
    // Whether the coefficients follow the colour is checked with them (validate()).
}

void checkLightProxyKey(const Field& f, std::vector<ValidationIssue>& issues) {
    if (!f.metadata.lightProxy) return;
    if (f.kind != FieldKind::SourceRadiance) return issue(issues, "haze:light_proxy", "applies to SRFs only");
    if (const std::string problem = checkLightProxy(*f.metadata.lightProxy); !problem.empty())
        issue(issues, "haze:light_proxy", problem);
}

void checkOccluderProxyKey(const Field& f, std::vector<ValidationIssue>& issues) {
    if (!f.metadata.occluderProxy) return;
    if (f.kind != FieldKind::ObjectOcclusion) return issue(issues, "haze:occluder_proxy", "applies to OOFs only");
    if (const std::string problem = checkOccluderProxy(*f.metadata.occluderProxy); !problem.empty())
        issue(issues, "haze:occluder_proxy", problem);
}

// ---- Writes -------------------------------------------------------------------

// x.1 holds proxies; a field without them stays x.0 (SPEC §8: the oldest version that holds it).
int writtenMinor(const Field& f) {
    return f.metadata.lightProxy || f.metadata.occluderProxy ? kFieldFormatMinorProxies : kFieldFormatMinorInitial;
}

template <class T> std::optional<MetadataValue> value(T v) { return MetadataValue(std::move(v)); }

const char* compressionName(Compression c) {
    switch (c) {
    case Compression::Blosc: return "blosc";
    case Compression::Zip: return "zip";
    case Compression::None: return "none";
    }
    return "none";
}

using P = Presence;
using T = MetaType;
using F = const Field&;
using W = const WriteFacts&;
using R = ReadContext&;
using V = const MetadataValue&;
using I = std::vector<ValidationIssue>&;

const std::vector<MetadataKey> kKeys = {
    {kKeyFormat, T::String, P::Required, {}, nullptr, 1, readFormat,
     [](F, W) { return value(std::string(kFieldFormatName)); }},
    // The oldest version that holds the field (SPEC §8), so 1.x readers
    // keep reading every OOF and every SRF of several colours.
    {"haze:format_version_major", T::Int32, P::Required, {}, nullptr, 1,
     [](V v, R c) { c.header.major = as<std::int32_t>(v); },
     [](F, W w) { return value(std::int32_t(w.scalarSrf ? kFieldFormatMajorScalarSrf : kFieldFormatMajorInitial)); }},
    {"haze:format_version_minor", T::Int32, P::Required, {}, nullptr, 1, readMinor,
     [](F f, W) { return value(std::int32_t(writtenMinor(f))); }},
    {"haze:kind", T::String, P::Required, {}, nullptr, 1,
     [](V v, R c) { c.field.kind = parseFieldKind(as<std::string>(v), c.path + ": metadata haze:kind"); },
     [](F f, W) { return value(std::string(toString(f.kind))); }},
    {"haze:sh_order", T::Int32, P::Required, {}, nullptr, 1, readShOrder,
     [](F f, W) { return value(std::int32_t(f.shOrder)); }},
    {"haze:sh_basis", T::String, P::Required, {}, kShBasisName, 1, nullptr,
     [](F, W) { return value(std::string(kShBasisName)); }},
    {"haze:radial_spacing", T::String, P::Required, {}, "geometric", 1, nullptr,
     [](F, W) { return value(std::string("geometric")); }},
    {"haze:polar_axis", T::String, P::Required, {}, "+Y", 1, nullptr, [](F, W) { return value(std::string("+Y")); }},
    {"haze:azimuth_zero", T::String, P::Required, {}, "+Z", 1, nullptr,
     [](F, W) { return value(std::string("+Z")); }},
    {"haze:centre", T::Vec3d, P::Required, {}, nullptr, 1, [](V v, R c) { c.field.layout.centre = as<Vec3>(v); },
     [](F f, W) { return value(f.layout.centre); }},
    {"haze:bounding_radius", T::Double, P::Required, {}, nullptr, 1,
     [](V v, R c) { c.field.layout.boundingRadius = as<double>(v); },
     [](F f, W) { return value(f.layout.boundingRadius); }},
    {"haze:n_shells", T::Int32, P::Required, {}, nullptr, 1,
     [](V v, R c) { c.field.layout.nShells = as<std::int32_t>(v); },
     [](F f, W) { return value(std::int32_t(f.layout.nShells)); }},
    {"haze:n_theta", T::Int32, P::Required, {}, nullptr, 1,
     [](V v, R c) { c.field.layout.nTheta = as<std::int32_t>(v); },
     [](F f, W) { return value(std::int32_t(f.layout.nTheta)); }},
    {"haze:n_phi", T::Int32, P::Required, {}, nullptr, 1, [](V v, R c) { c.field.layout.nPhi = as<std::int32_t>(v); },
     [](F f, W) { return value(std::int32_t(f.layout.nPhi)); }},
    {"haze:r_min", T::Double, P::Required, {}, nullptr, 1, [](V v, R c) { c.field.layout.rMin = as<double>(v); },
     [](F f, W) { return value(f.layout.rMin); }},
    // The last layout key: the layout is complete, so it is checked here,
    // before any provenance key.
    {"haze:r_max", T::Double, P::Required, {}, nullptr, 1,
     [](V v, R c) {
         c.field.layout.rMax = as<double>(v);
         c.field.layout.check(c.path);
     },
     [](F f, W) { return value(f.layout.rMax); }},
    {"haze:generator", T::String, P::Required, {}, nullptr, 1,
     [](V v, R c) { c.field.metadata.generator = as<std::string>(v); },
     [](F f, W) { return value(f.metadata.generator); },
     [](F f, I i) { requireNonEmpty(f.metadata.generator, "haze:generator", i); }},
    {"haze:node_name", T::String, P::Required, {}, nullptr, 1,
     [](V v, R c) { c.field.metadata.nodeName = as<std::string>(v); },
     [](F f, W) { return value(f.metadata.nodeName); },
     [](F f, I i) { requireNonEmpty(f.metadata.nodeName, "haze:node_name", i); }},
    {"haze:source_mesh_hash", T::String, P::Required, {}, nullptr, 1,
     [](V v, R c) { c.field.metadata.sourceMeshHash = as<std::string>(v); },
     [](F f, W) { return value(f.metadata.sourceMeshHash); },
     [](F f, I i) { requireNonEmpty(f.metadata.sourceMeshHash, "haze:source_mesh_hash", i); }},
    {"haze:world_from_object", T::String, P::Required, {}, nullptr, 1,
     [](V v, R c) { c.field.metadata.worldFromObject = parseMatrix(as<std::string>(v), c.path); },
     [](F f, W) { return value(formatMatrix(f.metadata.worldFromObject)); },
     [](F f, I i) {
         const auto m = f.metadata.worldFromObject.toMatrix4();
         if (!std::all_of(m.begin(), m.end(), [](double x) { return std::isfinite(x); }))
             issue(i, "haze:world_from_object", "not finite");
     }},
    {"haze:sigma_t", T::Double, P::RequiredForSrf, MetadataValue(0.0), nullptr, 1,
     [](V v, R c) { c.field.metadata.sigmaT = as<double>(v); }, [](F f, W) { return value(f.metadata.sigmaT); },
     checkSigmaT},
    {"haze:source_file", T::String, P::Optional, MetadataValue(std::string()), nullptr, 1,
     [](V v, R c) { c.field.metadata.sourceFile = as<std::string>(v); },
     [](F f, W) { return value(f.metadata.sourceFile); }},
    {"haze:bake_parameters_hash", T::String, P::Optional, MetadataValue(std::string()), nullptr, 1,
     [](V v, R c) { c.field.metadata.bakeParametersHash = as<std::string>(v); },
     [](F f, W) { return value(f.metadata.bakeParametersHash); }},
    {"haze:bake_parameters", T::String, P::Optional, MetadataValue(std::string()), nullptr, 1,
     [](V v, R c) { c.field.metadata.bakeParametersJson = as<std::string>(v); },
     [](F f, W) { return value(f.metadata.bakeParametersJson); }},
    {"haze:rays_per_sample", T::Int64, P::Optional, MetadataValue(std::int64_t(0)), nullptr, 1,
     [](V v, R c) { c.field.metadata.raysPerSample = as<std::int64_t>(v); },
     [](F f, W) { return value(std::int64_t(f.metadata.raysPerSample)); },
     [](F f, I i) {
         if (f.metadata.raysPerSample < 0)
             issue(i, "haze:rays_per_sample", "negative (" + std::to_string(f.metadata.raysPerSample) + ")");
     }},
    {"haze:projection_noise", T::Double, P::Optional, MetadataValue(0.0), nullptr, 1,
     [](V v, R c) { c.field.metadata.projectionNoise = as<double>(v); },
     [](F f, W) { return value(f.metadata.projectionNoise); },
     [](F f, I i) {
         if (!finiteNonNegative(f.metadata.projectionNoise))
             issue(i, "haze:projection_noise", "not a finite number ≥ 0");
     }},
    {"haze:far_field", T::String, P::Optional, MetadataValue(std::string("none")), nullptr, 1, readFarField,
     [](F f, W) { return value(std::string(f.metadata.farField == FarField::Cap ? "cap" : "none")); },
     checkFarField},
    {"haze:far_field_radius", T::Double, P::Optional, MetadataValue(0.0), nullptr, 1,
     [](V v, R c) { c.field.metadata.farFieldRadius = as<double>(v); },
     [](F f, W) { return value(f.metadata.farFieldRadius); }},
    // Written only when quantised, so lossless files keep the bytes of earlier builds.
    {"haze:quantization_tolerance", T::Double, P::Optional, MetadataValue(0.0), nullptr, 1,
     [](V v, R c) { c.field.metadata.quantizationTolerance = as<double>(v); },
     [](F, W w) { return w.quantizationTolerance > 0 ? value(w.quantizationTolerance) : std::nullopt; },
     [](F f, I i) {
         if (!finiteNonNegative(f.metadata.quantizationTolerance))
             issue(i, "haze:quantization_tolerance", "not a finite number ≥ 0");
     }},
    {"haze:srf_colour", T::Vec3d, P::Optional, std::nullopt, nullptr, kFieldFormatMajorScalarSrf, readSrfColour,
     [](F f, W w) {
         if (!w.scalarSrf) return std::optional<MetadataValue>();
         const std::array<float, 3>& c = *f.metadata.srfColour;
         return value(Vec3(c[0], c[1], c[2]));
     },
     checkSrfColour},
    {"haze:light_proxy", T::String, P::Optional, std::nullopt, nullptr, 1, readLightProxy,
     [](F f, W) {
         return f.metadata.lightProxy ? value(encodeLightProxy(*f.metadata.lightProxy)) : std::optional<MetadataValue>();
     },
     checkLightProxyKey},
    {"haze:occluder_proxy", T::String, P::Optional, std::nullopt, nullptr, 1, readOccluderProxy,
     [](F f, W) {
         return f.metadata.occluderProxy ? value(encodeOccluderProxy(*f.metadata.occluderProxy))
                                         : std::optional<MetadataValue>();
     },
     checkOccluderProxyKey},
    {"haze:storage", T::String, P::Required, {}, nullptr, 1, readStorage,
     [](F, W w) { return value(std::string(w.half ? "float16" : "float32")); }},
    {"haze:compression", T::String, P::Optional, MetadataValue(std::string()), nullptr, 1,
     [](V v, R c) { c.header.compression = as<std::string>(v); },
     [](F, W w) { return value(std::string(compressionName(w.compression))); }},
    {kKeyCoefficientSha256, T::String, P::Optional, MetadataValue(std::string()), nullptr, 1,
     [](V v, R c) { c.header.coefficientSha256 = as<std::string>(v); },
     [](F, W w) { return value(w.coefficientSha256); }},
    // Verified by the container scan before any grid is parsed; the writer
    // stores a placeholder of the final length and patches it (SPEC §6.3).
    {kKeyGridSha256, T::String, P::Optional, std::nullopt, nullptr, 1, nullptr,
     [](F, W w) { return value(gridHashPlaceholder(w.gridCount)); }},
};

} // namespace

const char* metaTypeName(MetaType type) {
    switch (type) {
    case MetaType::Int32: return "int32";
    case MetaType::Int64: return "int64";
    case MetaType::Double: return "double";
    case MetaType::String: return "string";
    case MetaType::Vec3d: return "vec3d";
    }
    return "?";
}

bool holds(const MetadataValue& v, MetaType type) {
    switch (type) {
    case MetaType::Int32: return std::holds_alternative<std::int32_t>(v);
    case MetaType::Int64: return std::holds_alternative<std::int64_t>(v);
    case MetaType::Double: return std::holds_alternative<double>(v);
    case MetaType::String: return std::holds_alternative<std::string>(v);
    case MetaType::Vec3d: return std::holds_alternative<Vec3>(v);
    }
    return false;
}

const std::vector<MetadataKey>& metadataKeys() { return kKeys; }

bool isReservedKey(const std::string& name) {
    static const std::set<std::string> names = [] {
        std::set<std::string> s;
        for (const MetadataKey& key : kKeys) s.insert(key.name);
        return s;
    }();
    return names.count(name) > 0;
}

std::string formatMatrix(const Affine& transform) {
    std::string text;
    const auto values = transform.toMatrix4();
    for (std::size_t i = 0; i < values.size(); ++i) {
        char buffer[64];
        const auto result = std::to_chars(buffer, buffer + sizeof buffer, values[i]);
        if (i) text += ' ';
        text.append(buffer, result.ptr);
    }
    return text;
}

Affine parseMatrix(const std::string& text, const std::string& path) {
    const std::string where = path + ": metadata haze:world_from_object: ";
    std::array<double, 16> values{};
    const char* p = text.data();
    const char* end = text.data() + text.size();
    for (std::size_t i = 0; i < values.size(); ++i) {
        while (p < end && *p == ' ') ++p;
        const auto result = std::from_chars(p, end, values[i]);
        if (result.ec != std::errc())
            throw Error(where + "number " + std::to_string(i + 1) + " of 16 is missing or malformed in \"" + text + "\"");
        p = result.ptr;
    }
    while (p < end && *p == ' ') ++p;
    if (p != end) throw Error(where + "trailing text after 16 numbers in \"" + text + "\"");
    if (values[12] != 0 || values[13] != 0 || values[14] != 0 || values[15] != 1)
        throw Error(where + "last row must be 0 0 0 1 (an affine transform)");
    return Affine::fromMatrix4(values);
}

} // namespace haze::detail
