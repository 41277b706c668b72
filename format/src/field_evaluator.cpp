// FieldEvaluator (field_evaluator.h): the fields of a scene in the render
// frame, and the batched per-point evaluation of the fields method.

#include "haze/format/field_evaluator.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <utility>

#include "haze/format/error.h"
#include "haze/format/light_integral.h"
#include "haze/format/occluder_clip.h"
#include "haze/format/scalar_srf.h"
#include "haze/format/sh.h"
#include "haze/format/sh_plan.h"
#include "kernels/lane_kernels.h"
#include "kernels/lobe_kernels.h"

namespace haze {

using detail::kLanes;
using detail::LaneCoordinates;
using detail::LaneKernels;
using detail::LayoutConstants;

namespace {

constexpr float kSqrt4PiF = float(sh::kSqrt4Pi);

// One field in use, with the motion of its object since the bake.
struct Asset {
    std::string label;
    Field field;
    bool moved = false;
    Affine bakeFromRender;                  // M⁻¹: render world → bake world (the field frame)
    std::unique_ptr<sh::Rotation> rotation; // M.linear: field-frame SH → render-frame SH
    Vec3 centre;                            // layout centre, field frame
    Vec3 centreRender;                      // layout centre, render frame
    double rMax2 = 0;
    bool alwaysEvaluate = false;            // an OOF with a far-field model
    // An SRF whose three channels are one colour times one scalar field:
    // interpolated once as `scalar` (samples × N), times `colour`.
    bool monochrome = false;
    float colour[3] = {1, 1, 1};
    std::vector<float> scalar;
    // SRF samples whose coefficients are all 0 (behind a one-sided emitter,
    // shadowed by the light itself): a point whose 8 corners are all such
    // samples gets exactly 0 from this light, so nothing else is evaluated there.
    std::vector<std::uint8_t> zeroSample;
    LayoutConstants constants{};            // interpolation constants, single precision

    Vec3 toField(const Vec3& x) const { return moved ? bakeFromRender.applyPoint(x) : x; }
};

// One polygon of a light's proxy with the occluder proxies that can shadow
// it (occluder_clip.h), in the light's lobe frame, and the object each
// occluder piece came from (per side of the light's plane).
struct PolygonShadowers {
    lobe::LightPolygonF polygon;
    lobe::LightOccludersF occluders;
    std::vector<int> frontOwner, backOwner;
};

// A light's proxy in the render frame, relative to `origin` (the SRF's
// centre, so that the float lobe kernels see small coordinates).
struct LightLobe {
    Vec3 origin;
    std::vector<detail::LobeLanePolygon> polygons; // solid angles that cannot overlap: lobes add
    std::optional<detail::LobeLaneSphere> sphere;
    std::vector<lobe::LightPolygon> exactPolygons; // the same polygons, double precision
    // Occluder clipping (polygon proxies): per polygon its shadowers, and per
    // object whether its occluder proxy stands for its OOF for this light.
    std::vector<PolygonShadowers> shadowers;
    std::vector<std::uint8_t> proxied;
    bool anyProxied = false;
};

// An object's occluder proxy in the render frame: its convex pieces as
// half-spaces, and its spheres.
struct PosedOccluder {
    std::vector<std::vector<lobe::Plane>> polytopes;
    std::vector<lobe::OccluderSphere> spheres;
};

struct ObjectSlot {
    std::string name;
    std::unique_ptr<Asset> srf; // lights only
    std::unique_ptr<Asset> oof;
    ObjectBounds bounds;        // render frame
    std::optional<LightLobe> lobe;        // lights with a usable proxy
    std::optional<PosedOccluder> occluder; // objects with a usable occluder proxy
    std::string occluderNote;              // why an occluder proxy is not used (empty: none recorded or used)
    FieldEvaluator::LightNote note;       // lights
};

std::string describe(FieldKind kind) {
    return kind == FieldKind::SourceRadiance ? "an SRF (source radiance field)" : "an OOF (object occlusion field)";
}

// Whether an SRF is colour × scalar to float rounding (then the evaluator
// blends N floats per corner instead of 3N and dots once instead of three
// times; the result differs from the RGB path by < 1e-5 relative).
void detectMonochrome(Asset& asset) {
    const Field& f = asset.field;
    const int n = f.coefficientCount();
    const std::size_t samples = f.layout.sampleCount();
    if (f.metadata.srfColour) { // exactly colour × scalar (validated on read)
        const std::array<float, 3>& colour = *f.metadata.srfColour;
        asset.scalar = srfScalarChannel(f, srfColourReference(colour));
        asset.monochrome = true;
        std::copy(colour.begin(), colour.end(), asset.colour);
        return;
    }
    double sum[3] = {};
    float largest = 0;
    for (std::size_t s = 0; s < samples; ++s)
        for (int ch = 0; ch < 3; ++ch) {
            const float dc = f.coefficients[(s * 3 + std::size_t(ch)) * std::size_t(n)];
            sum[ch] += std::abs(double(dc));
        }
    for (float v : f.coefficients) largest = std::max(largest, std::abs(v));
    const int reference = sum[0] >= sum[1] && sum[0] >= sum[2] ? 0 : (sum[1] >= sum[2] ? 1 : 2);
    if (!(sum[reference] > 0)) return;
    float colour[3];
    for (int ch = 0; ch < 3; ++ch) colour[ch] = float(sum[ch] / sum[reference]);
    std::vector<float> scalar(samples * std::size_t(n));
    for (std::size_t s = 0; s < samples; ++s)
        for (int k = 0; k < n; ++k) {
            const float r = f.coefficients[(s * 3 + std::size_t(reference)) * std::size_t(n) + std::size_t(k)];
            for (int ch = 0; ch < 3; ++ch) {
                const float v = f.coefficients[(s * 3 + std::size_t(ch)) * std::size_t(n) + std::size_t(k)];
                if (std::abs(v - colour[ch] * r) > 1e-5f * std::abs(r) + 1e-7f * largest) return;
            }
            scalar[s * std::size_t(n) + std::size_t(k)] = r;
        }
    asset.monochrome = true;
    std::copy(colour, colour + 3, asset.colour);
    asset.scalar = std::move(scalar);
}

// M = T_now · T_bake⁻¹; refuses anything but a proper rigid motion.
void placeAsset(Asset& asset, const std::string& objectName, const Affine& worldFromObject) {
    Affine objectFromBake;
    if (!invert(asset.field.metadata.worldFromObject, objectFromBake))
        throw Error(asset.label + ": object \"" + objectName +
                    "\": the bake-time transform (haze:world_from_object) is singular");
    const Affine m = worldFromObject * objectFromBake;
    const Mat3& r = m.linear;
    const Mat3 rrt = r * r.transposed();
    double offIdentity = 0;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) offIdentity = std::max(offIdentity, std::abs(rrt.m[i][j] - (i == j ? 1.0 : 0.0)));
    const double det = dot(Vec3(r.m[0][0], r.m[0][1], r.m[0][2]),
                           cross(Vec3(r.m[1][0], r.m[1][1], r.m[1][2]), Vec3(r.m[2][0], r.m[2][1], r.m[2][2])));
    if (!(offIdentity <= 1e-5) || !(det > 0))
        throw Error(asset.label + ": object \"" + objectName +
                    "\" moved non-rigidly since the bake (scale/shear); rebake it");
    double fromIdentity = 0;
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) fromIdentity = std::max(fromIdentity, std::abs(r.m[i][j] - (i == j ? 1.0 : 0.0)));
        fromIdentity = std::max(fromIdentity, std::abs(m.translation[i]) / (1.0 + asset.field.layout.rMax));
    }
    const ShellLayout& g = asset.field.layout;
    asset.moved = fromIdentity > 1e-9;
    asset.centre = g.centre;
    asset.centreRender = asset.moved ? m.applyPoint(asset.centre) : asset.centre;
    asset.rMax2 = g.rMax * g.rMax;
    asset.alwaysEvaluate = asset.field.kind == FieldKind::ObjectOcclusion && asset.field.metadata.farField != FarField::None;
    if (asset.field.kind == FieldKind::SourceRadiance) {
        detectMonochrome(asset);
        const Field& f = asset.field;
        const std::size_t stride = std::size_t(f.sampleStride());
        asset.zeroSample.assign(f.layout.sampleCount(), 0);
        for (std::size_t s = 0; s < asset.zeroSample.size(); ++s) {
            const float* v = f.coefficients.data() + s * stride;
            asset.zeroSample[s] = std::all_of(v, v + stride, [](float x) { return x == 0.f; });
        }
    }
    asset.constants = {float(g.rMin * g.rMin),
                       float(g.rMax * g.rMax * (1 + 4e-12)),
                       float((g.nShells - 1) / std::log(g.rMax / g.rMin)),
                       float(std::log(g.rMin)),
                       float(g.nTheta / M_PI),
                       float(g.nPhi / (2 * M_PI)),
                       g.nShells,
                       g.nTheta,
                       g.nPhi,
                       asset.monochrome ? asset.field.coefficientCount() : asset.field.sampleStride()};
    if (asset.moved) {
        // Exact inverse of a rigid motion: Rᵀ, −Rᵀ·t.
        asset.bakeFromRender.linear = r.transposed();
        asset.bakeFromRender.translation = -(asset.bakeFromRender.linear * m.translation);
        asset.rotation = std::make_unique<sh::Rotation>(asset.field.shOrder, r);
    }
}

