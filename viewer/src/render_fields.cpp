// The fields method (DESIGN.md §5; Fukui/Iwasaki, the paper's §4): the
// airlight integral of paper eq. (1) evaluated on view-aligned sample planes.
//
// 1. Primary rays (Embree, render pose) give each pixel's surface distance.
// 2. Planes at view depths z_p = near + (p + ½)·Δz, p = 0..P−1, each the
//    midpoint of a slab of thickness Δz (the slabs that hold the nearest and
//    the deepest surface among the pixels a lattice ray serves are sampled
//    in front of them: behind a surface the object's own OOF darkens L_in;
//    on the example scene at 32 planes this took the airlight error against
//    the reference from 11.3% to 9.9%, on the sphere-shadow scene of
//    tests/viewer/render_fields_test.cpp from 2.6% to 1.5%). A W×H lattice of rays through the
//    image; lattice point (a, b, p) sits on lattice ray (a, b) at depth z_p,
//    so every point of one lattice ray shares its view direction and phase
//    coefficients. L_in there is the triple product of every SRF, the OOFs
//    and the HG phase (FieldSet::integrate).
// 3. Along each lattice ray, front to back, the composited airlight of its
//    first k slabs (the prefix of paper eq. (1)'s discrete sum), attenuated
//    from the camera:
//        A_k = Σ_{p<k} L_in,p · T_p · w(Δt),   T_p = e^(−σt·(t_near + p·Δt)),
//    Δt = Δz / cos of the ray's angle to the axis, w(Δt) = (1 − e^(−σtΔt))/σt,
//    the exact integral of e^(−σt·s) over a slab for a constant L_in (it
//    tends to the paper's Δt as σt·Δt → 0 and removes an O(σt·Δt) bias at
//    no cost). A pixel whose surface lies in slab k reads A_k and L_in,k·T_k
//    bilinearly from its four lattice rays and adds the cut slab with its
//    own length: C = A_k + (L_in·T)_k · w(len). Per pixel this is O(1)
//    whatever the plane count; interpolating the lattice rays' sums instead
//    of L_in per plane differs only by the change of Δt and t_near between a
//    pixel and its lattice rays (1/cos varies by < 0.1% over one lattice
//    cell of a 512-pixel image).
// 4. Surfaces lit from the same fields: irradiance with the clamped-cosine
//    kernel (the hit object's own OOF and SRF excluded: they are unresolved
//    at its own surface; the cosine's zero on the tangent plane stands in for
//    the local horizon), baseColor/π, plus the emitter's own radiance on its
//    emitting side, attenuated by e^(−σt·t_hit). The irradiance is evaluated
//    at a grid of node pixels and interpolated bilinearly where the pixel
//    and its four nodes lie on one smooth piece of one object (same object,
//    normals within 5.7°, nodes on the pixel's tangent plane within 3°);
//    the fields are themselves trilinear over cells many pixels wide, so
//    this adds little (tests/viewer/render_fields_test.cpp measures it);
//    silhouettes, creases and steps are evaluated per pixel.
// Negative SH results (ringing of band-limited products) are clamped to 0
// per lattice point and per surface point.

#include <algorithm>
#include <atomic>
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

// Bilinear reconstruction from a coarser grid along one image axis: pixel p
// reads grid entries i0, i1 with weight (1 − f, f).
struct Tap {
    int i0 = 0, i1 = 0;
    float f = 0;
};

// Lattice rays sit at the centres of W/lattice-pixel cells (pixel-centre
// convention of the camera), clamped at the borders.
Tap latticeTap(int p, int pixels, int lattice) {
    double x = (p + 0.5) * lattice / pixels - 0.5;
    x = std::clamp(x, 0.0, double(lattice - 1));
    Tap t;
    t.i0 = std::min(int(x), lattice - 1);
    t.i1 = std::min(t.i0 + 1, lattice - 1);
    t.f = float(x - t.i0);
    return t;
}

