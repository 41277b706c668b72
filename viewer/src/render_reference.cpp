// The reference method (docs/method.md §5): Monte Carlo single scattering with
// Embree, the integrand of docs/method.md §2 without any field.
//
// Per pixel (one primary ray through the pixel centre), spp samples, each:
// - airlight, two strategies combined by the balance heuristic (Veach 1997):
//   (A) an emitter point y over all emitting triangles with probability
//       ∝ area · luminance(L_e) (× 2 for doubleSided), i.e. a light by power
//       and a point on it by area, then a distance t on [0, t_hit) by
//       equiangular sampling toward y (Kulla & Fajardo 2012), and a shadow
//       ray x → y through every object (the emitter too, tFar = d·(1 − 1e−4));
//   (B) a light by the same power, t equiangular toward its bounding
//       sphere's centre, and a direction uniform in the cone the sphere
//       subtends at x, traced to its first hit (which must be an emitting
//       side of that light). (A) alone has unbounded variance where x comes
//       close to the emitter (rays that end on a light); (B) is bounded there.
//   Both evaluate σs·ρ(ω·v)·L_e·e^(−σt(t+d)) (solid-angle measure at x);
// - surface: the point y of (A) lights the primary hit (Lambertian
//   baseColor/π, shadow ray, e^(−σt(t_hit + d)));
// plus the visible emitter's own radiance e^(−σt·t_hit)·L_e (deterministic).
//
// Sample numbers come from a rank-1 lattice (Kronecker sequence of the
// generalised golden ratio, Roberts 2018) in 4-D, Cranley–Patterson shifted
// per pixel by a hash of (seed, pixel index): deterministic per seed,
// independent of the thread count, stratified in every dimension, and
// unbiased (the random shift) so that different seeds give independent
// estimates whose spread measures the error.

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "haze/format/error.h"
#include "render_internal.h"

namespace haze::view {

using detail::PrimaryHit;

namespace {

constexpr double kPi = 3.14159265358979323846;

struct EmitterTriangle {
    Vec3 p0, e1, e2; // p0, p1 − p0, p2 − p0 (world)
    Vec3 normal;     // unit, counter-clockwise
    Vec3 emission;
    double area = 0;
    bool doubleSided = false;
    std::uint32_t light = 0; // index into Emitters::lights
};

// One emissive object: its power share and bounding sphere (strategy B).
struct LightBound {
    std::uint32_t object = 0;
    double probability = 0;
    Vec3 centre;
    double radius = 0;
};

struct Emitters {
    std::vector<EmitterTriangle> triangles;
    std::vector<double> cdf; // inclusive, normalised to 1
    std::vector<double> probability;
    std::vector<LightBound> lights;
    std::vector<double> lightCdf;
    /// Per object, per triangle: index into triangles, or −1.
    std::vector<std::vector<std::int32_t>> triangleIndex;
    bool empty() const { return triangles.empty(); }

    std::size_t pickLight(double u) const {
        return std::min<std::size_t>(std::size_t(std::upper_bound(lightCdf.begin(), lightCdf.end(), u) - lightCdf.begin()),
                                     lightCdf.size() - 1);
    }