std::unique_ptr<Asset> makeAsset(Field field, std::string label, FieldKind kind, const std::string& objectName,
                                 const Affine& worldFromObject) {
    if (field.kind != kind)
        throw Error(label + ": wrong kind: expected " + describe(kind) + " for object \"" + objectName +
                    "\", the field is " + describe(field.kind));
    if (const std::vector<ValidationIssue> issues = validate(field); !issues.empty())
        throw Error(label + ": invalid field: " + issues.front().where + ": " + issues.front().message);
    auto asset = std::make_unique<Asset>();
    asset->label = std::move(label);
    asset->field = std::move(field);
    placeAsset(*asset, objectName, worldFromObject);
    return asset;
}

// The default bounds: the OOF layout's bounding sphere in the render pose.
ObjectBounds layoutBounds(const Asset& oof) {
    const double r = oof.field.layout.boundingRadius;
    ObjectBounds b = boundsOfPoints({oof.centreRender - Vec3(r, r, r), oof.centreRender + Vec3(r, r, r)});
    b.sphereCentre = oof.centreRender;
    b.sphereRadius = r * (1 + 1e-6) + 2e-5 * (1 + length(oof.centreRender) + r);
    return b;
}

// Whether `occluder` may block some ray from x toward `light`: false when
// its bounds are separated from the convex hull of x and the light's bounds
// along an axis, when the cones of directions from x toward the two bounding
// spheres do not overlap (angle between the axes > α + β), or when the
// occluder lies wholly beyond the light's far side. Conservative: true
// whenever x lies inside either sphere.
bool mayLieBetween(const Vec3& x, const ObjectBounds& light, const ObjectBounds& occluder) {
    for (int k = 0; k < 3; ++k)
        if (std::max(x[k], light.boxMax[k]) < occluder.boxMin[k] || std::min(x[k], light.boxMin[k]) > occluder.boxMax[k])
            return false;
    const Vec3 toLight = light.sphereCentre - x, toOccluder = occluder.sphereCentre - x;
    const double dl2 = dot(toLight, toLight), do2 = dot(toOccluder, toOccluder);
    const double rl = light.sphereRadius, ro = occluder.sphereRadius;
    if (dl2 <= rl * rl || do2 <= ro * ro) return true;
    const double dl = std::sqrt(dl2), dOcc = std::sqrt(do2);
    if (dOcc - ro > dl + rl) return false;
    const double sinA = rl / dl, sinB = ro / dOcc;
    const double cosA = std::sqrt(1 - sinA * sinA), cosB = std::sqrt(1 - sinB * sinB);
    const double cosAB = cosA * cosB - sinA * sinB; // cos(α + β)
    if (cosAB <= -1 + 1e-12) return true;           // α + β ≥ π: the cones overlap
    const double cosTheta = dot(toLight, toOccluder) / (dl * dOcc);
    // A small slack keeps rounding on the conservative side.
    return cosTheta >= cosAB - 1e-9;
}

// The light's proxy (format/SPEC.md §6.9, object frame) in the render pose
// `worldFromObject`, or a note why the light uses the plain product.
void prepareLightLobe(ObjectSlot& slot, const Affine& worldFromObject) {
    const Asset& a = *slot.srf;
    FieldEvaluator::LightNote& note = slot.note;
    note.object = slot.name;
    const std::optional<LightProxy>& proxy = a.field.metadata.lightProxy;
    if (!proxy) {
        note.text = "no light proxy recorded (a 1.0/2.0 asset): the plain SH product";
        return;
    }
    if (proxy->shape == LightProxy::Shape::None) {
        note.text = "no light proxy fits (" + proxy->reason + "): the plain SH product";
        return;
    }
    LightLobe lobe;
    lobe.origin = a.centreRender;
    const Mat3& m = worldFromObject.linear;
    const Vec3 c0(m.m[0][0], m.m[1][0], m.m[2][0]), c1(m.m[0][1], m.m[1][1], m.m[2][1]), c2(m.m[0][2], m.m[1][2], m.m[2][2]);
    if (proxy->shape == LightProxy::Shape::Polygons) {
        const bool mirrored = dot(c0, cross(c1, c2)) < 0; // the pose flips winding: keep the front CCW
        for (std::size_t i = 0; i < proxy->polygons.size(); ++i) {
            std::vector<Vec3> vertices;
            for (const Vec3& v : proxy->polygons[i]) vertices.push_back(worldFromObject.applyPoint(v) - lobe.origin);
            if (mirrored) std::reverse(vertices.begin(), vertices.end());
            const lobe::LightPolygon polygon = lobe::makeLightPolygon(
                vertices, proxy->twoSided, a.label + ": light proxy polygon " + std::to_string(i) + " in the render pose");
            lobe.polygons.push_back(detail::lobeLanePolygon(lobe::toFloat(polygon)));
            lobe.exactPolygons.push_back(polygon);
        }
    } else {
        const double s0 = length(c0), s1 = length(c1), s2 = length(c2);
        const double scale = (s0 + s1 + s2) / 3;
        if (std::abs(s0 - scale) > 1e-6 * scale || std::abs(s1 - scale) > 1e-6 * scale ||
            std::abs(s2 - scale) > 1e-6 * scale || std::abs(dot(c0, c1)) > 1e-6 * scale * scale ||
            std::abs(dot(c1, c2)) > 1e-6 * scale * scale || std::abs(dot(c0, c2)) > 1e-6 * scale * scale) {
            note.text = "the pose scales non-uniformly, which a sphere proxy cannot follow: the plain SH product";
            return;
        }
        const Vec3 centre = worldFromObject.applyPoint(proxy->centre) - lobe.origin;
        lobe.sphere = detail::lobeLaneSphere(lobe::Vec3f(centre), float(proxy->radius * scale));
    }
    slot.lobe = std::move(lobe);
    note.usesProxy = true;
    note.text = "light proxy " + describe(*proxy);
}

// Whether the linear part of a pose is a rotation times one scale (returned).
bool similarityScale(const Mat3& m, double& scale) {
    const Vec3 c0(m.m[0][0], m.m[1][0], m.m[2][0]), c1(m.m[0][1], m.m[1][1], m.m[2][1]),
        c2(m.m[0][2], m.m[1][2], m.m[2][2]);
    const double s0 = length(c0), s1 = length(c1), s2 = length(c2);
    scale = (s0 + s1 + s2) / 3;
    return std::abs(s0 - scale) <= 1e-6 * scale && std::abs(s1 - scale) <= 1e-6 * scale &&
           std::abs(s2 - scale) <= 1e-6 * scale && std::abs(dot(c0, c1)) <= 1e-6 * scale * scale &&
           std::abs(dot(c1, c2)) <= 1e-6 * scale * scale && std::abs(dot(c0, c2)) <= 1e-6 * scale * scale;
}