// Surface nodes: every `spacing`-th pixel and the last one.
int nodeCount(int pixels, int spacing) { return (pixels - 1 + spacing - 1) / spacing + 1; }
int nodePixel(int i, int pixels, int spacing) { return std::min(i * spacing, pixels - 1); }
Tap nodeTap(int p, int pixels, int spacing) {
    const int n = nodeCount(pixels, spacing);
    Tap t;
    if (n < 2) return t;
    t.i0 = std::min(p / spacing, n - 2);
    t.i1 = t.i0 + 1;
    const int x0 = nodePixel(t.i0, pixels, spacing), x1 = nodePixel(t.i1, pixels, spacing);
    t.f = float(double(p - x0) / double(x1 - x0));
    return t;
}

struct SurfaceNode {
    Vec3 position, normal, irradiance;
    std::uint32_t object = scene::Hit::kInvalidId;
};

// Whether a node's irradiance may stand for the pixel's: same object, the
// same orientation (cos ≥ 0.995, 5.7°) and on the pixel's tangent plane
// (within 3°, plus float rounding of the hit distances), so that no
// silhouette, crease or step lies between them.
bool sameSmoothPiece(const SurfaceNode& node, std::uint32_t object, const Vec3& position, const Vec3& normal,
                     double scale) {
    if (node.object != object || dot(node.normal, normal) < 0.995) return false;
    const Vec3 offset = node.position - position;
    const double height = std::abs(dot(normal, offset)) - 1e-5 * scale; // |n·o| ≤ 0.05·|o| + 1e-5·scale
    return height <= 0 || height * height <= 0.0025 * dot(offset, offset);
}

} // namespace

struct FieldsRenderer::Impl {
    Impl(const scene::Scene& s, const FieldSet& f) : scene(&s), fields(&f), geometry(s) {}

    const scene::Scene* scene;
    const FieldSet* fields;
    detail::SceneGeometry geometry;
    std::vector<FieldEvaluator::Scratch> scratch; // one per worker
    std::vector<PrimaryHit> hits;
    std::vector<double> pixelDepth;      // view depth of each pixel's surface (∞: none)
    std::vector<Vec3> pixelDirections;   // unit direction of each pixel's primary ray
    std::vector<double> rowLatticeDepth; // [py][a]: deepest pixel of row py that reads lattice column a
    std::vector<double> rowLatticeNear;  // [py][a]: nearest such pixel
    std::vector<double> rowDepthMax;     // per pixel row
    std::vector<double> latticeDepth;    // [b][a]: deepest pixel that reads lattice ray (a, b)
    std::vector<double> latticeNear;     // [b][a]: nearest pixel that reads it
    // Per lattice ray, for slab p = 0..P (P: past the last plane):
    // {A_p rgb (composited slabs 0..p−1), L_in,p rgb (0 for p = P)}.
    std::vector<float> rays;
    std::vector<SurfaceNode> nodes;
    std::vector<Tap> latticeColumns, nodeColumns;
    FieldsRenderer::FrameStatistics statistics;

    void frame(const RenderSettings& settings, Image& image, const RenderCallbacks& callbacks);
};

FieldsRenderer::FieldsRenderer(const scene::Scene& scene, const FieldSet& fields)
    : mImpl(std::make_unique<Impl>(scene, fields)) {}
FieldsRenderer::~FieldsRenderer() = default;
FieldsRenderer::FieldsRenderer(FieldsRenderer&&) noexcept = default;
FieldsRenderer& FieldsRenderer::operator=(FieldsRenderer&&) noexcept = default;

void FieldsRenderer::render(const RenderSettings& settings, Image& image, const RenderCallbacks& callbacks) {
    mImpl->frame(settings, image, callbacks);
}

const FieldsRenderer::FrameStatistics& FieldsRenderer::lastFrameStatistics() const { return mImpl->statistics; }

Image FieldsRenderer::render(const RenderSettings& settings, const RenderCallbacks& callbacks) {
    Image image;
    mImpl->frame(settings, image, callbacks);
    return image;
}

