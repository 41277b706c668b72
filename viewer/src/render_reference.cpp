// The reference method (DESIGN.md §6): Monte Carlo single scattering with
// Embree, the integrand of DESIGN.md §2 without any field.
//
// Per pixel (one primary ray through the pixel centre), spp samples, each:
// - an emitter point y chosen over all emitting triangles with probability
//   ∝ area · luminance(L_e) (× 2 for doubleSided, which emit on both sides),
//   i.e. a light by power and a point on it by area;
// - airlight: a distance t on [0, t_hit) by equiangular sampling toward y
//   (Kulla & Fajardo 2012), shadow ray x → y through every object (the
//   emitter too, tFar = d·(1 − 1e−4)), emitting-side test, contribution
//   σs·ρ(ω·v)·L_e·e^(−σt(t+d))·cosθ_e/d² / (pdf_y · pdf_t);
// - surface: the same y lights the primary hit (Lambertian baseColor/π,
//   shadow ray, e^(−σt(t_hit + d)));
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
};

struct Emitters {
    std::vector<EmitterTriangle> triangles;
    std::vector<double> cdf; // inclusive, normalised to 1
    std::vector<double> probability;
    bool empty() const { return triangles.empty(); }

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
    for (std::uint32_t o = 0; o < scene.objects.size(); ++o) {
        const scene::Object& object = scene.objects[o];
        const std::vector<Vec3>& p = geometry.positions(o);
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
            double lum = luminance(m.emission);
            if (!(lum > 0)) lum = (m.emission.x + m.emission.y + m.emission.z) / 3;
            weights.push_back(e.area * lum * (m.doubleSided ? 2.0 : 1.0));
            out.triangles.push_back(e);
        }
    }
    double total = 0;
    for (double w : weights) total += w;
    double running = 0;
    for (double w : weights) {
        running += w;
        out.cdf.push_back(running / total);
        out.probability.push_back(w / total);
    }
    if (!out.cdf.empty()) out.cdf.back() = 1.0;
    return out;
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

} // namespace