// The object's occluder proxy (format/SPEC.md §6.9, object frame) in the
// render pose: a half-space n·p ≤ d of the object frame is (Bᵀn)·q ≤ d − n·b
// in the render frame, with p = B·q + b the inverse pose (any affine pose
// keeps a polytope convex); a sphere needs a similarity.
void prepareOccluder(ObjectSlot& slot, const Affine& worldFromObject) {
    const std::optional<OccluderProxy>& proxy = slot.oof->field.metadata.occluderProxy;
    if (!proxy || proxy->method == OccluderProxy::Method::None) return;
    Affine objectFromWorld;
    if (!invert(worldFromObject, objectFromWorld)) {
        slot.occluderNote = "the pose is singular";
        return;
    }
    const Mat3 bt = objectFromWorld.linear.transposed();
    PosedOccluder posed;
    auto addPlane = [&](std::vector<lobe::Plane>& planes, const Vec3& n, double d) {
        const Vec3 normal = bt * n;
        const double norm = length(normal);
        planes.push_back({normal / norm, (d - dot(n, objectFromWorld.translation)) / norm});
    };
    for (const OccluderProxy::Box& box : proxy->boxes) {
        std::vector<lobe::Plane> planes;
        for (int i = 0; i < 3; ++i) {
            const Vec3& axis = box.axes[i];
            addPlane(planes, axis, dot(axis, box.centre) + box.halfExtents[i]);
            addPlane(planes, -axis, -dot(axis, box.centre) + box.halfExtents[i]);
        }
        posed.polytopes.push_back(std::move(planes));
    }
    for (const OccluderProxy::Hull& hull : proxy->hulls) {
        std::vector<lobe::Plane> planes;
        for (std::size_t i = 0; i < hull.normals.size(); ++i)
            addPlane(planes, hull.normals[i], hull.offsets[i]);
        posed.polytopes.push_back(std::move(planes));
    }
    if (!proxy->spheres.empty()) {
        double scale = 1;
        if (!similarityScale(worldFromObject.linear, scale)) {
            slot.occluderNote = "the pose scales non-uniformly, which a sphere piece cannot follow";
            return;
        }
        for (const OccluderProxy::Sphere& sphere : proxy->spheres)
            posed.spheres.push_back({worldFromObject.applyPoint(sphere.centre), sphere.radius * scale});
    }
    slot.occluder = std::move(posed);
}

// The occluder proxies of the other objects, prepared for each polygon of
// light `l` (occluder_clip.h: clipped to the light's sides). A light whose
// occluders cannot be prepared (e.g. more silhouettes than occluder_clip
// supports) keeps the SH ratio for all of them, and its note says so.
void prepareShadowers(std::vector<ObjectSlot>& objects, int l) {
    ObjectSlot& slot = objects[std::size_t(l)];
    LightLobe& lobe = *slot.lobe;
    lobe.proxied.assign(objects.size(), 0);
    if (lobe.exactPolygons.empty()) return;
    std::vector<lobe::ConvexPolytope> polytopes;
    std::vector<lobe::OccluderSphere> spheres;
    std::vector<int> polytopeOwner, sphereOwner;
    std::vector<std::string> skipped;
    try {
        for (std::size_t o = 0; o < objects.size(); ++o) {
            if (int(o) == l) continue;
            if (!objects[o].occluderNote.empty())
                skipped.push_back(objects[o].name + ": " + objects[o].occluderNote);
            if (!objects[o].occluder) continue;
            const PosedOccluder& posed = *objects[o].occluder;
            for (const std::vector<lobe::Plane>& planes : posed.polytopes) {
                std::vector<lobe::Plane> local = planes;
                for (lobe::Plane& plane : local) plane.offset -= dot(plane.normal, lobe.origin);
                polytopes.push_back(lobe::makeConvexPolytope(
                    local, objects[o].oof->label + ": occluder proxy of \"" + objects[o].name + "\""));
                polytopeOwner.push_back(int(o));
            }
            for (const lobe::OccluderSphere& sphere : posed.spheres) {
                spheres.push_back({sphere.center - lobe.origin, sphere.radius});
                sphereOwner.push_back(int(o));
            }
            lobe.proxied[o] = 1;
        }
        for (std::size_t i = 0; i < lobe.exactPolygons.size(); ++i) {
            const lobe::LightPolygon& polygon = lobe.exactPolygons[i];
            // All at once: refuses more silhouettes than occluder_clip supports.
            (void)lobe::prepareOccluders(polygon, polytopes, spheres, slot.srf->label);
            // Then object by object, so that each piece knows its object.
            lobe::LightOccluders prepared;
            PolygonShadowers shadowers;
            shadowers.polygon = lobe::toFloat(polygon);
            std::size_t p = 0, q = 0;
            for (std::size_t o = 0; o < objects.size(); ++o) {
                const std::size_t p0 = p, q0 = q;
                while (p < polytopes.size() && polytopeOwner[p] == int(o)) ++p;
                while (q < spheres.size() && sphereOwner[q] == int(o)) ++q;
                if (p == p0 && q == q0) continue;
                const lobe::LightOccluders mine = lobe::prepareOccluders(
                    polygon, std::span(polytopes).subspan(p0, p - p0), std::span(spheres).subspan(q0, q - q0),
                    slot.srf->label);
                for (const lobe::Occluder& occluder : mine.front) prepared.front.push_back(occluder);
                for (const lobe::Occluder& occluder : mine.back) prepared.back.push_back(occluder);
                shadowers.frontOwner.insert(shadowers.frontOwner.end(), mine.front.size(), int(o));
                shadowers.backOwner.insert(shadowers.backOwner.end(), mine.back.size(), int(o));
            }
            shadowers.occluders = lobe::toFloat(prepared);
            lobe.shadowers.push_back(std::move(shadowers));
        }
    } catch (const Error& e) {
        lobe.shadowers.clear();
        for (const lobe::LightPolygon& polygon : lobe.exactPolygons)
            lobe.shadowers.push_back({lobe::toFloat(polygon), {}, {}, {}});
        lobe.proxied.assign(objects.size(), 0);
        slot.note.text +=
            "; occluder proxies not used (" + std::string(e.what()) + "): every occluder by the SH ratio";
        return;
    }
    for (std::uint8_t p : lobe.proxied) lobe.anyProxied |= p != 0;
    int count = 0;
    for (std::uint8_t p : lobe.proxied) count += p;
    if (lobe.anyProxied)
        slot.note.text += "; the occluder proxies of " + std::to_string(count) +
                          (count == 1 ? " object" : " objects") + " clip it exactly";
    for (const std::string& why : skipped)
        slot.note.text += "; occluder proxy of " + why + ": its OOF is used";
}

} // namespace

ObjectBounds boundsOfPoints(const std::vector<Vec3>& points) {
    ObjectBounds b;
    const double inf = std::numeric_limits<double>::infinity();
    b.boxMin = Vec3(inf, inf, inf);
    b.boxMax = Vec3(-inf, -inf, -inf);
    for (const Vec3& v : points)
        for (int k = 0; k < 3; ++k) {
            b.boxMin[k] = std::min(b.boxMin[k], v[k]);
            b.boxMax[k] = std::max(b.boxMax[k], v[k]);
        }
    // A margin for float rounding of the points the renderer passes in.
    double largestMargin = 0;
    for (int k = 0; k < 3; ++k) {
        const double margin = 1e-5 * (1 + std::abs(b.boxMin[k]) + std::abs(b.boxMax[k]));
        b.boxMin[k] -= margin;
        b.boxMax[k] += margin;
        largestMargin = std::max(largestMargin, margin);
    }
    b.sphereCentre = (b.boxMin + b.boxMax) * 0.5;
    for (const Vec3& v : points) b.sphereRadius = std::max(b.sphereRadius, length(v - b.sphereCentre));
    b.sphereRadius = b.sphereRadius * (1 + 1e-6) + largestMargin;
    return b;
}

struct FieldEvaluator::LobeContext {
    detail::LobeLaneTable edge{};
    detail::LobeLaneCapTable cap{};
    const detail::LobeLaneTable* edgeTable = nullptr;
    const detail::LobeLaneCapTable* capTable = nullptr;
    const Vec3* directions = nullptr;
    const int* viewOf = nullptr;
    // Occluder clipping: the scalar tables of g (airlight), or the surface
    // normals (irradianceMany: Lambert's irradiance instead of the lobe).
    const lobe::HgEdgeTable* hgEdge = nullptr;
    const lobe::HgCapTable* hgCap = nullptr;
    const Vec3* normals = nullptr;
};

struct FieldEvaluator::Impl {
    int order = 0;
    std::vector<ObjectSlot> objects; // object order
    std::vector<int> lights;         // indices into objects
    std::vector<int> nonLights;
    int maxStride = 0;
    bool anyClipping = false;       // some light is clipped by occluder proxies
    bool anySphereOccluder = false; // some occluder proxy has a sphere piece
};