Image renderFields(const scene::Scene& scene, const FieldSet& fields, const RenderSettings& settings,
                   const RenderCallbacks& callbacks) {
    detail::checkSettings(settings);
    FieldsRenderer renderer(scene, fields);
    return renderer.render(settings, callbacks);
}

void FieldsRenderer::Impl::frame(const RenderSettings& settings, Image& image, const RenderCallbacks& callbacks) {
    detail::checkSettings(settings);
    const FieldSet& fields = *this->fields;
    const Medium medium = resolveMedium(*scene, settings);
    const PinholeCamera camera(selectCamera(*scene, settings.camera), settings.width, settings.height);
    const int width = settings.width, height = settings.height;
    const std::size_t pixelCount = std::size_t(width) * std::size_t(height);
    const int workers = detail::resolveThreadCount(settings.threads);
    while (scratch.size() < std::size_t(workers)) scratch.emplace_back(fields.evaluator());
    // About eight chunks per worker: enough to balance the load, few enough
    // that each chunk's row buffers are allocated a handful of times a frame.
    auto grainFor = [&](int rows) { return std::size_t(std::max(1, rows / (8 * workers))); };
    const Vec3 origin = camera.origin(), forward = camera.forward();
    const int lw = std::min(settings.latticeWidth, width), lh = std::min(settings.latticeHeight, height);
    const std::size_t latticeCount = std::size_t(lw) * std::size_t(lh);

    // 1. Primary rays, with each pixel's view depth and, per row, the
    //    deepest pixel that reads each lattice column.
    // Every buffer below is written in full each frame: resize, no clearing.
    hits.resize(pixelCount);
    pixelDepth.resize(pixelCount);
    pixelDirections.resize(pixelCount);
    rowLatticeDepth.resize(std::size_t(height) * std::size_t(lw));
    rowLatticeNear.resize(std::size_t(height) * std::size_t(lw));
    rowDepthMax.resize(std::size_t(height));
    // Per image column: its lattice taps (the same for every row).
    latticeColumns.resize(std::size_t(width));
    for (int px = 0; px < width; ++px) latticeColumns[std::size_t(px)] = latticeTap(px, width, lw);
    detail::parallelFor(
        std::size_t(height), grainFor(height), settings.threads,
        [&](std::size_t begin, std::size_t end, int) {
            // One row per batch: the tracer's 16-wide packets of coherent rays.
            std::vector<scene::Ray> rayRow(static_cast<std::size_t>(width));
            std::vector<scene::Hit> rowHits(static_cast<std::size_t>(width));
            std::vector<double> cosAxis(static_cast<std::size_t>(width));
            for (std::size_t py = begin; py < end; ++py) {
                Vec3* rowDirections = pixelDirections.data() + py * std::size_t(width);
                for (int px = 0; px < width; ++px) {
                    const Vec3 d = camera.pixelDirection(px, int(py));
                    rowDirections[px] = d;
                    cosAxis[std::size_t(px)] = dot(d, forward);
                    rayRow[std::size_t(px)] = detail::makeRay(origin, d, 0.f, detail::kInfinity);
                }
                geometry.tracer().intersect(rayRow, rowHits, /*coherent=*/true);
                double* columns = rowLatticeDepth.data() + py * std::size_t(lw);
                double* nearColumns = rowLatticeNear.data() + py * std::size_t(lw);
                std::fill(columns, columns + lw, 0.0);
                std::fill(nearColumns, nearColumns + lw, std::numeric_limits<double>::infinity());
                double rowMax = 0;
                for (int px = 0; px < width; ++px) {
                    const scene::Hit& h = rowHits[std::size_t(px)];
                    const std::size_t i = py * std::size_t(width) + std::size_t(px);
                    PrimaryHit& out = hits[i];
                    out = PrimaryHit{};
                    if (h.hit() && std::isfinite(h.t)) {
                        out.t = h.t;
                        out.object = h.geometryId;
                        out.triangle = h.primitiveId;
                        out.frontFacing = h.frontFacing;
                    }
                    const double z = double(out.t) * cosAxis[std::size_t(px)];
                    pixelDepth[i] = z;
                    rowMax = std::max(rowMax, z);
                    // Only the lattice rays this pixel reads with a non-zero weight.
                    const Tap& a = latticeColumns[std::size_t(px)];
                    columns[a.i0] = std::max(columns[a.i0], z);
                    nearColumns[a.i0] = std::min(nearColumns[a.i0], z);
                    if (a.f > 0) {
                        columns[a.i1] = std::max(columns[a.i1], z);
                        nearColumns[a.i1] = std::min(nearColumns[a.i1], z);
                    }
                }
                rowDepthMax[py] = rowMax;
            }
        },
        callbacks, "primary rays");

    // 2. Depth range: where some SRF is non-zero, in front of the farthest
    //    surface, within the camera's clip range.
    double zNear = std::max(camera.znear(), 0.0), zFar = -1;
    {
        double supportNear = std::numeric_limits<double>::infinity(), supportFar = -1;
        for (const FieldEvaluator::Support& s : fields.evaluator().lightSupports()) {
            const double zc = dot(s.centre - origin, forward);
            supportNear = std::min(supportNear, zc - s.radius);
            supportFar = std::max(supportFar, zc + s.radius);
        }
        const double surfaceFar = *std::max_element(rowDepthMax.begin(), rowDepthMax.end());
        zNear = std::max(zNear, supportNear);
        zFar = std::min(supportFar, surfaceFar);
        if (camera.zfar() > 0) zFar = std::min(zFar, camera.zfar());
    }
    const bool anyAirlight = zFar > zNear && fields.lightCount() > 0;
    const int planes = settings.planes;
    const double dz = anyAirlight ? (zFar - zNear) / planes : 0;

    // Deepest surface among the pixels that read each lattice ray: planes
    // behind it are never composited, so they are not evaluated.
    latticeDepth.assign(latticeCount, 0.0);
    latticeNear.assign(latticeCount, std::numeric_limits<double>::infinity());
    for (int py = 0; py < height; ++py) {
        const Tap b = latticeTap(py, height, lh);
        const double* columns = rowLatticeDepth.data() + std::size_t(py) * std::size_t(lw);
        const double* nearColumns = rowLatticeNear.data() + std::size_t(py) * std::size_t(lw);
        for (int row : {b.i0, b.f > 0 ? b.i1 : b.i0}) {
            double* d = latticeDepth.data() + std::size_t(row) * std::size_t(lw);
            double* e = latticeNear.data() + std::size_t(row) * std::size_t(lw);
            for (int a = 0; a < lw; ++a) {
                d[a] = std::max(d[a], columns[a]);
                e[a] = std::min(e[a], nearColumns[a]);
            }
        }
    }

    statistics = FieldsRenderer::FrameStatistics{};
    std::atomic<std::int64_t> pointCount{0}, nodeHits{0};
    const std::size_t rayStride = std::size_t(planes + 1) * 6;
    if (anyAirlight) {
        rays.resize(latticeCount * rayStride);
        detail::parallelFor(
            std::size_t(lh), grainFor(lh), settings.threads,
            [&](std::size_t begin, std::size_t end, int worker) {
                // One integrateMany() call per lattice row, every plane of every
                // ray of the row packed into full 16-point passes, each point
                // with its ray's phase coefficients. Plane-major: neighbouring
                // lanes are neighbouring rays at one depth, which share the
                // fields' interpolation corners (cache), where a ray's own
                // planes mostly do not.
                const int nCoeff = fields.coefficientCount();
                const std::size_t rowPoints = std::size_t(lw) * std::size_t(planes);
                std::vector<Vec3> points(rowPoints), values(rowPoints), directions(static_cast<std::size_t>(lw));
                std::vector<float> rhos(std::size_t(lw) * std::size_t(nCoeff)); // each ray's phase coefficients
                std::vector<int> pointsOfRay(static_cast<std::size_t>(lw)), slot(rowPoints), rayOf(rowPoints);
                std::vector<double> cosines(static_cast<std::size_t>(lw)), inverseCosines(static_cast<std::size_t>(lw));
                for (std::size_t b = begin; b < end; ++b) {
                    int deepest = 0;
                    for (int a = 0; a < lw; ++a) {
                        const Vec3 d = camera.direction((a + 0.5) * width / lw, (b + 0.5) * height / lh);
                        directions[std::size_t(a)] = d;
                        cosines[std::size_t(a)] = dot(d, forward);
                        inverseCosines[std::size_t(a)] = 1.0 / cosines[std::size_t(a)];
                        fields.evaluator().phaseCoefficients(d, medium.g, rhos.data() + std::size_t(a) * std::size_t(nCoeff));
                        const double zMaxHere = latticeDepth[b * std::size_t(lw) + std::size_t(a)];
                        int count = 0;
                        while (count < planes && zNear + count * dz < zMaxHere) ++count;
                        pointsOfRay[std::size_t(a)] = count;
                        deepest = std::max(deepest, count);
                    }
                    int count = 0;
                    for (int p = 0; p < deepest; ++p) {
                        const double zLo = zNear + p * dz;
                        for (int a = 0; a < lw; ++a) {
                            if (p >= pointsOfRay[std::size_t(a)]) continue;
                            const double zMaxHere = latticeDepth[b * std::size_t(lw) + std::size_t(a)];
                            const double zMinHere = latticeNear[b * std::size_t(lw) + std::size_t(a)];
                            // The slabs that hold the nearest and the deepest surface
                            // among the pixels this ray serves are sampled in front
                            // of them, not behind a surface (inside or under it,
                            // where the object's own OOF makes L_in ≈ 0).
                            double zHi = std::min(zLo + dz, zMaxHere);
                            if (zMinHere > zLo) zHi = std::min(zHi, zMinHere);
                            points[std::size_t(count)] =
                                origin + directions[std::size_t(a)] * ((0.5 * (zLo + zHi)) * inverseCosines[std::size_t(a)]);
                            rayOf[std::size_t(count)] = a;
                            slot[std::size_t(a) * std::size_t(planes) + std::size_t(p)] = count;
                            ++count;
                        }
                    }
                    fields.evaluator().integrateMany(points.data(), count, rhos.data(), nCoeff, -1, scratch[std::size_t(worker)],
                                         values.data(), rayOf.data());
                    pointCount.fetch_add(count, std::memory_order_relaxed);
                    for (int a = 0; a < lw; ++a) {
                        // The prefix sums A_p of this ray (planes past its points add 0).
                        const int* slotOfPlane = slot.data() + std::size_t(a) * std::size_t(planes);
                        const int rayPoints = pointsOfRay[std::size_t(a)];
                        const double dt = dz / cosines[std::size_t(a)];
                        const double attenuation = std::exp(-medium.sigmaT * dt), w = slabWeight(medium.sigmaT, dt);
                        float* out = rays.data() + (b * std::size_t(lw) + std::size_t(a)) * rayStride;
                        // Transmittance from the camera: e^(−σt·(t_near + p·Δt)).
                        double ar = 0, ag = 0, ab = 0;
                        double transmittance = std::exp(-medium.sigmaT * zNear / cosines[std::size_t(a)]);
                        for (int p = 0; p < rayPoints; ++p) {
                            const Vec3 l = clampPositive(values[std::size_t(slotOfPlane[p])]) * (medium.sigmaS * transmittance);
                            float* slab = out + std::size_t(p) * 6;
                            slab[0] = float(ar), slab[1] = float(ag), slab[2] = float(ab);
                            slab[3] = float(l.x), slab[4] = float(l.y), slab[5] = float(l.z);
                            ar += l.x * w, ag += l.y * w, ab += l.z * w;
                            transmittance *= attenuation;
                        }
                        for (int p = rayPoints; p <= planes; ++p) {
                            float* slab = out + std::size_t(p) * 6;
                            slab[0] = float(ar), slab[1] = float(ag), slab[2] = float(ab);
                            slab[3] = slab[4] = slab[5] = 0.f;
                        }
                    }
                }
            },
            callbacks, "sample planes");
    }

    // 4a. Surface irradiance at the nodes.
    const int n = fields.coefficientCount();
    const int spacingX = settings.surfaceSpacing > 0 ? settings.surfaceSpacing : std::max(1, width / lw);
    const int spacingY = settings.surfaceSpacing > 0 ? settings.surfaceSpacing : std::max(1, height / lh);
    const int nodesX = nodeCount(width, spacingX), nodesY = nodeCount(height, spacingY);
    nodes.resize(std::size_t(nodesX) * std::size_t(nodesY));

    // Irradiance at `count` surface pixels (one row's worth at most), grouped
    // by the object they lie on (that object is excluded from their
    // irradiance), so that each group is one integrateMany() call.
    struct SurfaceBatch {
        std::vector<int> order, pixel;
        std::vector<Vec3> points, normals, groupPoints, groupIrradiance, irradiance;
        std::vector<float> kernels;
        std::vector<std::uint32_t> object;
        explicit SurfaceBatch(std::size_t size, int n)
            : order(size), pixel(size), points(size), normals(size), groupPoints(size), groupIrradiance(size),
              irradiance(size), kernels(size * std::size_t(n)), object(size) {}
    };
    auto evaluateBatch = [&](SurfaceBatch& batch, int count, FieldEvaluator::Scratch& s) {
        for (int q = 0; q < count; ++q) batch.order[std::size_t(q)] = q;
        std::stable_sort(batch.order.begin(), batch.order.begin() + count,
                         [&](int l, int r) { return batch.object[std::size_t(l)] < batch.object[std::size_t(r)]; });
        for (int g = 0; g < count;) {
            const std::uint32_t object = batch.object[std::size_t(batch.order[std::size_t(g)])];
            int size = 0;
            for (; g + size < count; ++size) {
                const int q = batch.order[std::size_t(g + size)];
                if (batch.object[std::size_t(q)] != object) break;
                batch.groupPoints[std::size_t(size)] = batch.points[std::size_t(q)];
                fields.evaluator().cosineCoefficients(batch.normals[std::size_t(q)],
                                          batch.kernels.data() + std::size_t(size) * std::size_t(n));
            }
            fields.evaluator().integrateMany(batch.groupPoints.data(), size, batch.kernels.data(), n, int(object), s,
                                 batch.groupIrradiance.data());
            for (int k = 0; k < size; ++k)
                batch.irradiance[std::size_t(batch.order[std::size_t(g + k)])] = batch.groupIrradiance[std::size_t(k)];
            g += size;
        }
    };

    detail::parallelFor(
        std::size_t(nodesY), grainFor(nodesY), settings.threads,
        [&](std::size_t begin, std::size_t end, int worker) {
            SurfaceBatch batch(std::size_t(nodesX), n);
            for (std::size_t j = begin; j < end; ++j) {
                const int py = nodePixel(int(j), height, spacingY);
                int count = 0;
                for (int i = 0; i < nodesX; ++i) {
                    const int px = nodePixel(i, width, spacingX);
                    const PrimaryHit& hit = hits[std::size_t(py) * std::size_t(width) + std::size_t(px)];
                    SurfaceNode& node = nodes[j * std::size_t(nodesX) + std::size_t(i)];
                    node = SurfaceNode{};
                    if (hit.object == scene::Hit::kInvalidId) continue;
                    const Vec3& d = pixelDirections[std::size_t(py) * std::size_t(width) + std::size_t(px)];
                    node.object = hit.object;
                    node.position = origin + d * double(hit.t);
                    node.normal = detail::shadingNormal(geometry, hit, d);
                    batch.points[std::size_t(count)] = node.position;
                    batch.normals[std::size_t(count)] = node.normal;
                    batch.object[std::size_t(count)] = hit.object;
                    batch.pixel[std::size_t(count)] = i;
                    ++count;
                }
                evaluateBatch(batch, count, scratch[std::size_t(worker)]);
                nodeHits.fetch_add(count, std::memory_order_relaxed);
                for (int q = 0; q < count; ++q)
                    nodes[j * std::size_t(nodesX) + std::size_t(batch.pixel[std::size_t(q)])].irradiance =
                        batch.irradiance[std::size_t(q)];
            }
        },
        callbacks, "surface nodes");

    // 3 + 4b. Compositing and surfaces, per pixel.
    auto hasLayer = [&](const char* name, int channels) {
        const Layer* layer = image.find(name);
        return layer && layer->channels == channels && layer->pixels.size() == pixelCount * std::size_t(channels);
    };
    const bool reuse = image.width == width && image.height == height && image.layers.size() == 4 &&
                       hasLayer("airlight", 3) && hasLayer("surface", 3) && hasLayer("combined", 3) &&
                       hasLayer("depth", 1);
    if (!reuse) image = detail::makeImage(width, height);
    float* airlight = image.find("airlight")->pixels.data();
    float* surface = image.find("surface")->pixels.data();
    float* combined = image.find("combined")->pixels.data();
    float* depth = image.find("depth")->pixels.data();
    const double pi = 3.14159265358979323846;
    // Per image column: its node taps (the same for every row).
    nodeColumns.resize(std::size_t(width));
    for (int px = 0; px < width; ++px) nodeColumns[std::size_t(px)] = nodeTap(px, width, spacingX);
    std::atomic<std::int64_t> fallbackCount{0};
    const double sigmaT = medium.sigmaT;
    detail::parallelFor(
        std::size_t(height), grainFor(height), settings.threads,
        [&](std::size_t begin, std::size_t end, int worker) {
            SurfaceBatch fallback(static_cast<std::size_t>(width), n);
            std::vector<Vec3> irradiance(static_cast<std::size_t>(width));
            std::int64_t fallbacks = 0;
            for (std::size_t py = begin; py < end; ++py) {
                const Vec3* directions = pixelDirections.data() + py * std::size_t(width);
                // Irradiance: interpolated from the nodes, or evaluated here.
                const Tap ny = nodeTap(int(py), height, spacingY);
                const SurfaceNode* row0 = nodes.data() + std::size_t(ny.i0) * std::size_t(nodesX);
                const SurfaceNode* row1 = nodes.data() + std::size_t(ny.i1) * std::size_t(nodesX);
                int count = 0;
                for (int px = 0; px < width; ++px) {
                    const PrimaryHit& hit = hits[py * std::size_t(width) + std::size_t(px)];
                    if (hit.object == scene::Hit::kInvalidId) continue;
                    const Vec3& d = directions[std::size_t(px)];
                    const Vec3 x = origin + d * double(hit.t);
                    const Vec3 normal = detail::shadingNormal(geometry, hit, d);
                    const Tap& nx = nodeColumns[std::size_t(px)];
                    const SurfaceNode* corner[4] = {row0 + nx.i0, row0 + nx.i1, row1 + nx.i0, row1 + nx.i1};
                    const double weight[4] = {(1.0 - nx.f) * (1.0 - ny.f), double(nx.f) * (1.0 - ny.f),
                                              (1.0 - nx.f) * double(ny.f), double(nx.f) * double(ny.f)};
                    bool smooth = true;
                    Vec3 e;
                    for (int c = 0; c < 4 && smooth; ++c) {
                        if (weight[c] == 0) continue;
                        smooth = sameSmoothPiece(*corner[c], hit.object, x, normal, double(hit.t));
                        e += corner[c]->irradiance * weight[c];
                    }
                    if (smooth) {
                        irradiance[std::size_t(px)] = e;
                        continue;
                    }
                    fallback.points[std::size_t(count)] = x;
                    fallback.normals[std::size_t(count)] = normal;
                    fallback.object[std::size_t(count)] = hit.object;
                    fallback.pixel[std::size_t(count)] = px;
                    ++count;
                }
                evaluateBatch(fallback, count, scratch[std::size_t(worker)]);
                fallbacks += count;
                for (int q = 0; q < count; ++q)
                    irradiance[std::size_t(fallback.pixel[std::size_t(q)])] = fallback.irradiance[std::size_t(q)];

                const Tap lb = latticeTap(int(py), height, lh);
                const float* rays0 = rays.data() + std::size_t(lb.i0) * std::size_t(lw) * rayStride;
                const float* rays1 = rays.data() + std::size_t(lb.i1) * std::size_t(lw) * rayStride;
                for (int px = 0; px < width; ++px) {
                    const std::size_t i = py * std::size_t(width) + std::size_t(px);
                    const PrimaryHit& hit = hits[i];
                    const double tHit = double(hit.t);
                    Vec3 c;
                    if (anyAirlight) {
                        const double cosAxis = dot(directions[std::size_t(px)], forward);
                        const double zRel = pixelDepth[i] - zNear;
                        // Slab k holds the surface (k = P past the last plane);
                        // the cut part of it has length `len` along this pixel's ray.
                        int k = 0;
                        double cut = 0;
                        if (zRel > 0) {
                            const double slabs = zRel / dz;
                            k = slabs >= planes ? planes : int(slabs);
                            if (k < planes) cut = slabWeight(sigmaT, (zRel - k * dz) / cosAxis);
                        }
                        const Tap& la = latticeColumns[std::size_t(px)];
                        const float wa[4] = {(1 - la.f) * (1 - lb.f), la.f * (1 - lb.f), (1 - la.f) * lb.f, la.f * lb.f};
                        const float* r[4] = {rays0 + std::size_t(la.i0) * rayStride, rays0 + std::size_t(la.i1) * rayStride,
                                             rays1 + std::size_t(la.i0) * rayStride, rays1 + std::size_t(la.i1) * rayStride};
                        // A_k and the cut slab's L_in, both already attenuated
                        // from the camera along the lattice rays.
                        double prefix[3] = {}, slab[3] = {};
                        for (int q = 0; q < 4; ++q) {
                            const float* at = r[q] + std::size_t(k) * 6;
                            for (int ch = 0; ch < 3; ++ch) {
                                prefix[ch] += wa[q] * at[ch];
                                slab[ch] += wa[q] * at[3 + ch];
                            }
                        }
                        for (int ch = 0; ch < 3; ++ch) c[ch] = prefix[ch] + slab[ch] * cut;
                    }
                    Vec3 s;
                    if (hit.object != scene::Hit::kInvalidId) {
                        const scene::Material& material = geometry.material(hit.object, hit.triangle);
                        const Vec3 e = clampPositive(irradiance[std::size_t(px)]);
                        s = Vec3(e.x * material.baseColor.x, e.y * material.baseColor.y, e.z * material.baseColor.z) *
                            (1.0 / pi);
                        if (detail::seesEmittingSide(material, hit.frontFacing)) s += material.emission;
                        s *= std::exp(-sigmaT * tHit);
                    }
                    for (int ch = 0; ch < 3; ++ch) {
                        airlight[i * 3 + ch] = float(c[ch]);
                        surface[i * 3 + ch] = float(s[ch]);
                        combined[i * 3 + ch] = float(c[ch] + s[ch]);
                    }
                    depth[i] = hit.t;
                }
            }
            fallbackCount += fallbacks;
        },
        callbacks, "compositing");
    statistics.latticePoints = pointCount.load();
    statistics.surfaceNodes = nodeHits.load();
    statistics.surfaceFallbacks = fallbackCount.load();
}

} // namespace haze::view
