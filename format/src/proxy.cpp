// Light and occluder proxies: their metadata encoding and rules (proxy.h,
// format/SPEC.md §6.9).
#include "haze/format/proxy.h"

#include <cmath>
#include <cstdio>

#include <nlohmann/json.hpp>

#include "haze/format/error.h"
#include "haze/format/light_integral.h"
#include "haze/format/occluder_clip.h"
#include "haze/format/text.h"

namespace haze {
namespace {

using nlohmann::json;

json toJson(const Vec3& v) { return json::array({v.x, v.y, v.z}); }

bool finite(const Vec3& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

// Reads a JSON value of the expected kind, naming the member in the error.
const json& member(const json& object, const char* name, const std::string& context) {
    const auto it = object.find(name);
    if (it == object.end()) throw Error(context + ": member \"" + name + "\" is missing");
    return *it;
}

double number(const json& value, const std::string& context) {
    if (!value.is_number()) throw Error(context + ": expected a number, not " + value.dump());
    return value.get<double>();
}

Vec3 vec3(const json& value, const std::string& context) {
    if (!value.is_array() || value.size() != 3)
        throw Error(context + ": expected [x, y, z], not " + value.dump().substr(0, 80));
    return {number(value[0], context), number(value[1], context), number(value[2], context)};
}

std::string text(const json& value, const std::string& context) {
    if (!value.is_string()) throw Error(context + ": expected a string, not " + value.dump().substr(0, 80));
    return value.get<std::string>();
}

json parse(const std::string& textValue, const std::string& context) {
    json j;
    try {
        j = json::parse(textValue);
    } catch (const json::exception& e) {
        throw Error(context + ": not JSON (" + e.what() + ")");
    }
    if (!j.is_object()) throw Error(context + ": expected a JSON object");
    return j;
}

// Members beyond `known` are refused: a proxy a reader misreads would give a wrong image.
void onlyMembers(const json& j, std::initializer_list<const char*> known, const std::string& context) {
    for (auto it = j.begin(); it != j.end(); ++it) {
        bool ok = false;
        for (const char* k : known) ok = ok || it.key() == k;
        if (!ok) throw Error(context + ": unknown member \"" + it.key() + "\"");
    }
}

const char* methodName(OccluderProxy::Method m) {
    switch (m) {
    case OccluderProxy::Method::None: return "none";
    case OccluderProxy::Method::Box: return "box";
    case OccluderProxy::Method::Sphere: return "sphere";
    case OccluderProxy::Method::Hull: return "hull";
    case OccluderProxy::Method::Decomposition: return "decomposition";
    }
    return "none";
}

} // namespace

std::string encodeLightProxy(const LightProxy& p) {
    json j;
    switch (p.shape) {
    case LightProxy::Shape::None:
        j["shape"] = "none";
        j["reason"] = p.reason;
        break;
    case LightProxy::Shape::Polygons: {
        j["shape"] = "polygons";
        j["two_sided"] = p.twoSided;
        json polygons = json::array();
        for (const std::vector<Vec3>& polygon : p.polygons) {
            json vertices = json::array();
            for (const Vec3& v : polygon) vertices.push_back(toJson(v));
            polygons.push_back(vertices);
        }
        j["polygons"] = polygons;
        j["fit_error"] = p.fitError;
        break;
    }
    case LightProxy::Shape::Sphere:
        j["shape"] = "sphere";
        j["centre"] = toJson(p.centre);
        j["radius"] = p.radius;
        j["fit_error"] = p.fitError;
        break;
    }
    return j.dump();
}

std::string encodeOccluderProxy(const OccluderProxy& p) {
    json j;
    j["method"] = methodName(p.method);
    if (p.method == OccluderProxy::Method::None) {
        j["reason"] = p.reason;
        return j.dump();
    }
    json boxes = json::array(), spheres = json::array(), hulls = json::array();
    for (const OccluderProxy::Box& b : p.boxes)
        boxes.push_back({{"centre", toJson(b.centre)},
                         {"axes", json::array({toJson(b.axes[0]), toJson(b.axes[1]), toJson(b.axes[2])})},
                         {"half_extents", toJson(b.halfExtents)}});
    for (const OccluderProxy::Sphere& s : p.spheres) spheres.push_back({{"centre", toJson(s.centre)}, {"radius", s.radius}});
    for (const OccluderProxy::Hull& h : p.hulls) {
        json planes = json::array();
        for (std::size_t i = 0; i < h.normals.size(); ++i)
            planes.push_back(json::array({h.normals[i].x, h.normals[i].y, h.normals[i].z, h.offsets[i]}));
        hulls.push_back({{"planes", planes}});
    }
    j["boxes"] = boxes;
    j["spheres"] = spheres;
    j["hulls"] = hulls;
    j["fit_error"] = p.fitError;
    return j.dump();
}

std::string checkLightProxy(const LightProxy& p) {
    if (p.shape == LightProxy::Shape::None) return p.reason.empty() ? "shape \"none\" needs a reason" : "";
    if (!std::isfinite(p.fitError) || p.fitError < 0) return "fit_error " + formatNumber(p.fitError) + " is not finite ≥ 0";
    if (p.shape == LightProxy::Shape::Sphere) {
        if (!finite(p.centre)) return "sphere centre is not finite";
        if (!std::isfinite(p.radius) || !(p.radius > 0)) return "sphere radius " + formatNumber(p.radius) + " is not > 0";
        return "";
    }
    if (p.polygons.empty() || int(p.polygons.size()) > kMaxLightProxyPolygons)
        return std::to_string(p.polygons.size()) + " polygons (expected 1.." + std::to_string(kMaxLightProxyPolygons) + ")";
    for (std::size_t i = 0; i < p.polygons.size(); ++i) {
        for (const Vec3& v : p.polygons[i])
            if (!finite(v)) return "polygon " + std::to_string(i) + ": a vertex is not finite";
        try {
            (void)lobe::makeLightPolygon(p.polygons[i], p.twoSided, "polygon " + std::to_string(i));
        } catch (const Error& e) {
            return e.what();
        }
    }
    return "";
}

std::string checkOccluderProxy(const OccluderProxy& p) {
    if (p.method == OccluderProxy::Method::None) return p.reason.empty() ? "method \"none\" needs a reason" : "";
    if (!std::isfinite(p.fitError) || p.fitError < 0) return "fit_error " + formatNumber(p.fitError) + " is not finite ≥ 0";
    const std::size_t pieces = p.boxes.size() + p.spheres.size() + p.hulls.size();
    if (pieces == 0 || int(pieces) > kMaxOccluderProxyPieces)
        return std::to_string(pieces) + " pieces (expected 1.." + std::to_string(kMaxOccluderProxyPieces) + ")";
    const bool single = pieces == 1;
    if ((p.method == OccluderProxy::Method::Box && !(single && p.boxes.size() == 1)) ||
        (p.method == OccluderProxy::Method::Sphere && !(single && p.spheres.size() == 1)) ||
        (p.method == OccluderProxy::Method::Hull && !(single && p.hulls.size() == 1)))
        return std::string("method \"") + methodName(p.method) + "\" must have exactly one such piece";
    for (std::size_t i = 0; i < p.boxes.size(); ++i) {
        const OccluderProxy::Box& b = p.boxes[i];
        const std::string where = "box " + std::to_string(i);
        if (!finite(b.centre) || !finite(b.halfExtents)) return where + ": not finite";
        for (int a = 0; a < 3; ++a) {
            if (!finite(b.axes[a])) return where + ": axis not finite";
            if (!(b.halfExtents[a] > 0)) return where + ": half extents must be > 0";
            for (int c = 0; c < 3; ++c)
                if (std::abs(dot(b.axes[a], b.axes[c]) - (a == c ? 1.0 : 0.0)) > 1e-6)
                    return where + ": axes are not orthonormal";
        }
        if (dot(cross(b.axes[0], b.axes[1]), b.axes[2]) <= 0) return where + ": axes are not right-handed";
    }
    for (std::size_t i = 0; i < p.spheres.size(); ++i)
        if (!finite(p.spheres[i].centre) || !std::isfinite(p.spheres[i].radius) || !(p.spheres[i].radius > 0))
            return "sphere " + std::to_string(i) + ": centre not finite or radius not > 0";
    for (std::size_t i = 0; i < p.hulls.size(); ++i) {
        const OccluderProxy::Hull& h = p.hulls[i];
        const std::string where = "hull " + std::to_string(i);
        if (h.normals.size() != h.offsets.size() || h.normals.size() < 4 || int(h.normals.size()) > kMaxHullPlanes)
            return where + ": " + std::to_string(h.normals.size()) + " planes (expected 4.." + std::to_string(kMaxHullPlanes) + ")";
        std::vector<lobe::Plane> planes;
        for (std::size_t k = 0; k < h.normals.size(); ++k) {
            if (!finite(h.normals[k]) || !std::isfinite(h.offsets[k]) || std::abs(length(h.normals[k]) - 1) > 1e-6)
                return where + ": plane " + std::to_string(k) + " is not a finite unit normal and offset";
            planes.push_back({h.normals[k], h.offsets[k]});
        }
        try {
            (void)lobe::makeConvexPolytope(planes, where);
        } catch (const Error& e) {
            return e.what();
        }
    }
    return "";
}

LightProxy decodeLightProxy(const std::string& value, const std::string& context) {
    const json j = parse(value, context);
    LightProxy p;
    const std::string shape = text(member(j, "shape", context), context + " shape");
    if (shape == "none") {
        onlyMembers(j, {"shape", "reason"}, context);
        p.reason = text(member(j, "reason", context), context + " reason");
    } else if (shape == "sphere") {
        onlyMembers(j, {"shape", "centre", "radius", "fit_error"}, context);
        p.shape = LightProxy::Shape::Sphere;
        p.centre = vec3(member(j, "centre", context), context + " centre");
        p.radius = number(member(j, "radius", context), context + " radius");
        p.fitError = number(member(j, "fit_error", context), context + " fit_error");
    } else if (shape == "polygons") {
        onlyMembers(j, {"shape", "two_sided", "polygons", "fit_error"}, context);
        p.shape = LightProxy::Shape::Polygons;
        const json& sided = member(j, "two_sided", context);
        if (!sided.is_boolean()) throw Error(context + " two_sided: expected true or false");
        p.twoSided = sided.get<bool>();
        const json& polygons = member(j, "polygons", context);
        if (!polygons.is_array()) throw Error(context + " polygons: expected an array");
        for (const json& polygon : polygons) {
            if (!polygon.is_array()) throw Error(context + " polygons: expected arrays of vertices");
            std::vector<Vec3> vertices;
            for (const json& v : polygon) vertices.push_back(vec3(v, context + " polygons"));
            p.polygons.push_back(std::move(vertices));
        }
        p.fitError = number(member(j, "fit_error", context), context + " fit_error");
    } else {
        throw Error(context + ": unknown shape \"" + shape + "\" (expected polygons, sphere or none)");
    }
    if (const std::string problem = checkLightProxy(p); !problem.empty()) throw Error(context + ": " + problem);
    return p;
}

OccluderProxy decodeOccluderProxy(const std::string& value, const std::string& context) {
    const json j = parse(value, context);
    OccluderProxy p;
    const std::string method = text(member(j, "method", context), context + " method");
    if (method == "none") {
        onlyMembers(j, {"method", "reason"}, context);
        p.reason = text(member(j, "reason", context), context + " reason");
    } else {
        bool known = false;
        for (OccluderProxy::Method m : {OccluderProxy::Method::Box, OccluderProxy::Method::Sphere,
                                        OccluderProxy::Method::Hull, OccluderProxy::Method::Decomposition})
            if (method == methodName(m)) p.method = m, known = true;
        if (!known)
            throw Error(context + ": unknown method \"" + method + "\" (expected box, sphere, hull, decomposition or none)");
        onlyMembers(j, {"method", "boxes", "spheres", "hulls", "fit_error"}, context);
        auto array = [&](const char* name) -> const json& {
            const json& a = member(j, name, context);
            if (!a.is_array()) throw Error(context + " " + name + ": expected an array");
            return a;
        };
        for (const json& b : array("boxes")) {
            OccluderProxy::Box box;
            box.centre = vec3(member(b, "centre", context), context + " boxes centre");
            const json& axes = member(b, "axes", context);
            if (!axes.is_array() || axes.size() != 3) throw Error(context + " boxes axes: expected three axes");
            for (int a = 0; a < 3; ++a) box.axes[a] = vec3(axes[std::size_t(a)], context + " boxes axes");
            box.halfExtents = vec3(member(b, "half_extents", context), context + " boxes half_extents");
            p.boxes.push_back(box);
        }
        for (const json& s : array("spheres"))
            p.spheres.push_back({vec3(member(s, "centre", context), context + " spheres centre"),
                                 number(member(s, "radius", context), context + " spheres radius")});
        for (const json& h : array("hulls")) {
            OccluderProxy::Hull hull;
            const json& planes = member(h, "planes", context);
            if (!planes.is_array()) throw Error(context + " hulls planes: expected an array");
            for (const json& plane : planes) {
                if (!plane.is_array() || plane.size() != 4) throw Error(context + " hulls planes: expected [nx, ny, nz, d]");
                hull.normals.push_back({number(plane[0], context), number(plane[1], context), number(plane[2], context)});
                hull.offsets.push_back(number(plane[3], context));
            }
            p.hulls.push_back(std::move(hull));
        }
        p.fitError = number(member(j, "fit_error", context), context + " fit_error");
    }
    if (const std::string problem = checkOccluderProxy(p); !problem.empty()) throw Error(context + ": " + problem);
    return p;
}

std::string describe(const LightProxy& p) {
    switch (p.shape) {
    case LightProxy::Shape::None: return "none: " + p.reason;
    case LightProxy::Shape::Sphere:
        return "sphere (r = " + formatNumber(p.radius, 4) + " m), fit error " + formatNumber(p.fitError, 3);
    case LightProxy::Shape::Polygons: {
        std::size_t vertices = 0;
        for (const auto& polygon : p.polygons) vertices += polygon.size();
        return "polygons (" + std::to_string(p.polygons.size()) + (p.polygons.size() == 1 ? " polygon, " : " polygons, ") +
               std::to_string(vertices) + " vertices, " + (p.twoSided ? "two-sided" : "one-sided") + "), fit error " +
               formatNumber(p.fitError, 3);
    }
    }
    return "none";
}

std::string describe(const OccluderProxy& p) {
    if (p.method == OccluderProxy::Method::None) return "none: " + p.reason;
    std::string pieces;
    auto add = [&](std::size_t n, const char* one, const char* many) {
        if (n == 0) return;
        pieces += (pieces.empty() ? "" : ", ") + std::to_string(n) + " " + (n == 1 ? one : many);
    };
    add(p.boxes.size(), "box", "boxes");
    add(p.spheres.size(), "sphere", "spheres");
    add(p.hulls.size(), "hull", "hulls");
    return std::string(methodName(p.method)) + " (" + pieces + "), fit error " + formatNumber(p.fitError, 3);
}

} // namespace haze