FieldEvaluator::FieldEvaluator(std::vector<Object> objects) : mImpl(std::make_unique<Impl>()) {
    Impl& impl = *mImpl;
    impl.objects.resize(objects.size());
    std::string firstLabel;
    auto checkOrder = [&](const Asset& a) {
        if (impl.order == 0) {
            impl.order = a.field.shOrder;
            firstLabel = a.label;
        } else if (a.field.shOrder != impl.order) {
            throw Error(a.label + ": SH order L = " + std::to_string(a.field.shOrder) + " differs from " + firstLabel +
                        " (L = " + std::to_string(impl.order) + "); bake every asset with one order");
        }
        impl.maxStride = std::max(impl.maxStride, a.field.sampleStride());
    };
    for (std::size_t o = 0; o < objects.size(); ++o) {
        Object& in = objects[o];
        ObjectSlot& slot = impl.objects[o];
        slot.name = in.name;
        if (in.srf) {
            slot.srf = makeAsset(std::move(*in.srf), std::move(in.srfLabel), FieldKind::SourceRadiance, in.name,
                                 in.worldFromObject);
            checkOrder(*slot.srf);
            prepareLightLobe(slot, in.worldFromObject);
        }
        slot.oof = makeAsset(std::move(in.oof), std::move(in.oofLabel), FieldKind::ObjectOcclusion, in.name,
                             in.worldFromObject);
        checkOrder(*slot.oof);
        slot.bounds = in.bounds ? *in.bounds : layoutBounds(*slot.oof);
        prepareOccluder(slot, in.worldFromObject);
        (slot.srf ? impl.lights : impl.nonLights).push_back(int(o));
    }
    for (int l : impl.lights)
        if (impl.objects[std::size_t(l)].lobe) {
            prepareShadowers(impl.objects, l);
            impl.anyClipping |= impl.objects[std::size_t(l)].lobe->anyProxied;
        }
    for (const ObjectSlot& slot : impl.objects)
        impl.anySphereOccluder |= slot.occluder && !slot.occluder->spheres.empty();
    if (impl.order == 0) impl.order = 1;
}

FieldEvaluator::FieldEvaluator(FieldEvaluator&&) noexcept = default;
FieldEvaluator& FieldEvaluator::operator=(FieldEvaluator&&) noexcept = default;
FieldEvaluator::~FieldEvaluator() = default;

int FieldEvaluator::order() const { return mImpl->order; }
int FieldEvaluator::objectCount() const { return int(mImpl->objects.size()); }
int FieldEvaluator::lightCount() const { return int(mImpl->lights.size()); }

std::uint64_t FieldEvaluator::coefficientBytes() const {
    std::uint64_t bytes = 0;
    for (const ObjectSlot& slot : mImpl->objects)
        for (const Asset* a : {slot.srf.get(), slot.oof.get()})
            if (a) bytes += (a->field.coefficients.size() + a->scalar.size()) * sizeof(float);
    return bytes;
}

std::vector<FieldEvaluator::Support> FieldEvaluator::lightSupports() const {
    std::vector<Support> out;
    for (int l : mImpl->lights) {
        const Asset& a = *mImpl->objects[std::size_t(l)].srf;
        out.push_back({a.centreRender, a.field.layout.rMax});
    }
    return out;
}

std::vector<FieldEvaluator::LightNote> FieldEvaluator::lightNotes() const {
    std::vector<LightNote> notes;
    for (int l : mImpl->lights) notes.push_back(mImpl->objects[std::size_t(l)].note);
    return notes;
}

// Points go through integrateMany() 16 at a time ("lanes"); every per-lane
// array is structure-of-arrays, element n of lane p at [n·16 + p].
struct FieldEvaluator::Scratch::Data {
    std::vector<float> occlusion;            // objects × N × lanes: interpolated OOFs (render frame)
    std::vector<std::uint8_t> relevant;      // objects × lanes: the OOF is not ≡ 1 there
    std::vector<std::uint8_t> anyRelevant;   // objects
    std::vector<std::uint8_t> lightActive;   // objects: the SRF reaches some lane
    std::vector<std::uint8_t> inSupport;     // objects × lanes: that light's SRF may be non-zero at the lane
    std::vector<LaneCoordinates> srfCoordinates; // objects: the lanes' corners in that light's SRF
    std::vector<float> srf;                  // 3 × N × lanes
    std::vector<float> kernel;               // N × lanes
    std::vector<float> prodA, prodB, prodC, chain; // N × lanes each
    std::vector<float> prodD, prodE;         // N × lanes: the OOFs without occluder proxies
    lobe::LightOccludersF laneOccluders;     // the occluder pieces that apply at one lane
    // The lights' OOF chains: the lights in them, prefix and suffix products
    // (pointers into the buffers or to an OOF) and their lanes.
    std::vector<int> chainLights;
    std::vector<const float*> prefix, suffix;
    std::vector<float> prefixBuffer, suffixBuffer;      // (lights + 2) × N × lanes
    std::vector<std::uint8_t> prefixValid, suffixValid; // (lights + 2) × lanes
    std::vector<float> tmp, tmp2;            // maxStride: scalar evaluate() and rotation
    std::vector<float> aos;                  // lanes × maxStride: interpolated samples before the transpose
    std::vector<float> phase;                // lanes × N: inScatteringMany's kernels
    std::vector<float> unitKernel;           // N × lanes: the SH of 1 (√(4π), 0, …) in every lane
};

FieldEvaluator::Scratch::Scratch(const FieldEvaluator& evaluator) : mData(std::make_unique<Data>()) {
    const Impl& impl = *evaluator.mImpl;
    const std::size_t n = std::size_t(evaluator.coefficientCount()), objects = impl.objects.size();
    const std::size_t stride = std::max<std::size_t>(std::size_t(impl.maxStride), 3 * n);
    Data& d = *mData;
    d.occlusion.assign(objects * n * kLanes, 0.f);
    d.relevant.assign(objects * kLanes, 0);
    d.anyRelevant.assign(objects, 0);
    d.lightActive.assign(objects, 0);
    d.inSupport.assign(objects * kLanes, 0);
    d.srfCoordinates.resize(objects);
    d.srf.assign(3 * n * kLanes, 0.f);
    d.kernel.assign(n * kLanes, 0.f);
    d.prodA.assign(n * kLanes, 0.f);
    d.prodB.assign(n * kLanes, 0.f);
    d.prodC.assign(n * kLanes, 0.f);
    d.chain.assign(n * kLanes, 0.f);
    d.prodD.assign(n * kLanes, 0.f);
    d.prodE.assign(n * kLanes, 0.f);
    for (const ObjectSlot& slot : impl.objects)
        if (slot.lobe)
            for (const PolygonShadowers& shadowers : slot.lobe->shadowers) {
                d.laneOccluders.front.reserve(
                    std::max(d.laneOccluders.front.capacity(), shadowers.occluders.front.size()));
                d.laneOccluders.back.reserve(
                    std::max(d.laneOccluders.back.capacity(), shadowers.occluders.back.size()));
            }
    const std::size_t lights = impl.lights.size();
    d.chainLights.assign(lights, -1);
    d.prefix.assign(lights + 2, nullptr);
    d.suffix.assign(lights + 2, nullptr);
    d.prefixBuffer.assign((lights + 2) * n * kLanes, 0.f);
    d.suffixBuffer.assign((lights + 2) * n * kLanes, 0.f);
    d.prefixValid.assign((lights + 2) * kLanes, 0);
    d.suffixValid.assign((lights + 2) * kLanes, 0);
    d.tmp.assign(stride, 0.f);
    d.tmp2.assign(stride, 0.f);
    d.aos.assign(stride * kLanes, 0.f);
    d.phase.assign(n * kLanes, 0.f);
    d.unitKernel.assign(n * kLanes, 0.f);
    std::fill_n(d.unitKernel.begin(), kLanes, kSqrt4PiF);
}
FieldEvaluator::Scratch::~Scratch() = default;
FieldEvaluator::Scratch::Scratch(Scratch&&) noexcept = default;
FieldEvaluator::Scratch& FieldEvaluator::Scratch::operator=(Scratch&&) noexcept = default;

Vec3 FieldEvaluator::integrate(const Vec3& x, const float* kernel, int excludeObject, Scratch& scratch) const {
    Vec3 out;
    integrateMany(&x, 1, kernel, 0, excludeObject, scratch, &out);
    return out;
}