Image renderReference(const scene::Scene& scene, const RenderSettings& settings, const RenderCallbacks& callbacks) {
    detail::checkSettings(settings);
    const Medium medium = resolveMedium(scene, settings);
    const PinholeCamera camera(selectCamera(scene, settings.camera), settings.width, settings.height);
    const int width = settings.width, height = settings.height;
    const detail::SceneGeometry geometry(scene);
    const Emitters emitters = collectEmitters(geometry);
    const Vec3 origin = camera.origin();
    const int spp = settings.spp;
    const double invSpp = 1.0 / spp;
    const double sigmaT = medium.sigmaT, sigmaS = medium.sigmaS, g = medium.g;
    const std::uint64_t seedHash = mix64(settings.seed ^ 0x68617a652d726566ull); // "haze-ref"

    Image image = detail::makeImage(width, height);
    float* airlight = image.find("airlight")->pixels.data();
    float* surface = image.find("surface")->pixels.data();
    float* combined = image.find("combined")->pixels.data();
    float* depth = image.find("depth")->pixels.data();

    detail::parallelFor(
        std::size_t(height), 1, settings.threads,
        [&](std::size_t begin, std::size_t end, int) {
            for (std::size_t py = begin; py < end; ++py)
                for (int px = 0; px < width; ++px) {
                    const std::size_t pixel = py * std::size_t(width) + std::size_t(px);
                    const Vec3 v = camera.pixelDirection(px, int(py));
                    const scene::Hit h = geometry.tracer().intersect(detail::makeRay(origin, v, 0.f, detail::kInfinity));
                    PrimaryHit hit;
                    if (h.hit() && std::isfinite(h.t)) {
                        hit.t = h.t;
                        hit.object = h.geometryId;
                        hit.triangle = h.primitiveId;
                        hit.frontFacing = h.frontFacing;
                    }
                    const bool surfaceHit = hit.object != scene::Hit::kInvalidId;
                    const double tHit = double(hit.t);
                    Vec3 xs, normal, albedo;
                    double eps = 0;
                    Vec3 sDirect;
                    if (surfaceHit) {
                        xs = origin + v * tHit;
                        normal = detail::shadingNormal(geometry, hit, v);
                        const scene::Material& m = geometry.material(hit.object, hit.triangle);
                        albedo = m.baseColor;
                        eps = 1e-4 * (1 + std::max({std::abs(xs.x), std::abs(xs.y), std::abs(xs.z)}));
                        if (detail::seesEmittingSide(m, hit.frontFacing)) sDirect = m.emission;
                    }

                    double shift[kDimensions];
                    for (int k = 0; k < kDimensions; ++k)
                        shift[k] = toUnit(mix64(seedHash ^ mix64(pixel * kDimensions + std::uint64_t(k))));

                    Vec3 air, surf;
                    if (!emitters.empty())
                        for (int s = 0; s < spp; ++s) {
                            double u[kDimensions];
                            for (int k = 0; k < kDimensions; ++k) {
                                const double x = shift[k] + double(s + 1) * kAlpha[k];
                                u[k] = x - std::floor(x);
                            }
                            double rest;
                            const std::size_t ti = emitters.pick(u[0], rest);
                            (void)rest;
                            const EmitterTriangle& e = emitters.triangles[ti];
                            const double su = std::sqrt(u[1]);
                            const Vec3 y = e.p0 + e.e1 * (su * (1 - u[2])) + e.e2 * (su * u[2]);
                            const double pdfY = emitters.probability[ti] / e.area;

                            // Airlight: equiangular distance toward y.
                            {
                                const double delta = dot(y - origin, v);
                                const Vec3 perp = y - origin - v * delta;
                                const double dd = std::max(length(perp), 1e-7 * (1 + std::abs(delta)));
                                const double thetaA = std::atan2(-delta, dd);
                                const double thetaB = std::isfinite(tHit) ? std::atan2(tHit - delta, dd) : 0.5 * kPi;
                                if (thetaB > thetaA) {
                                    const double theta = thetaA + std::min(u[3], 1 - 1e-12) * (thetaB - thetaA);
                                    const double t = delta + dd * std::tan(theta);
                                    const double pdfT = dd / ((thetaB - thetaA) * (dd * dd + (t - delta) * (t - delta)));
                                    const Vec3 x = origin + v * t;
                                    Vec3 w = y - x;
                                    const double dist = length(w);
                                    if (dist > 0 && std::isfinite(t)) {
                                        w = w / dist;
                                        double cosE = -dot(e.normal, w);
                                        if (e.doubleSided) cosE = std::abs(cosE);
                                        if (cosE > 0) {
                                            const float tFar = float(dist * (1 - 1e-4));
                                            if (!geometry.tracer().occluded(detail::makeRay(x, w, 0.f, tFar))) {
                                                const double f = sigmaS * henyeyGreenstein(g, dot(w, v)) *
                                                                 std::exp(-sigmaT * (t + dist)) * cosE /
                                                                 (dist * dist * pdfY * pdfT);
                                                air += e.emission * f;
                                            }
                                        }
                                    }
                                }
                            }
                            // Surface: direct light from y.
                            if (surfaceHit) {
                                Vec3 w = y - xs;
                                const double dist = length(w);
                                if (dist > 0) {
                                    w = w / dist;
                                    const double cosS = dot(normal, w);
                                    double cosE = -dot(e.normal, w);
                                    if (e.doubleSided) cosE = std::abs(cosE);
                                    if (cosS > 0 && cosE > 0) {
                                        const Vec3 o = xs + normal * eps;
                                        const float tFar = float(dist * (1 - 1e-4));
                                        if (!geometry.tracer().occluded(detail::makeRay(o, w, 0.f, tFar))) {
                                            const double f = cosS * cosE * std::exp(-sigmaT * dist) /
                                                             (kPi * dist * dist * pdfY);
                                            surf += e.emission * f;
                                        }
                                    }
                                }
                            }
                        }
                    air *= invSpp;
                    Vec3 s;
                    if (surfaceHit) {
                        s = Vec3(surf.x * albedo.x, surf.y * albedo.y, surf.z * albedo.z) * invSpp + sDirect;
                        s *= std::exp(-sigmaT * tHit);
                    }
                    for (int k = 0; k < 3; ++k) {
                        airlight[pixel * 3 + k] = float(air[k]);
                        surface[pixel * 3 + k] = float(s[k]);
                        combined[pixel * 3 + k] = float(air[k] + s[k]);
                    }
                    depth[pixel] = hit.t;
                }
        },
        callbacks, "reference");
    return image;
}

} // namespace haze::view