    // Chooses a triangle with u ∈ [0, 1) and returns u rescaled to [0, 1).
    std::size_t pick(double u, double& rest) const {
        const std::size_t i = std::min<std::size_t>(
            std::size_t(std::upper_bound(cdf.begin(), cdf.end(), u) - cdf.begin()), cdf.size() - 1);
        const double lo = i == 0 ? 0.0 : cdf[i - 1];
        rest = probability[i] > 0 ? std::clamp((u - lo) / probability[i], 0.0, 0.99999999999) : 0.0;
        return i;
    }
};

double luminance(const Vec3& c) { return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z; }

Emitters collectEmitters(const detail::SceneGeometry& geometry) {
    Emitters out;
    const scene::Scene& scene = geometry.scene();
    std::vector<double> weights;
    out.triangleIndex.resize(scene.objects.size());
    for (std::uint32_t o = 0; o < scene.objects.size(); ++o) {
        const scene::Object& object = scene.objects[o];
        const std::vector<Vec3>& p = geometry.positions(o);
        out.triangleIndex[o].assign(object.triangles.size(), -1);
        Vec3 lo(1e300, 1e300, 1e300), hi(-1e300, -1e300, -1e300);
        const std::size_t first = out.triangles.size();
        for (std::uint32_t t = 0; t < object.triangles.size(); ++t) {
            const scene::Material& m = geometry.material(o, t);
            if (!m.isEmissive()) continue;
            const scene::Triangle& tri = object.triangles[t];
            EmitterTriangle e;
            e.p0 = p[tri[0]];
            e.e1 = p[tri[1]] - e.p0;
            e.e2 = p[tri[2]] - e.p0;
            const Vec3 c = cross(e.e1, e.e2);
            e.area = 0.5 * length(c);
            if (!(e.area > 0)) continue;
            e.normal = c / (2 * e.area);
            e.emission = m.emission;
            e.doubleSided = m.doubleSided;
            e.light = std::uint32_t(out.lights.size());
            double lum = luminance(m.emission);
            if (!(lum > 0)) lum = (m.emission.x + m.emission.y + m.emission.z) / 3;
            weights.push_back(e.area * lum * (m.doubleSided ? 2.0 : 1.0));
            out.triangleIndex[o][t] = std::int32_t(out.triangles.size());
            out.triangles.push_back(e);
            for (int k = 0; k < 3; ++k)
                for (int a = 0; a < 3; ++a) {
                    lo[a] = std::min(lo[a], p[tri[std::size_t(k)]][a]);
                    hi[a] = std::max(hi[a], p[tri[std::size_t(k)]][a]);
                }
        }
        if (out.triangles.size() == first) continue;
        LightBound light;
        light.object = o;
        light.centre = (lo + hi) * 0.5;
        for (std::size_t i = first; i < out.triangles.size(); ++i) {
            const EmitterTriangle& e = out.triangles[i];
            for (const Vec3& q : {e.p0, e.p0 + e.e1, e.p0 + e.e2})
                light.radius = std::max(light.radius, length(q - light.centre));
        }
        light.radius *= 1 + 1e-6;
        out.lights.push_back(light);
    }
    double total = 0;
    for (double w : weights) total += w;
    double running = 0;
    for (std::size_t i = 0; i < weights.size(); ++i) {
        running += weights[i];
        out.cdf.push_back(running / total);
        out.probability.push_back(weights[i] / total);
        out.lights[out.triangles[i].light].probability += weights[i] / total;
    }
    if (!out.cdf.empty()) out.cdf.back() = 1.0;
    running = 0;
    for (const LightBound& l : out.lights) out.lightCdf.push_back(running += l.probability);
    if (!out.lightCdf.empty()) out.lightCdf.back() = 1.0;
    return out;
}

// Equiangular sampling of t ∈ [0, tMax) toward point p (Kulla & Fajardo 2012).
struct Equiangular {
    double delta, dd, thetaA, thetaB;
    Equiangular(const Vec3& origin, const Vec3& v, const Vec3& p, double tMax) {
        delta = dot(p - origin, v);
        dd = std::max(length(p - origin - v * delta), 1e-7 * (1 + std::abs(delta)));
        thetaA = std::atan2(-delta, dd);
        thetaB = std::isfinite(tMax) ? std::atan2(tMax - delta, dd) : 0.5 * kPi;
    }
    bool valid() const { return thetaB > thetaA; }
    double sample(double u) const { return delta + dd * std::tan(thetaA + std::min(u, 1 - 1e-12) * (thetaB - thetaA)); }
    double pdf(double t) const { return dd / ((thetaB - thetaA) * (dd * dd + (t - delta) * (t - delta))); }
};

// Density of strategy B's direction at x (solid angle): uniform in the cone
// of the light's bounding sphere, or over the sphere when x is inside it.
double coneDensity(const LightBound& l, const Vec3& x, const Vec3& w) {
    const Vec3 toC = l.centre - x;
    const double r2 = dot(toC, toC);
    if (r2 <= l.radius * l.radius) return 1 / (4 * kPi);
    const double cosMax = std::sqrt(1 - l.radius * l.radius / r2);
    if (dot(toC, w) < cosMax * std::sqrt(r2)) return 0;
    return 1 / (2 * kPi * (1 - cosMax));
}

std::uint64_t mix64(std::uint64_t z) {
    z += 0x9e3779b97f4a7c15ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}
double toUnit(std::uint64_t bits) { return double(bits >> 11) * (1.0 / 9007199254740992.0); }

constexpr int kDimensions = 4;
// α_k = φ_4^−(k+1) with φ_4 the real root of x^5 = x + 1 (Roberts' R_d).
const double kAlpha[kDimensions] = {0.8566748838545029, 0.733891856627126, 0.6287067210378086,
                                    0.53859725722361};

double henyeyGreenstein(double g, double mu) {
    const double denom = 1 + g * g - 2 * g * mu;
    return (1 - g * g) / (4 * kPi * denom * std::sqrt(denom));
}

/// What every sample of every pixel shares.
struct ReferenceScene {
    const detail::SceneGeometry& geometry;
    const Emitters& emitters;
    Vec3 origin;
    double sigmaT, sigmaS, g;
};

/// One pixel's primary ray: direction v, surface at tHit (∞ when none).
struct PixelRay {
    Vec3 v;
    double tHit;
};

// Airlight, strategy A: y by area, t equiangular toward y; MIS with B.
Vec3 airlightByArea(const ReferenceScene& r, const PixelRay& ray, const EmitterTriangle& e, const Vec3& y,
                    double pdfY, double u3) {
    const Equiangular eq(r.origin, ray.v, y, ray.tHit);
    if (!eq.valid()) return {};
    const double t = eq.sample(u3);
    const Vec3 x = r.origin + ray.v * t;
    Vec3 w = y - x;
    const double dist = length(w);
    if (!(dist > 0 && std::isfinite(t))) return {};
    w = w / dist;
    double cosE = -dot(e.normal, w);
    if (e.doubleSided) cosE = std::abs(cosE);
    if (!(cosE > 0) || r.geometry.tracer().occluded(detail::makeRay(x, w, 0.f, float(dist * (1 - 1e-4))))) return {};
    const LightBound& lb = r.emitters.lights[e.light];
    const double pA = eq.pdf(t) * pdfY * dist * dist / cosE;
    const double pB = lb.probability * Equiangular(r.origin, ray.v, lb.centre, ray.tHit).pdf(t) * coneDensity(lb, x, w);
    const double f = r.sigmaS * henyeyGreenstein(r.g, dot(w, ray.v)) * std::exp(-r.sigmaT * (t + dist)) / (pA + pB);
    return e.emission * f;
}

// A direction in the cone the bounding sphere of `lb` subtends from x (any
// direction from inside it), from two uniform numbers.
Vec3 coneDirection(const LightBound& lb, const Vec3& x, double u1, double u2) {
    const Vec3 toC = lb.centre - x;
    const double r2 = dot(toC, toC);
    const double phi = 2 * kPi * u2;
    if (r2 <= lb.radius * lb.radius) {
        const double z = 1 - 2 * u1, sr = std::sqrt(std::max(0.0, 1 - z * z));
        return Vec3(sr * std::cos(phi), sr * std::sin(phi), z);
    }
    const double cosMax = std::sqrt(1 - lb.radius * lb.radius / r2);
    const double z = 1 - u1 * (1 - cosMax), sr = std::sqrt(std::max(0.0, 1 - z * z));
    const Vec3 axis = toC / std::sqrt(r2);
    const Vec3 helper = std::abs(axis.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    const Vec3 b1 = normalize(cross(helper, axis)), b2 = cross(axis, b1);
    return normalize(axis * z + b1 * (sr * std::cos(phi)) + b2 * (sr * std::sin(phi)));
}

// Airlight, strategy B: a light by power, t equiangular toward its bounding
// sphere, a direction in the cone it subtends; MIS with A.
Vec3 airlightByCone(const ReferenceScene& r, const PixelRay& ray, const double u[kDimensions]) {
    const LightBound& lb = r.emitters.lights[r.emitters.pickLight(u[0])];
    const Equiangular eq(r.origin, ray.v, lb.centre, ray.tHit);
    if (!eq.valid()) return {};
    const double t = eq.sample(u[3]);
    const Vec3 x = r.origin + ray.v * t;
    const Vec3 w = coneDirection(lb, x, u[1], u[2]);
    const scene::Hit lh =
        std::isfinite(t) ? r.geometry.tracer().intersect(detail::makeRay(x, w, 0.f, detail::kInfinity)) : scene::Hit{};
    if (!lh.hit() || lh.geometryId != lb.object) return {};
    const std::int32_t ei = r.emitters.triangleIndex[lh.geometryId][lh.primitiveId];
    if (ei < 0) return {};
    const EmitterTriangle& eh = r.emitters.triangles[std::size_t(ei)];
    const double dist = double(lh.t);
    double cosE = -dot(eh.normal, w);
    if (eh.doubleSided) cosE = std::abs(cosE);
    if (!(cosE > 0 && (lh.frontFacing || eh.doubleSided))) return {};
    const Vec3 yh = x + w * dist;
    const double pA = Equiangular(r.origin, ray.v, yh, ray.tHit).pdf(t) * r.emitters.probability[std::size_t(ei)] /
                      eh.area * dist * dist / cosE;
    const double pB = lb.probability * eq.pdf(t) * coneDensity(lb, x, w);
    const double f = r.sigmaS * henyeyGreenstein(r.g, dot(w, ray.v)) * std::exp(-r.sigmaT * (t + dist)) / (pA + pB);
    return eh.emission * f;
}

// Surface: direct light from y at the surface point xs (unscaled by albedo).
Vec3 surfaceFromPoint(const ReferenceScene& r, const Vec3& xs, const Vec3& normal, double eps,
                      const EmitterTriangle& e, const Vec3& y, double pdfY) {
    // From the offset origin, so that the shadow ray ends exactly at y.
    const Vec3 o = xs + normal * eps;
    Vec3 w = y - o;
    const double dist = length(w);
    if (!(dist > 0)) return {};
    w = w / dist;
    const double cosS = dot(normal, w);
    double cosE = -dot(e.normal, w);
    if (e.doubleSided) cosE = std::abs(cosE);
    if (!(cosS > 0 && cosE > 0)) return {};
    const float tFar = float(dist * (1 - 1e-4));
    if (r.geometry.tracer().occluded(detail::makeRay(o, w, 0.f, tFar))) return {};
    const double f = cosS * cosE * std::exp(-r.sigmaT * dist) / (kPi * dist * dist * pdfY);
    return e.emission * f;
}

/// The four layers of one pixel.
struct PixelValue {
    Vec3 airlight, surface;
    float depth = detail::kInfinity;
};

PixelValue shadePixel(const ReferenceScene& r, const PinholeCamera& camera, int px, int py, std::size_t pixel,
                      int spp, std::uint64_t seedHash) {
    const Vec3 v = camera.pixelDirection(px, py);
    const scene::Hit h = r.geometry.tracer().intersect(detail::makeRay(r.origin, v, 0.f, detail::kInfinity));
    PrimaryHit hit;
    if (h.hit() && std::isfinite(h.t)) {
        hit.t = h.t;
        hit.object = h.geometryId;
        hit.triangle = h.primitiveId;
        hit.frontFacing = h.frontFacing;
    }
    const bool surfaceHit = hit.object != scene::Hit::kInvalidId;
    const PixelRay ray{v, double(hit.t)};
    Vec3 xs, normal, albedo, sDirect;
    double eps = 0;
    if (surfaceHit) {
        xs = r.origin + v * ray.tHit;
        normal = detail::shadingNormal(r.geometry, hit, v);
        const scene::Material& m = r.geometry.material(hit.object, hit.triangle);
        albedo = m.baseColor;
        eps = 1e-4 * (1 + std::max({std::abs(xs.x), std::abs(xs.y), std::abs(xs.z)}));
        if (detail::seesEmittingSide(m, hit.frontFacing)) sDirect = m.emission;
    }
    double shift[kDimensions];
    for (int k = 0; k < kDimensions; ++k) shift[k] = toUnit(mix64(seedHash ^ mix64(pixel * kDimensions + std::uint64_t(k))));

    Vec3 air, surf;
    if (!r.emitters.empty())
        for (int s = 0; s < spp; ++s) {
            double u[kDimensions];
            for (int k = 0; k < kDimensions; ++k) {
                const double x = shift[k] + double(s + 1) * kAlpha[k];
                u[k] = x - std::floor(x);
            }
            double rest;
            const std::size_t ti = r.emitters.pick(u[0], rest);
            const EmitterTriangle& e = r.emitters.triangles[ti];
            const double su = std::sqrt(u[1]);
            const Vec3 y = e.p0 + e.e1 * (su * (1 - u[2])) + e.e2 * (su * u[2]);
            const double pdfY = r.emitters.probability[ti] / e.area;
            air += airlightByArea(r, ray, e, y, pdfY, u[3]);
            air += airlightByCone(r, ray, u);
            if (surfaceHit) surf += surfaceFromPoint(r, xs, normal, eps, e, y, pdfY);
        }
    const double invSpp = 1.0 / spp;
    PixelValue out;
    out.airlight = air * invSpp;
    if (surfaceHit) {
        out.surface = Vec3(surf.x * albedo.x, surf.y * albedo.y, surf.z * albedo.z) * invSpp + sDirect;
        out.surface *= std::exp(-r.sigmaT * ray.tHit);
    }
    out.depth = hit.t;
    return out;
}

} // namespace

Image renderReference(const scene::Scene& scene, const RenderSettings& settings, const RenderCallbacks& callbacks) {
    detail::checkSettings(settings);
    const Medium medium = resolveMedium(scene, settings);
    const PinholeCamera camera(selectCamera(scene, settings.camera), settings.width, settings.height);
    const int width = settings.width, height = settings.height;
    const detail::SceneGeometry geometry(scene);
    const Emitters emitters = collectEmitters(geometry);
    const ReferenceScene r{geometry, emitters, camera.origin(), medium.sigmaT, medium.sigmaS, medium.g};
    const std::uint64_t seedHash = mix64(settings.seed ^ 0x68617a652d726566ull); // "haze-ref"

    Image image = detail::makeImage(width, height);
    float* airlight = image.find("airlight")->pixels.data();
    float* surface = image.find("surface")->pixels.data();
    float* combined = image.find("combined")->pixels.data();
    float* depth = image.find("depth")->pixels.data();
    parallelFor(std::size_t(height), detail::stageOptions(settings.threads, 1, callbacks, "reference"),
                [&](std::size_t begin, std::size_t end, int) {
        for (std::size_t py = begin; py < end; ++py)
            for (int px = 0; px < width; ++px) {
                const std::size_t pixel = py * std::size_t(width) + std::size_t(px);
                const PixelValue value = shadePixel(r, camera, px, int(py), pixel, settings.spp, seedHash);
                for (int k = 0; k < 3; ++k) {
                    airlight[pixel * 3 + k] = float(value.airlight[k]);
                    surface[pixel * 3 + k] = float(value.surface[k]);
                    combined[pixel * 3 + k] = float(value.airlight[k] + value.surface[k]);
                }
                depth[pixel] = value.depth;
            }
    });
    return image;
}

} // namespace haze::view