namespace {

// The corners of the lanes (render-frame points X, Y, Z) in asset a.
void coordinatesOfLanes(const LaneKernels& k, const Asset& a, const double* X, const double* Y, const double* Z,
                        int lanes, LaneCoordinates& c) {
    float dx[kLanes], dy[kLanes], dz[kLanes];
    for (int p = 0; p < kLanes; ++p) {
        const int q = p < lanes ? p : 0;
        Vec3 v(X[q], Y[q], Z[q]);
        if (a.moved) v = a.bakeFromRender.applyPoint(v);
        dx[p] = float(v.x - a.centre.x), dy[p] = float(v.y - a.centre.y), dz[p] = float(v.z - a.centre.z);
    }
    k.laneCoordinates(a.constants, dx, dy, dz, c);
}

// Whether the lane's 8 corners are all zero samples of an SRF (then its value is exactly 0).
bool cornersAllZero(const Asset& a, const LaneCoordinates& c, int p) {
    const std::int32_t stride = a.constants.stride;
    for (int k = 0; k < 8; ++k)
        if (!a.zeroSample[std::size_t(c.offset[k][p] / stride)]) return false;
    return true;
}

// Interpolates asset `a` at the lanes into soa (stride × lanes, channel-major
// like the field: [(c·N + n)·16 + p]; one channel for a monochrome SRF),
// rotated into the render frame. Lanes beyond rMax: an SRF is 0 there
// (inside = 0); an OOF follows its far-field model (Field::evaluate) when it
// has one, else it is ≡ 1 there and `inside` says so. Lanes where `wanted`
// is 0 (when given) are skipped: zero, and `inside` 0. `coordinates` are the
// lanes' corners when the caller computed them already.
void interpolateLanes(const LaneKernels& k, const Asset& a, const double* X, const double* Y, const double* Z,
                      int lanes, const std::uint8_t* wanted, const LaneCoordinates* coordinates, float* aos,
                      float* tmp, float* tmp2, std::uint8_t* inside, float* soa) {
    const int n = a.field.coefficientCount();
    const int stride = a.constants.stride;
    LaneCoordinates computed;
    if (!coordinates) coordinatesOfLanes(k, a, X, Y, Z, lanes, computed);
    const LaneCoordinates& c = coordinates ? *coordinates : computed;
    const float* data = a.monochrome ? a.scalar.data() : a.field.coefficients.data();
    const bool oof = a.field.kind == FieldKind::ObjectOcclusion;
    std::uint8_t blend[kLanes];
    for (int p = 0; p < lanes; ++p) blend[p] = (!wanted || wanted[p]) && c.inside[p];
    k.blendLanes(data, c, blend, lanes, stride, aos);
    for (int p = 0; p < lanes; ++p) {
        float* row = aos + std::size_t(p) * std::size_t(stride);
        inside[p] = std::uint8_t(c.inside[p]);
        if (wanted && !wanted[p]) {
            std::fill(row, row + stride, 0.f);
            inside[p] = 0;
            continue;
        }
        if (c.inside[p]) {
            // blended above
        } else if (oof && a.alwaysEvaluate) {
            a.field.evaluate(a.toField(Vec3(X[p], Y[p], Z[p])), row);
            inside[p] = 1;
        } else {
            std::fill(row, row + stride, 0.f);
            if (oof) row[0] = kSqrt4PiF;
            continue;
        }
        if (a.moved)
            for (int ch = 0; ch < stride / n; ++ch) {
                std::copy(row + ch * n, row + (ch + 1) * n, tmp);
                a.rotation->apply(tmp, tmp2);
                std::copy(tmp2, tmp2 + n, row + ch * n);
            }
    }
    static_assert(kLanes == 16);
    if (stride % 16 == 0) {
        std::fill(aos + std::size_t(lanes) * std::size_t(stride), aos + std::size_t(kLanes) * std::size_t(stride), 0.f);
        for (int e = 0; e < stride; e += 16) {
            const float* rows[16];
            for (int p = 0; p < 16; ++p) rows[p] = aos + std::size_t(p) * std::size_t(stride) + std::size_t(e);
            k.transpose16(rows, soa + std::size_t(e) * kLanes);
        }
    } else {
        for (int e = 0; e < stride; ++e) {
            float* dst = soa + std::size_t(e) * kLanes;
            for (int p = 0; p < lanes; ++p) dst[p] = aos[std::size_t(p) * std::size_t(stride) + std::size_t(e)];
            for (int p = lanes; p < kLanes; ++p) dst[p] = 0.f;
        }
    }
    for (int p = lanes; p < kLanes; ++p) inside[p] = 0;
}

// dst = lanes where `relevant`: (valid ? cur ⊗ occ : occ), elsewhere cur;
// then valid |= relevant. dst may alias cur; tmp is scratch.
void multiplyLanes(const LaneKernels& k, const sh::ProductPlan& plan, int n, const float* cur, const float* occ,
                   const std::uint8_t* relevant, std::uint8_t* valid, float* tmp, float* dst) {
    bool anyProduct = false;
    for (int p = 0; p < kLanes; ++p) anyProduct |= relevant[p] && valid[p];
    if (anyProduct) plan.productLanes(cur, occ, tmp, kLanes);
    k.selectLanes(n, relevant, valid, tmp, occ, cur, dst);
    for (int p = 0; p < kLanes; ++p) valid[p] = valid[p] | relevant[p];
}

} // namespace

// Inclusion–exclusion depth of the occluder clipping (occluder_clip.h):
// exact for two overlapping silhouettes.
constexpr int kClipDepth = 2;

// The stages of one 16-lane block of integrateMany.
struct FieldEvaluator::LaneBlock {
    const Impl& impl;
    Scratch::Data& s;
    const LaneKernels& k;
    const sh::ProductPlan& plan;
    int n;
    std::size_t block; // N × lanes
    int excludeObject;
    int lanes = 0;
    double X[kLanes] = {}, Y[kLanes] = {}, Z[kLanes] = {};
    int activeLights = 0;
    int chainLength = 0; // m: lights whose OOF some lane needs
    int prefixDone = 0, suffixDone = 0;
    bool sharedKernelLoaded = false;
    // The proxy method (inScatteringMany): the lobe tables of its g, the lobe
    // kernels, and the lanes' view directions; null: the plain product only.
    const detail::LobeLaneTable* edgeTable = nullptr;
    const detail::LobeLaneCapTable* capTable = nullptr;
    const detail::LobeKernels* lobeKernels = nullptr;
    float vx[kLanes] = {}, vy[kLanes] = {}, vz[kLanes] = {};
    // Occluder clipping (occluder_clip.h): on or off, the scalar tables, and
    // in surface mode (irradianceMany) the lanes' normals.
    bool occluderProxies = false;
    bool surface = false;
    const lobe::HgEdgeTable* hgEdge = nullptr;
    const lobe::HgCapTable* hgCap = nullptr;
    float nx[kLanes] = {}, ny[kLanes] = {}, nz[kLanes] = {};

    bool usesLobe(int l) const {
        const std::optional<LightLobe>& lobe = impl.objects[std::size_t(l)].lobe;
        if (surface) return lobe && !lobe->shadowers.empty();
        return edgeTable && lobe.has_value();
    }

    // Whether object o's OOF applies at lane p (set by interpolateOccluders).
    bool appliesAt(int o, int p) const {
        return s.anyRelevant[std::size_t(o)] && s.relevant[std::size_t(o) * kLanes + std::size_t(p)];
    }
    // The occluder pieces of `shadowers` whose object's OOF applies at lane
    // p: all of them, or the applying ones copied into the scratch.
    const lobe::LightOccludersF& occludersAt(const PolygonShadowers& shadowers, int p) {
        bool all = true;
        for (int o : shadowers.frontOwner) all = all && appliesAt(o, p);
        for (int o : shadowers.backOwner) all = all && appliesAt(o, p);
        if (all) return shadowers.occluders;
        lobe::LightOccludersF& out = s.laneOccluders;
        out.front.clear();
        out.back.clear();
        for (std::size_t i = 0; i < shadowers.frontOwner.size(); ++i)
            if (appliesAt(shadowers.frontOwner[i], p)) out.front.push_back(shadowers.occluders.front[i]);
        for (std::size_t i = 0; i < shadowers.backOwner.size(); ++i)
            if (appliesAt(shadowers.backOwner[i], p)) out.back.push_back(shadowers.occluders.back[i]);
        return out;
    }

