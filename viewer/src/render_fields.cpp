// The fields method (DESIGN.md §5; Fukui/Iwasaki, the paper's §4): the
// airlight integral of paper eq. (1) evaluated on view-aligned sample planes.
//
// 1. Primary rays (Embree, render pose) give each pixel's surface distance.
// 2. Planes at view depths z_p = near + (p + ½)·Δz, p = 0..P−1, each the
//    midpoint of a slab of thickness Δz. A W×H lattice of rays through the
//    image; lattice point (a, b, p) sits on lattice ray (a, b) at depth z_p,
//    so every point of one lattice ray shares its view direction and phase
//    coefficients. L_in there is the triple product of every SRF, the OOFs
//    and the HG phase (FieldSet::integrate).
// 3. Per pixel, back to front over the slabs in front of its surface:
//        C ← C·e^(−σt·Δt) + L_in·(1 − e^(−σt·Δt))/σt,
//    with L_in bilinear in the lattice and Δt the slab's length along this
//    pixel's ray (Δz / cos of the pixel's angle to the axis), the slab that
//    holds the surface cut at it. The weight (1 − e^(−σtΔt))/σt is the exact
//    integral of e^(−σt·s) over the slab for a constant L_in; it tends to the
//    paper's Δt as σt·Δt → 0 and removes an O(σt·Δt) bias at no cost.
//    Finally C is attenuated over the distance from the camera to `near`.
// 4. Surfaces lit from the same fields: irradiance with the clamped-cosine
//    kernel (the hit object's own OOF and SRF excluded: they are unresolved
//    at its own surface; the cosine's zero on the tangent plane stands in for
//    the local horizon), baseColor/π, plus the emitter's own radiance on its
//    emitting side, attenuated by e^(−σt·t_hit).
// Negative SH results (ringing of band-limited products) are clamped to 0
// per lattice point and per surface point.

#include <algorithm>
#include <cmath>

#include "haze/format/error.h"
#include "render_internal.h"