    // Lights whose SRF reaches some lane; returns how many.
    int findActiveLights() {
        activeLights = 0;
        for (int l : impl.lights) {
            s.lightActive[std::size_t(l)] = 0;
            std::uint8_t* support = s.inSupport.data() + std::size_t(l) * kLanes;
            std::fill(support, support + kLanes, std::uint8_t(0));
            if (l == excludeObject) continue;
            const Asset& a = *impl.objects[std::size_t(l)].srf;
            LaneCoordinates& c = s.srfCoordinates[std::size_t(l)];
            coordinatesOfLanes(k, a, X, Y, Z, lanes, c);
            for (int p = 0; p < lanes; ++p) {
                const Vec3 d = a.toField(Vec3(X[p], Y[p], Z[p])) - a.centre;
                support[p] = dot(d, d) <= a.rMax2 && !(c.inside[p] && cornersAllZero(a, c, p));
                s.lightActive[std::size_t(l)] |= support[p];
            }
            activeLights += s.lightActive[std::size_t(l)];
        }
        return activeLights;
    }

    // Interpolated OOFs that some active light sees. An object that cannot
    // lie between x and a light has O(x, ω) = 1 wherever that light's
    // S(x, ω) ≠ 0, so the exact product is S itself and the OOF is skipped
    // at x: that costs nothing, removes the SH ringing of a product with ≈ 1,
    // and drops what the plain product of the paper's eq. (4) would wrongly
    // include, an object behind the light along ω.
    void interpolateOccluders() {
        for (std::size_t o = 0; o < impl.objects.size(); ++o) {
            s.anyRelevant[o] = 0;
            if (int(o) == excludeObject) continue;
            const ObjectSlot& occluder = impl.objects[o];
            if (occluder.srf && activeLights - s.lightActive[o] == 0) continue; // only its own light would see it
            std::uint8_t between[kLanes] = {};
            bool anyBetween = false;
            for (int l : impl.lights) {
                if (!s.lightActive[std::size_t(l)] || l == int(o)) continue;
                const ObjectBounds& light = impl.objects[std::size_t(l)].bounds;
                const std::uint8_t* support = s.inSupport.data() + std::size_t(l) * kLanes;
                for (int p = 0; p < lanes; ++p) {
                    if (!support[p] || between[p]) continue;
                    between[p] = mayLieBetween(Vec3(X[p], Y[p], Z[p]), light, occluder.bounds);
                    anyBetween |= between[p] != 0;
                }
            }
            if (!anyBetween) continue;
            std::uint8_t* relevant = s.relevant.data() + o * kLanes;
            interpolateLanes(k, *occluder.oof, X, Y, Z, lanes, between, nullptr, s.aos.data(), s.tmp.data(),
                             s.tmp2.data(), relevant, s.occlusion.data() + o * block);
            for (int p = 0; p < lanes; ++p) {
                relevant[p] &= between[p];
                s.anyRelevant[o] |= relevant[p];
            }
        }
    }

    // The kernel, structure-of-arrays (once per call when it is shared).
    void gatherKernels(const float* kernels, int kernelStride, const int* kernelOf, int first) {
        static_assert(kLanes == 16);
        auto kernelRow = [&](int point) {
            return kernels + std::size_t(kernelOf ? kernelOf[point] : point) * std::size_t(kernelStride);
        };
        if (kernelStride != 0 && lanes == kLanes && n % 16 == 0) {
            for (int e = 0; e < n; e += 16) {
                const float* rows[16];
                for (int p = 0; p < 16; ++p) rows[p] = kernelRow(first + p) + e;
                k.transpose16(rows, s.kernel.data() + std::size_t(e) * kLanes);
            }
        } else if (kernelStride != 0) {
            for (int c = 0; c < n; ++c)
                for (int p = 0; p < kLanes; ++p)
                    s.kernel[std::size_t(c) * kLanes + std::size_t(p)] = p < lanes ? kernelRow(first + p)[c] : 0.f;
        } else if (!sharedKernelLoaded) {
            sharedKernelLoaded = true;
            for (int c = 0; c < n; ++c)
                for (int p = 0; p < kLanes; ++p) s.kernel[std::size_t(c) * kLanes + std::size_t(p)] = kernels[c];
        }
    }

    // Multiplies the OOF of object o into `product` (truncated after each
    // factor). The first factor is used in place: lanes where it is not
    // relevant are not `valid` and never read. Products alternate between
    // bufferA and bufferB.
    void multiplyFactor(const float*& product, std::uint8_t* valid, int o, float* bufferA, float* bufferB) {
        const float* factor = s.occlusion.data() + std::size_t(o) * block;
        const std::uint8_t* relevant = s.relevant.data() + std::size_t(o) * kLanes;
        if (!product) {
            product = factor;
            std::copy(relevant, relevant + kLanes, valid);
            return;
        }
        float* next = product == bufferA ? bufferB : bufferA;
        multiplyLanes(k, plan, n, product, factor, relevant, valid, s.prodC.data(), next);
        product = next;
    }

    // Like multiplyFactor, into buffer `into` (kept: later lights read it).
    const float* multiplyInto(const float* product, const std::uint8_t* productValid, const float* factor,
                              const std::uint8_t* factorValid, float* into, std::uint8_t* valid) {
        std::copy(productValid, productValid + kLanes, valid);
        if (!product) {
            std::copy(factorValid, factorValid + kLanes, valid);
            return factor;
        }
        if (!factor) return product;
        multiplyLanes(k, plan, n, product, factor, factorValid, valid, s.prodC.data(), into);
        return into;
    }

    // The chains of the lights' OOFs some lane needs, in object order r_1 …
    // r_m. Light r_t sees every other light's OOF: P_{t−1} ⊗ Q_{t+1}, with
    // prefix products P_t = base ⊗ O_{r_1} ⊗ … ⊗ O_{r_t} (base: the product
    // of the relevant non-light OOFs) and suffix products Q_t = O_{r_t} ⊗
    // (… ⊗ O_{r_m}): O(m) products instead of O(m²) (a light whose OOF no
    // lane needs sees P_m). Each carries the lanes where it is not ≡ 1.
    // Products are formed lazily by prefixUpTo / suffixDownTo.
    void startChains() {
        std::uint8_t baseValid[kLanes] = {};
        const float* base = nullptr;
        for (int o : impl.nonLights)
            if (s.anyRelevant[std::size_t(o)]) multiplyFactor(base, baseValid, o, s.prodA.data(), s.prodB.data());
        chainLength = 0;
        for (int o : impl.lights)
            if (s.anyRelevant[std::size_t(o)]) s.chainLights[std::size_t(chainLength++)] = o;
        const int m = chainLength;
        s.prefix[0] = base;
        std::copy(baseValid, baseValid + kLanes, s.prefixValid.data());
        s.suffix[std::size_t(m) + 1] = nullptr;
        std::fill(s.suffixValid.data() + std::size_t(m + 1) * kLanes, s.suffixValid.data() + std::size_t(m + 2) * kLanes,
                  std::uint8_t(0));
        prefixDone = 0, suffixDone = m + 1; // P_0 … P_prefixDone and Q_suffixDone … Q_{m+1} exist
    }
    void prefixUpTo(int t) {
        for (; prefixDone < t; ++prefixDone) {
            const int o = s.chainLights[std::size_t(prefixDone)];
            s.prefix[std::size_t(prefixDone) + 1] =
                multiplyInto(s.prefix[std::size_t(prefixDone)], s.prefixValid.data() + std::size_t(prefixDone) * kLanes,
                             s.occlusion.data() + std::size_t(o) * block, s.relevant.data() + std::size_t(o) * kLanes,
                             s.prefixBuffer.data() + std::size_t(prefixDone + 1) * block,
                             s.prefixValid.data() + std::size_t(prefixDone + 1) * kLanes);
        }
    }
    void suffixDownTo(int t) {
        for (; suffixDone > t; --suffixDone) {
            const int o = s.chainLights[std::size_t(suffixDone - 2)];
            s.suffix[std::size_t(suffixDone) - 1] =
                multiplyInto(s.suffix[std::size_t(suffixDone)], s.suffixValid.data() + std::size_t(suffixDone) * kLanes,
                             s.occlusion.data() + std::size_t(o) * block, s.relevant.data() + std::size_t(o) * kLanes,
                             s.suffixBuffer.data() + std::size_t(suffixDone - 1) * block,
                             s.suffixValid.data() + std::size_t(suffixDone - 1) * kLanes);
        }
    }
    // The occlusion light l sees (never its own OOF: its self-occlusion is in its SRF).
    const float* occlusionOf(int l, std::uint8_t* valid) {
        const int m = chainLength;
        const int t =
            int(std::find(s.chainLights.begin(), s.chainLights.begin() + m, l) - s.chainLights.begin()) + 1;
        if (t > m) { // its OOF is in no chain
            prefixUpTo(m);
            std::copy(s.prefixValid.data() + std::size_t(m) * kLanes, s.prefixValid.data() + std::size_t(m + 1) * kLanes,
                      valid);
            return s.prefix[std::size_t(m)];
        }
        prefixUpTo(t - 1);
        suffixDownTo(t + 1);
        return multiplyInto(s.prefix[std::size_t(t) - 1], s.prefixValid.data() + std::size_t(t - 1) * kLanes,
                            s.suffix[std::size_t(t) + 1], s.suffixValid.data() + std::size_t(t + 1) * kLanes,
                            s.chain.data(), valid);
    }

    // The product of the OOFs light l sees except those its occluder proxies
    // stand for (each occluder counted once: clipped exactly, or in V).
    const float* unproxiedOcclusionOf(int l, std::uint8_t* valid) {
        const std::vector<std::uint8_t>& proxied = impl.objects[std::size_t(l)].lobe->proxied;
        const float* product = nullptr;
        std::fill(valid, valid + kLanes, std::uint8_t(0));
        for (int o : impl.nonLights)
            if (s.anyRelevant[std::size_t(o)] && !proxied[std::size_t(o)])
                multiplyFactor(product, valid, o, s.prodD.data(), s.prodE.data());
        for (int o : impl.lights)
            if (o != l && s.anyRelevant[std::size_t(o)] && !proxied[std::size_t(o)])
                multiplyFactor(product, valid, o, s.prodD.data(), s.prodE.data());
        return product;
    }

    // Light l's SRF `a` at the lanes of its support, into s.srf; `inside`
    // gets the lanes within its shells.
    void interpolateSrf(int l, const Asset& a, std::uint8_t* inside) {
        interpolateLanes(k, a, X, Y, Z, lanes, s.inSupport.data() + std::size_t(l) * kLanes,
                         &s.srfCoordinates[std::size_t(l)], s.aos.data(), s.tmp.data(), s.tmp2.data(), inside,
                         s.srf.data());
    }

    // Adds light l's U·R to result (InScatterMethod::Proxy): U_c =
    // √(4π)·S_c,00·I/Ω from the exact lobe I over the proxy and its solid
    // angle Ω, R_c = clamp(S_c·V / (√(4π)·S_c,00), 0, 1), V the occlusion the
    // light sees (S_c·V is S_c·1 = √(4π)·S_c,00 where no OOF applies: R = 1).
    void shadeLightProxy(int l, double (*result)[kLanes]) {
        const ObjectSlot& slot = impl.objects[std::size_t(l)];
        const Asset& a = *slot.srf;
        const LightLobe& lobe = *slot.lobe;
        std::uint8_t srfInside[kLanes];
        interpolateSrf(l, a, srfInside);
        // Occluder clipping: the lanes where some occluder proxy of this light applies.
        const bool clip = occluderProxies && lobe.anyProxied;
        std::uint8_t clipLane[kLanes] = {};
        if (clip)
            for (int p = 0; p < lanes; ++p)
                for (std::size_t o = 0; o < impl.objects.size() && !clipLane[p]; ++o)
                    clipLane[p] = lobe.proxied[o] && appliesAt(int(o), p);
        std::uint8_t valid[kLanes];
        const float* occlusion = clip ? unproxiedOcclusionOf(l, valid) : occlusionOf(l, valid);
        bool anyValid = false;
        for (int p = 0; p < kLanes; ++p) anyValid |= valid[p] != 0;
        const int channels = a.monochrome ? 1 : 3;
        float visible[3 * kLanes];
        k.shadeLanes(s.srf.data(), channels, n, occlusion, s.unitKernel.data(), valid, anyValid, visible);
        float x[kLanes], y[kLanes], z[kLanes];
        for (int p = 0; p < kLanes; ++p) {
            const int q = p < lanes ? p : 0;
            x[p] = float(X[q] - lobe.origin.x), y[p] = float(Y[q] - lobe.origin.y), z[p] = float(Z[q] - lobe.origin.z);
        }
        double integral[kLanes] = {}, solidAngle[kLanes] = {};
        float partI[kLanes], partOmega[kLanes];
        auto accumulate = [&] {
            for (int p = 0; p < kLanes; ++p) integral[p] += partI[p], solidAngle[p] += partOmega[p];
        };
        if (surface) {
            // Lambert's irradiance of the (clipped) polygons in place of the lobe.
            for (int p = 0; p < lanes; ++p) {
                if (!srfInside[p]) continue;
                const lobe::Vec3f xp(x[p], y[p], z[p]), np(nx[p], ny[p], nz[p]);
                for (const PolygonShadowers& shadowers : lobe.shadowers) {
                    solidAngle[p] += double(lobe::solidAngle(shadowers.polygon, xp));
                    integral[p] += double(clipLane[p] ? lobe::visibleIrradiance(shadowers.polygon,
                                                                                occludersAt(shadowers, p), xp,
                                                                                np, kClipDepth)
                                                            .visible
                                                      : lobe::polygonIrradiance(shadowers.polygon, xp, np));
                }
            }
        }
        for (std::size_t i = 0; i < lobe.polygons.size() && !surface; ++i) {
            lobeKernels->polygonLobeLanes(lobe.polygons[i], *edgeTable, x, y, z, vx, vy, vz, partI,
                                          partOmega);
            if (clip)
                for (int p = 0; p < lanes; ++p) {
                    if (!clipLane[p] || !srfInside[p] || !(partI[p] > 0)) continue;
                    const PolygonShadowers& shadowers = lobe.shadowers[i];
                    partI[p] *=
                        lobe::visibleLobe(shadowers.polygon, occludersAt(shadowers, p),
                                          lobe::Vec3f(x[p], y[p], z[p]), lobe::Vec3f(vx[p], vy[p], vz[p]),
                                          *hgEdge, hgCap, kClipDepth)
                            .ratio();
                }
            accumulate();
        }
        if (lobe.sphere && !surface) {
            lobeKernels->sphereLobeLanes(*lobe.sphere, *capTable, x, y, z, vx, vy, vz, partI, partOmega);
            accumulate();
        }
        for (int ch = 0; ch < 3; ++ch) {
            const int c = a.monochrome ? 0 : ch;
            const double scale = a.monochrome ? double(a.colour[ch]) : 1.0;
            for (int p = 0; p < lanes; ++p) {
                const double dc = kSqrt4PiF * double(s.srf[std::size_t(c * n) * kLanes + std::size_t(p)]);
                if (!srfInside[p] || !(dc > 0) || !(solidAngle[p] > 0)) continue;
                const double seen = std::clamp(double(visible[c * kLanes + p]), 0.0, dc); // dc·R
                result[ch][p] += integral[p] / solidAngle[p] * seen * scale;
            }
        }
    }

    // Adds light l's Σ_ijk Γ_ijk S_i O_j k_k to result: S · (O·k)_N, exact
    // because S is band-limited to N (Zhou et al. 2005); k alone where no OOF applies.
    void shadeLight(int l, double (*result)[kLanes]) {
        const Asset& a = *impl.objects[std::size_t(l)].srf;
        std::uint8_t srfInside[kLanes];
        interpolateSrf(l, a, srfInside);
        std::uint8_t valid[kLanes];
        const float* occlusion = occlusionOf(l, valid);
        bool anyValid = false;
        for (int p = 0; p < kLanes; ++p) anyValid |= valid[p] != 0;
        if (anyValid) plan.productLanes(occlusion, s.kernel.data(), s.prodC.data(), kLanes);
        const int channels = a.monochrome ? 1 : 3;
        float sums[3 * kLanes];
        k.shadeLanes(s.srf.data(), channels, n, s.prodC.data(), s.kernel.data(), valid, anyValid, sums);
        for (int ch = 0; ch < 3; ++ch) {
            const float* sum = sums + (a.monochrome ? 0 : ch) * kLanes;
            const double scale = a.monochrome ? double(a.colour[ch]) : 1.0;
            for (int p = 0; p < lanes; ++p)
                if (srfInside[p]) result[ch][p] += double(sum[p]) * scale;
        }
    }
};