namespace haze::view {

using detail::PrimaryHit;

namespace {

Vec3 clampPositive(const Vec3& v) { return {std::max(0.0, v.x), std::max(0.0, v.y), std::max(0.0, v.z)}; }

// ∫_0^len e^(−σt·s) ds.
inline double slabWeight(double sigmaT, double len) {
    const double x = sigmaT * len;
    if (x < 1e-4) return len * (1 - 0.5 * x + x * x / 6);
    return -std::expm1(-x) / sigmaT;
}

} // namespace

Image renderFields(const scene::Scene& scene, const FieldSet& fields, const RenderSettings& settings,
                   const RenderCallbacks& callbacks) {
    detail::checkSettings(settings);
    const Medium medium = resolveMedium(scene, settings);
    const PinholeCamera camera(selectCamera(scene, settings.camera), settings.width, settings.height);
    const int width = settings.width, height = settings.height;
    const std::size_t pixelCount = std::size_t(width) * std::size_t(height);
    const int workers = detail::resolveThreadCount(settings.threads);
    const Vec3 origin = camera.origin(), forward = camera.forward();

    // 1. Primary rays.
    const detail::SceneGeometry geometry(scene);
    std::vector<PrimaryHit> hits(pixelCount);
    detail::parallelFor(
        std::size_t(height), 1, settings.threads,
        [&](std::size_t begin, std::size_t end, int) {
            // One row per batch: the tracer's 16-wide packets of coherent rays.
            std::vector<scene::Ray> rays(static_cast<std::size_t>(width));
            std::vector<scene::Hit> rowHits(static_cast<std::size_t>(width));
            for (std::size_t py = begin; py < end; ++py) {
                for (int px = 0; px < width; ++px)
                    rays[std::size_t(px)] =
                        detail::makeRay(origin, camera.pixelDirection(px, int(py)), 0.f, detail::kInfinity);
                geometry.tracer().intersect(rays, rowHits);
                for (int px = 0; px < width; ++px) {
                    const scene::Hit& h = rowHits[std::size_t(px)];
                    PrimaryHit& out = hits[py * std::size_t(width) + std::size_t(px)];
                    if (h.hit() && std::isfinite(h.t)) {
                        out.t = h.t;
                        out.object = h.geometryId;
                        out.triangle = h.primitiveId;
                        out.frontFacing = h.frontFacing;
                    }
                }
            }
        },
        callbacks, "primary rays");

    // 2. Depth range: where some SRF is non-zero, in front of the farthest
    //    surface, within the camera's clip range.
    double zNear = std::max(camera.znear(), 0.0), zFar = -1;
    {
        double supportNear = std::numeric_limits<double>::infinity(), supportFar = -1;
        for (const FieldSet::Support& s : fields.lightSupports()) {
            const double zc = dot(s.centre - origin, forward);
            supportNear = std::min(supportNear, zc - s.radius);
            supportFar = std::max(supportFar, zc + s.radius);
        }
        double surfaceFar = 0;
        for (std::size_t i = 0; i < pixelCount; ++i) {
            const int px = int(i % std::size_t(width)), py = int(i / std::size_t(width));
            const double z = double(hits[i].t) * dot(camera.pixelDirection(px, py), forward);
            surfaceFar = std::max(surfaceFar, z);
        }
        zNear = std::max(zNear, supportNear);
        zFar = std::min(supportFar, surfaceFar);
        if (camera.zfar() > 0) zFar = std::min(zFar, camera.zfar());
    }
    const bool anyAirlight = zFar > zNear && fields.lightCount() > 0;
    const int planes = settings.planes;
    const double dz = anyAirlight ? (zFar - zNear) / planes : 0;

    const int lw = std::min(settings.latticeWidth, width), lh = std::min(settings.latticeHeight, height);
    const std::size_t latticeCount = std::size_t(lw) * std::size_t(lh);
    auto latticeCoordinate = [](int p, int pixels, int lattice, int& i0, int& i1, float& f) {
        double x = (p + 0.5) * lattice / pixels - 0.5;
        x = std::clamp(x, 0.0, double(lattice - 1));
        i0 = std::min(int(x), lattice - 1);
        i1 = std::min(i0 + 1, lattice - 1);
        f = float(x - i0);
    };

    // Deepest surface among the pixels that read each lattice ray: planes
    // behind it are never composited, so they are not evaluated.
    std::vector<double> latticeDepth(latticeCount, 0.0);
    for (int py = 0; py < height; ++py) {
        int b0, b1, a0, a1;
        float fb, fa;
        latticeCoordinate(py, height, lh, b0, b1, fb);
        for (int px = 0; px < width; ++px) {
            latticeCoordinate(px, width, lw, a0, a1, fa);
            const double z = double(hits[std::size_t(py) * width + px].t) * dot(camera.pixelDirection(px, py), forward);
            for (int b : {b0, b1})
                for (int a : {a0, a1}) {
                    double& d = latticeDepth[std::size_t(b) * lw + a];
                    d = std::max(d, z);
                }
        }
    }

    std::vector<FieldSet::Scratch> scratch;
    scratch.reserve(std::size_t(workers));
    for (int w = 0; w < workers; ++w) scratch.emplace_back(fields);

    // L_in per lattice point, [plane][b][a][rgb].
    std::vector<float> lattice(anyAirlight ? std::size_t(planes) * latticeCount * 3 : 0, 0.f);
    if (anyAirlight) {
        detail::parallelFor(
            std::size_t(lh), 1, settings.threads,
            [&](std::size_t begin, std::size_t end, int worker) {
                float rho[sh::kMaxOrder * sh::kMaxOrder];
                std::vector<Vec3> points(static_cast<std::size_t>(planes)), values(static_cast<std::size_t>(planes));
                for (std::size_t b = begin; b < end; ++b)
                    for (int a = 0; a < lw; ++a) {
                        const Vec3 d = camera.direction((a + 0.5) * width / lw, (b + 0.5) * height / lh);
                        const double cosAxis = dot(d, forward);
                        fields.phaseCoefficients(d, medium.g, rho);
                        const double zMaxHere = latticeDepth[b * std::size_t(lw) + std::size_t(a)];
                        // Every plane of one lattice ray in one call: they share the phase.
                        int count = 0;
                        for (int p = 0; p < planes; ++p) {
                            const double zLo = zNear + p * dz;
                            if (zLo >= zMaxHere) break;
                            points[std::size_t(count++)] = origin + d * ((zLo + 0.5 * dz) / cosAxis);
                        }
                        fields.integrateMany(points.data(), count, rho, 0, -1, scratch[std::size_t(worker)],
                                             values.data());
                        for (int p = 0; p < count; ++p) {
                            const Vec3 l = clampPositive(values[std::size_t(p)]) * medium.sigmaS;
                            float* out = lattice.data() + ((std::size_t(p) * lh + b) * lw + std::size_t(a)) * 3;
                            out[0] = float(l.x), out[1] = float(l.y), out[2] = float(l.z);
                        }
                    }
            },
            callbacks, "sample planes");
    }

    // 3 + 4. Compositing and surfaces, per pixel.
    Image image = detail::makeImage(width, height);
    float* airlight = image.find("airlight")->pixels.data();
    float* surface = image.find("surface")->pixels.data();
    float* combined = image.find("combined")->pixels.data();
    float* depth = image.find("depth")->pixels.data();
    const double pi = 3.14159265358979323846;
    detail::parallelFor(
        std::size_t(height), 1, settings.threads,
        [&](std::size_t begin, std::size_t end, int worker) {
            const int n = fields.coefficientCount();
            // Per row: the surface points grouped by the object they lie on
            // (that object is excluded from their irradiance), so each group
            // is one integrateMany() call.
            std::vector<int> order(static_cast<std::size_t>(width));
            std::vector<Vec3> points(static_cast<std::size_t>(width)), groupIrradiance(static_cast<std::size_t>(width)),
                irradiance(static_cast<std::size_t>(width));
            std::vector<float> kernels(std::size_t(width) * std::size_t(n));
            for (std::size_t py = begin; py < end; ++py) {
                int surfaceCount = 0;
                for (int px = 0; px < width; ++px)
                    if (hits[py * std::size_t(width) + std::size_t(px)].object != scene::Hit::kInvalidId)
                        order[std::size_t(surfaceCount++)] = px;
                std::stable_sort(order.begin(), order.begin() + surfaceCount, [&](int l, int r) {
                    return hits[py * std::size_t(width) + std::size_t(l)].object <
                           hits[py * std::size_t(width) + std::size_t(r)].object;
                });
                for (int g = 0; g < surfaceCount;) {
                    const std::uint32_t object = hits[py * std::size_t(width) + std::size_t(order[std::size_t(g)])].object;
                    int count = 0;
                    for (; g + count < surfaceCount; ++count) {
                        const int px = order[std::size_t(g + count)];
                        const PrimaryHit& hit = hits[py * std::size_t(width) + std::size_t(px)];
                        if (hit.object != object) break;
                        const Vec3 d = camera.pixelDirection(px, int(py));
                        points[std::size_t(count)] = origin + d * double(hit.t);
                        fields.cosineCoefficients(detail::shadingNormal(geometry, hit, d),
                                                  kernels.data() + std::size_t(count) * std::size_t(n));
                    }
                    fields.integrateMany(points.data(), count, kernels.data(), n, int(object),
                                         scratch[std::size_t(worker)], groupIrradiance.data());
                    for (int q = 0; q < count; ++q)
                        irradiance[std::size_t(order[std::size_t(g + q)])] = groupIrradiance[std::size_t(q)];
                    g += count;
                }

                int b0, b1;
                float fb;
                latticeCoordinate(int(py), height, lh, b0, b1, fb);
                for (int px = 0; px < width; ++px) {
                    const std::size_t i = py * std::size_t(width) + std::size_t(px);
                    const PrimaryHit& hit = hits[i];
                    const Vec3 d = camera.pixelDirection(px, int(py));
                    const double cosAxis = dot(d, forward);
                    const double tHit = double(hit.t);
                    Vec3 c;
                    if (anyAirlight) {
                        int a0, a1;
                        float fa;
                        latticeCoordinate(px, width, lw, a0, a1, fa);
                        const float w00 = (1 - fa) * (1 - fb), w10 = fa * (1 - fb), w01 = (1 - fa) * fb, w11 = fa * fb;
                        const std::size_t o00 = (std::size_t(b0) * lw + a0) * 3, o10 = (std::size_t(b0) * lw + a1) * 3;
                        const std::size_t o01 = (std::size_t(b1) * lw + a0) * 3, o11 = (std::size_t(b1) * lw + a1) * 3;
                        const double tNear = zNear / cosAxis, dt = dz / cosAxis;
                        // Every slab but the one cut by the surface has the full length dt.
                        const double attFull = std::exp(-medium.sigmaT * dt), wFull = slabWeight(medium.sigmaT, dt);
                        double cr = 0, cg = 0, cb = 0;
                        for (int p = planes - 1; p >= 0; --p) {
                            const double tLo = tNear + p * dt;
                            if (tLo >= tHit) continue;
                            const double len = std::min(dt, tHit - tLo);
                            const bool full = len == dt;
                            const double att = full ? attFull : std::exp(-medium.sigmaT * len);
                            const double w = full ? wFull : slabWeight(medium.sigmaT, len);
                            const float* plane = lattice.data() + std::size_t(p) * latticeCount * 3;
                            const double lr = w00 * plane[o00] + w10 * plane[o10] + w01 * plane[o01] + w11 * plane[o11];
                            const double lg = w00 * plane[o00 + 1] + w10 * plane[o10 + 1] + w01 * plane[o01 + 1] +
                                              w11 * plane[o11 + 1];
                            const double lb = w00 * plane[o00 + 2] + w10 * plane[o10 + 2] + w01 * plane[o01 + 2] +
                                              w11 * plane[o11 + 2];
                            cr = cr * att + lr * w;
                            cg = cg * att + lg * w;
                            cb = cb * att + lb * w;
                        }
                        const double front = std::exp(-medium.sigmaT * std::min(tNear, tHit));
                        c = Vec3(cr, cg, cb) * front;
                    }
                    Vec3 s;
                    if (hit.object != scene::Hit::kInvalidId) {
                        const scene::Material& material = geometry.material(hit.object, hit.triangle);
                        const Vec3 e = clampPositive(irradiance[std::size_t(px)]);
                        s = Vec3(e.x * material.baseColor.x, e.y * material.baseColor.y, e.z * material.baseColor.z) *
                            (1.0 / pi);
                        if (detail::seesEmittingSide(material, hit.frontFacing)) s += material.emission;
                        s *= std::exp(-medium.sigmaT * tHit);
                    }
                    for (int k = 0; k < 3; ++k) {
                        airlight[i * 3 + k] = float(c[k]);
                        surface[i * 3 + k] = float(s[k]);
                        combined[i * 3 + k] = float(c[k] + s[k]);
                    }
                    depth[i] = hit.t;
                }
            }
        },
        callbacks, "compositing");
    return image;
}

} // namespace haze::view