// The evaluation of integrateMany and inScatteringMany: per 16 lanes, the
// lights that reach them, the occluders between, the kernels (where some
// light takes the plain product), the chains, and each light's shading.
void FieldEvaluator::evaluateBlocks(const Vec3* points, int count, const float* kernels, int kernelStride,
                                    const int* kernelOf, int excludeObject, const LobeContext* lobe, Scratch& scratch,
                                    Vec3* out, bool useOccluderProxies) const {
    const int n = mImpl->order * mImpl->order;
    LaneBlock b{*mImpl, *scratch.mData, detail::laneKernels(), sh::productPlan(mImpl->order), n,
                std::size_t(n) * kLanes, excludeObject};
    if (lobe) {
        b.edgeTable = lobe->edgeTable;
        b.capTable = lobe->capTable;
        b.lobeKernels = &detail::lobeKernels();
        b.occluderProxies = useOccluderProxies;
        b.surface = lobe->normals != nullptr;
        b.hgEdge = lobe->hgEdge;
        b.hgCap = lobe->hgCap;
    }
    for (int first = 0; first < count; first += kLanes) {
        b.lanes = std::min(kLanes, count - first);
        for (int p = 0; p < b.lanes; ++p)
            b.X[p] = points[first + p].x, b.Y[p] = points[first + p].y, b.Z[p] = points[first + p].z;
        if (b.findActiveLights() == 0) { // nothing else matters where no light reaches
            for (int p = 0; p < b.lanes; ++p) out[first + p] = Vec3();
            continue;
        }
        b.interpolateOccluders();
        bool anyPlain = false;
        for (int l : mImpl->lights) anyPlain |= b.s.lightActive[std::size_t(l)] && !b.usesLobe(l);
        if (anyPlain) b.gatherKernels(kernels, kernelStride, kernelOf, first);
        if (lobe && lobe->directions)
            for (int p = 0; p < kLanes; ++p) {
                const int q = first + (p < b.lanes ? p : 0);
                const Vec3& d = lobe->directions[lobe->viewOf ? lobe->viewOf[q] : q];
                b.vx[p] = float(d.x), b.vy[p] = float(d.y), b.vz[p] = float(d.z);
            }
        if (lobe && lobe->normals)
            for (int p = 0; p < kLanes; ++p) {
                const Vec3& nrm = lobe->normals[first + (p < b.lanes ? p : 0)];
                b.nx[p] = float(nrm.x), b.ny[p] = float(nrm.y), b.nz[p] = float(nrm.z);
            }
        b.startChains();
        double result[3][kLanes] = {};
        for (int l : mImpl->lights) {
            if (!b.s.lightActive[std::size_t(l)]) continue;
            if (b.usesLobe(l))
                b.shadeLightProxy(l, result);
            else
                b.shadeLight(l, result);
        }
        for (int p = 0; p < b.lanes; ++p) out[first + p] = Vec3(result[0][p], result[1][p], result[2][p]);
    }
}

void FieldEvaluator::integrateMany(const Vec3* points, int count, const float* kernels, int kernelStride,
                                   int excludeObject, Scratch& scratch, Vec3* out, const int* kernelOf) const {
    evaluateBlocks(points, count, kernels, kernelStride, kernelOf, excludeObject, nullptr, scratch, out);
}

void FieldEvaluator::phaseCoefficients(const Vec3& v, double g, float* out) const {
    const int order = mImpl->order;
    float y[sh::kMaxOrder * sh::kMaxOrder];
    sh::evaluateBasis(order, float(v.x), float(v.y), float(v.z), y);
    float gl = 1;
    for (int l = 0; l < order; ++l) {
        for (int m = -l; m <= l; ++m) out[sh::index(l, m)] = gl * y[sh::index(l, m)];
        gl *= float(g);
    }
}

void FieldEvaluator::cosineCoefficients(const Vec3& normal, float* out) const {
    const int order = mImpl->order;
    static thread_local int cachedOrder = 0;
    static thread_local sh::ZonalKernel kernel;
    if (cachedOrder != order) {
        kernel = sh::clampedCosineKernel(order);
        cachedOrder = order;
    }
    double c[sh::kMaxOrder * sh::kMaxOrder];
    sh::kernelCoefficients(order, kernel, normal, c);
    for (int i = 0; i < order * order; ++i) out[i] = float(c[i]);
}

void FieldEvaluator::inScatteringMany(const Vec3* points, int count, const PointViews& views, double sigmaS,
                                      double g, InScatterMethod method, Scratch& scratch, Vec3* out,
                                      bool useOccluderProxies) const {
    const int n = coefficientCount();
    // The lobe tables of g (built once per process and g).
    std::optional<LobeContext> lobe;
    if (method == InScatterMethod::Proxy && std::abs(g) <= lobe::kMaxTableG) {
        bool anyLobe = false, anySphere = false;
        for (int l : mImpl->lights) {
            const std::optional<LightLobe>& light = mImpl->objects[std::size_t(l)].lobe;
            anyLobe |= light.has_value();
            anySphere |= light && light->sphere;
        }
        if (anyLobe) {
            lobe.emplace();
            lobe->edge = detail::lobeLaneTable(lobe::HgEdgeTable::get(g));
            lobe->edgeTable = &lobe->edge;
            if (anySphere) {
                lobe->cap = detail::lobeLaneCapTable(lobe::HgCapTable::get(g));
                lobe->capTable = &lobe->cap;
            }
            lobe->directions = views.directions;
            lobe->viewOf = views.viewOf;
            if (useOccluderProxies && mImpl->anyClipping) {
                lobe->hgEdge = &lobe::HgEdgeTable::get(g);
                if (mImpl->anySphereOccluder) lobe->hgCap = &lobe::HgCapTable::get(g);
            }
        }
    }
    evaluateBlocks(points, count, views.phase, n, views.viewOf, -1, lobe ? &*lobe : nullptr, scratch, out,
                   useOccluderProxies);
    for (int p = 0; p < count; ++p) {
        const Vec3& r = out[p];
        out[p] = Vec3(std::max(0.0, r.x), std::max(0.0, r.y), std::max(0.0, r.z)) * sigmaS;
    }
}

void FieldEvaluator::inScatteringMany(const Vec3* points, const Vec3* viewDirections, int count, double sigmaS,
                                      double g, Scratch& scratch, Vec3* out, InScatterMethod method) const {
    const int n = coefficientCount();
    std::vector<float> phase(std::size_t(count) * std::size_t(n));
    for (int p = 0; p < count; ++p) phaseCoefficients(viewDirections[p], g, phase.data() + std::size_t(p) * std::size_t(n));
    PointViews views;
    views.directions = viewDirections;
    views.phase = phase.data();
    inScatteringMany(points, count, views, sigmaS, g, method, scratch, out);
}

Vec3 FieldEvaluator::inScattering(const Vec3& x, const Vec3& viewDirection, double sigmaS, double g,
                                  InScatterMethod method) const {
    Scratch scratch(*this);
    Vec3 out;
    inScatteringMany(&x, &viewDirection, 1, sigmaS, g, scratch, &out, method);
    return out;
}

void FieldEvaluator::irradianceMany(const Vec3* points, const Vec3* normals, int count,
                                    const float* cosineKernels, int kernelStride, int excludeObject,
                                    bool useOccluderProxies, Scratch& scratch, Vec3* out) const {
    bool anyPolygons = false;
    for (int l : mImpl->lights) {
        const std::optional<LightLobe>& light = mImpl->objects[std::size_t(l)].lobe;
        anyPolygons |= light && !light->shadowers.empty();
    }
    if (!useOccluderProxies || !anyPolygons) {
        evaluateBlocks(points, count, cosineKernels, kernelStride, nullptr, excludeObject, nullptr, scratch,
                       out);
        return;
    }
    LobeContext lobe;
    lobe.normals = normals;
    evaluateBlocks(points, count, cosineKernels, kernelStride, nullptr, excludeObject, &lobe, scratch, out,
                   true);
}

Vec3 FieldEvaluator::irradiance(const Vec3& x, const Vec3& normal, int excludeObject) const {
    Scratch scratch(*this);
    float k[sh::kMaxOrder * sh::kMaxOrder];
    cosineCoefficients(normal, k);
    const Vec3 r = integrate(x, k, excludeObject, scratch);
    return Vec3(std::max(0.0, r.x), std::max(0.0, r.y), std::max(0.0, r.z));
}

} // namespace haze
