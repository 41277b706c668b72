// The fields method (docs/method.md §4; Fukui/Iwasaki, the paper's §4): the
// airlight integral of paper eq. (1) evaluated on view-aligned sample planes.
//
// 1. Primary rays (Embree, render pose) give each pixel's surface distance.
// 2. Planes at view depths z_p = near + (p + ½)·Δz, p = 0..P−1, each the
//    midpoint of a slab of thickness Δz (the slabs that hold the nearest and
//    the deepest surface among the pixels a lattice ray serves are sampled
//    in front of them: behind a surface the object's own OOF darkens L_in).
//    A W×H lattice of rays through the image; lattice point (a, b, p) sits on lattice ray (a, b) at depth z_p,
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

// Irradiance at up to `size` surface pixels (one row's worth), grouped by
// the object they lie on (that object is excluded from their irradiance), so
// that each group is one integrateMany() call.
struct SurfaceBatch {
    std::vector<int> order, pixel;
    std::vector<Vec3> points, normals, groupPoints, groupNormals, groupIrradiance, irradiance;
    std::vector<float> kernels;
    std::vector<std::uint32_t> object;
    SurfaceBatch(std::size_t size, int n)
        : order(size), pixel(size), points(size), normals(size), groupPoints(size), groupNormals(size),
          groupIrradiance(size),
          irradiance(size), kernels(size * std::size_t(n)), object(size) {}

    /// Fills irradiance[0, count) from points, normals and object (with
    /// occluder proxies: FieldEvaluator::irradianceMany).
    void evaluate(const FieldSet& fields, int count, bool occluderProxies, FieldEvaluator::Scratch& scratch) {
        const int n = fields.coefficientCount();
        for (int q = 0; q < count; ++q) order[std::size_t(q)] = q;
        std::stable_sort(order.begin(), order.begin() + count,
                         [&](int l, int r) { return object[std::size_t(l)] < object[std::size_t(r)]; });
        for (int g = 0; g < count;) {
            const std::uint32_t group = object[std::size_t(order[std::size_t(g)])];
            int size = 0;
            for (; g + size < count; ++size) {
                const int q = order[std::size_t(g + size)];
                if (object[std::size_t(q)] != group) break;
                groupPoints[std::size_t(size)] = points[std::size_t(q)];
                groupNormals[std::size_t(size)] = normals[std::size_t(q)];
                fields.evaluator().cosineCoefficients(normals[std::size_t(q)], kernels.data() + std::size_t(size) * std::size_t(n));
            }
            fields.evaluator().irradianceMany(groupPoints.data(), groupNormals.data(), size, kernels.data(),
                                              n, int(group), occluderProxies, scratch,
                                              groupIrradiance.data());
            for (int k = 0; k < size; ++k) irradiance[std::size_t(order[std::size_t(g + k)])] = groupIrradiance[std::size_t(k)];
            g += size;
        }
    }
};

// The work space of one lattice row of samplePlanes().
struct PlaneRow {
    std::vector<Vec3> points, values, directions;
    std::vector<float> rhos; // each ray's phase coefficients
    std::vector<int> pointsOfRay, slot, rayOf;
    std::vector<double> cosines, inverseCosines;
    std::int64_t evaluated = 0; // lattice points evaluated
    PlaneRow(int lw, int planes, int nCoeff)
        : points(std::size_t(lw) * std::size_t(planes)), values(points.size()), directions(std::size_t(lw)),
          rhos(std::size_t(lw) * std::size_t(nCoeff)), pointsOfRay(std::size_t(lw)), slot(points.size()),
          rayOf(points.size()), cosines(std::size_t(lw)), inverseCosines(std::size_t(lw)) {}
};

/// The constants of one frame, shared by its stages.
struct Frame {
    const RenderSettings& settings;
    const Medium medium;
    const PinholeCamera camera;
    const int width, height;
    const int lw, lh; ///< lattice size, capped at the image size
    const std::size_t pixelCount, latticeCount;
    const int workers;
    const Vec3 origin, forward;
    // Depth range (depthRange()): planes at zNear + (p + ½)·dz.
    double zNear = 0, zFar = -1, dz = 0;
    bool anyAirlight = false;
    // Surface nodes: every spacing-th pixel.
    int spacingX = 1, spacingY = 1, nodesX = 0, nodesY = 0;

    Frame(const scene::Scene& scene, const RenderSettings& s)
        : settings(s), medium(resolveMedium(scene, s)), camera(selectCamera(scene, s.camera), s.width, s.height),
          width(s.width), height(s.height), lw(std::min(s.latticeWidth, s.width)),
          lh(std::min(s.latticeHeight, s.height)), pixelCount(std::size_t(s.width) * std::size_t(s.height)),
          latticeCount(std::size_t(lw) * std::size_t(lh)), workers(resolveThreadCount(s.threads)),
          origin(camera.origin()), forward(camera.forward()) {}
    std::size_t rayStride() const { return std::size_t(settings.planes + 1) * 6; }
    /// Occluder proxies clip polygon lights (airlight and surfaces) in the proxy method.
    bool occluderProxies() const {
        return settings.inScatter == InScatterMethod::Proxy && settings.useOccluderProxies;
    }
    /// About eight chunks per worker: enough to balance the load, few enough
    /// that each chunk's row buffers are allocated a handful of times a frame.
    std::size_t grainFor(int rows) const { return std::size_t(std::max(1, rows / (8 * workers))); }
};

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
    std::atomic<std::int64_t> mFallbacks{0}; // pixels of this frame shaded at the pixel

    void frame(const RenderSettings& settings, Image& image, const RenderCallbacks& callbacks);
    void tracePrimary(const Frame& f, const RenderCallbacks& callbacks);
    void depthRange(Frame& f);
    void samplePlanes(const Frame& f, const RenderCallbacks& callbacks);
    void samplePlanesOfRow(const Frame& f, std::size_t b, FieldEvaluator::Scratch& scratch, PlaneRow& row);
    void surfaceNodes(Frame& f, const RenderCallbacks& callbacks);
    void composite(const Frame& f, Image& image, const RenderCallbacks& callbacks);
    void rowIrradiance(const Frame& f, std::size_t py, SurfaceBatch& fallback, std::vector<Vec3>& irradiance,
                       FieldEvaluator::Scratch& scratch);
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
    Frame f(*scene, settings);
    while (scratch.size() < std::size_t(f.workers)) scratch.emplace_back(fields->evaluator());
    statistics = FieldsRenderer::FrameStatistics{};
    tracePrimary(f, callbacks);
    depthRange(f);
    if (f.anyAirlight) samplePlanes(f, callbacks);
    surfaceNodes(f, callbacks);
    composite(f, image, callbacks);
}

// 1. Primary rays, with each pixel's view depth and, per row, the deepest
//    and nearest pixel that reads each lattice column.
void FieldsRenderer::Impl::tracePrimary(const Frame& f, const RenderCallbacks& callbacks) {
    const int width = f.width, lw = f.lw;
    // Every buffer below is written in full each frame: resize, no clearing.
    hits.resize(f.pixelCount);
    pixelDepth.resize(f.pixelCount);
    pixelDirections.resize(f.pixelCount);
    rowLatticeDepth.resize(std::size_t(f.height) * std::size_t(lw));
    rowLatticeNear.resize(std::size_t(f.height) * std::size_t(lw));
    rowDepthMax.resize(std::size_t(f.height));
    // Per image column: its lattice taps (the same for every row).
    latticeColumns.resize(std::size_t(width));
    for (int px = 0; px < width; ++px) latticeColumns[std::size_t(px)] = latticeTap(px, width, lw);
    parallelFor(std::size_t(f.height), detail::stageOptions(f.settings.threads, f.grainFor(f.height), callbacks, "primary rays"),
                [&](std::size_t begin, std::size_t end, int) {
        // One row per batch: the tracer's 16-wide packets of coherent rays.
        std::vector<scene::Ray> rayRow(static_cast<std::size_t>(width));
        std::vector<scene::Hit> rowHits(static_cast<std::size_t>(width));
        std::vector<double> cosAxis(static_cast<std::size_t>(width));
        for (std::size_t py = begin; py < end; ++py) {
            Vec3* rowDirections = pixelDirections.data() + py * std::size_t(width);
            for (int px = 0; px < width; ++px) {
                const Vec3 d = f.camera.pixelDirection(px, int(py));
                rowDirections[px] = d;
                cosAxis[std::size_t(px)] = dot(d, f.forward);
                rayRow[std::size_t(px)] = detail::makeRay(f.origin, d, 0.f, detail::kInfinity);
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
    });
}

// 2. Depth range: where some SRF is non-zero, in front of the farthest
//    surface, within the camera's clip range; and per lattice ray the
//    deepest and nearest surface among the pixels that read it (planes
//    behind the deepest are never composited, so they are not evaluated).
void FieldsRenderer::Impl::depthRange(Frame& f) {
    double zNear = std::max(f.camera.znear(), 0.0), zFar = -1;
    double supportNear = std::numeric_limits<double>::infinity(), supportFar = -1;
    for (const FieldEvaluator::Support& s : fields->evaluator().lightSupports()) {
        const double zc = dot(s.centre - f.origin, f.forward);
        supportNear = std::min(supportNear, zc - s.radius);
        supportFar = std::max(supportFar, zc + s.radius);
    }
    const double surfaceFar = *std::max_element(rowDepthMax.begin(), rowDepthMax.end());
    zNear = std::max(zNear, supportNear);
    zFar = std::min(supportFar, surfaceFar);
    if (f.camera.zfar() > 0) zFar = std::min(zFar, f.camera.zfar());
    f.zNear = zNear;
    f.zFar = zFar;
    f.anyAirlight = zFar > zNear && fields->lightCount() > 0;
    f.dz = f.anyAirlight ? (zFar - zNear) / f.settings.planes : 0;

    const int lw = f.lw;
    latticeDepth.assign(f.latticeCount, 0.0);
    latticeNear.assign(f.latticeCount, std::numeric_limits<double>::infinity());
    for (int py = 0; py < f.height; ++py) {
        const Tap b = latticeTap(py, f.height, f.lh);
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
}

// 3a. L_in at every lattice point in front of its ray's deepest surface,
//     then each lattice ray's prefix sums A_p.
void FieldsRenderer::Impl::samplePlanes(const Frame& f, const RenderCallbacks& callbacks) {
    rays.resize(f.latticeCount * f.rayStride());
    std::atomic<std::int64_t> total{0};
    parallelFor(std::size_t(f.lh), detail::stageOptions(f.settings.threads, f.grainFor(f.lh), callbacks, "sample planes"),
                [&](std::size_t begin, std::size_t end, int worker) {
        PlaneRow row(f.lw, f.settings.planes, fields->coefficientCount());
        for (std::size_t b = begin; b < end; ++b) samplePlanesOfRow(f, b, scratch[std::size_t(worker)], row);
        total.fetch_add(row.evaluated, std::memory_order_relaxed);
    });
    statistics.latticePoints = total.load();
}

// One inScatteringMany() call per lattice row, every plane of every ray of the
// row packed into full 16-point passes, each point with its ray's phase
// coefficients. Plane-major: neighbouring lanes are neighbouring rays at one
// depth, which share the fields' interpolation corners (cache), where a
// ray's own planes mostly do not.
void FieldsRenderer::Impl::samplePlanesOfRow(const Frame& f, std::size_t b, FieldEvaluator::Scratch& scratch, PlaneRow& row) {
    const FieldSet& fields = *this->fields;
    const int lw = f.lw, planes = f.settings.planes, nCoeff = fields.coefficientCount();
    const double zNear = f.zNear, dz = f.dz;
    int deepest = 0;
    for (int a = 0; a < lw; ++a) {
        const Vec3 d = f.camera.direction((a + 0.5) * f.width / lw, (b + 0.5) * f.height / f.lh);
        row.directions[std::size_t(a)] = d;
        row.cosines[std::size_t(a)] = dot(d, f.forward);
        row.inverseCosines[std::size_t(a)] = 1.0 / row.cosines[std::size_t(a)];
        fields.evaluator().phaseCoefficients(d, f.medium.g, row.rhos.data() + std::size_t(a) * std::size_t(nCoeff));
        const double zMaxHere = latticeDepth[b * std::size_t(lw) + std::size_t(a)];
        int count = 0;
        while (count < planes && zNear + count * dz < zMaxHere) ++count;
        row.pointsOfRay[std::size_t(a)] = count;
        deepest = std::max(deepest, count);
    }
    int count = 0;
    for (int p = 0; p < deepest; ++p) {
        const double zLo = zNear + p * dz;
        for (int a = 0; a < lw; ++a) {
            if (p >= row.pointsOfRay[std::size_t(a)]) continue;
            const double zMaxHere = latticeDepth[b * std::size_t(lw) + std::size_t(a)];
            const double zMinHere = latticeNear[b * std::size_t(lw) + std::size_t(a)];
            // The slabs that hold the nearest and the deepest surface among
            // the pixels this ray serves are sampled in front of them, not
            // behind a surface (inside or under it, where the object's own
            // OOF makes L_in ≈ 0).
            double zHi = std::min(zLo + dz, zMaxHere);
            if (zMinHere > zLo) zHi = std::min(zHi, zMinHere);
            row.points[std::size_t(count)] =
                f.origin + row.directions[std::size_t(a)] * ((0.5 * (zLo + zHi)) * row.inverseCosines[std::size_t(a)]);
            row.rayOf[std::size_t(count)] = a;
            row.slot[std::size_t(a) * std::size_t(planes) + std::size_t(p)] = count;
            ++count;
        }
    }
    // σs is applied below with the transmittance; the values come back clamped at 0.
    PointViews views;
    views.directions = row.directions.data();
    views.phase = row.rhos.data();
    views.viewOf = row.rayOf.data();
    fields.evaluator().inScatteringMany(row.points.data(), count, views, 1.0, f.medium.g, f.settings.inScatter, scratch,
                                        row.values.data(), f.settings.useOccluderProxies);
    row.evaluated += count;
    const std::size_t rayStride = f.rayStride();
    const double sigmaT = f.medium.sigmaT;
    for (int a = 0; a < lw; ++a) {
        // The prefix sums A_p of this ray (planes past its points add 0).
        const int* slotOfPlane = row.slot.data() + std::size_t(a) * std::size_t(planes);
        const int rayPoints = row.pointsOfRay[std::size_t(a)];
        const double dt = dz / row.cosines[std::size_t(a)];
        const double attenuation = std::exp(-sigmaT * dt), w = slabWeight(sigmaT, dt);
        float* out = rays.data() + (b * std::size_t(lw) + std::size_t(a)) * rayStride;
        // Transmittance from the camera: e^(−σt·(t_near + p·Δt)).
        double ar = 0, ag = 0, ab = 0;
        double transmittance = std::exp(-sigmaT * zNear / row.cosines[std::size_t(a)]);
        for (int p = 0; p < rayPoints; ++p) {
            const Vec3 l = clampPositive(row.values[std::size_t(slotOfPlane[p])]) * (f.medium.sigmaS * transmittance);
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

// 4a. Surface irradiance at the nodes.
void FieldsRenderer::Impl::surfaceNodes(Frame& f, const RenderCallbacks& callbacks) {
    const int width = f.width, height = f.height;
    f.spacingX = f.settings.surfaceSpacing > 0 ? f.settings.surfaceSpacing : std::max(1, width / f.lw);
    f.spacingY = f.settings.surfaceSpacing > 0 ? f.settings.surfaceSpacing : std::max(1, height / f.lh);
    f.nodesX = nodeCount(width, f.spacingX);
    f.nodesY = nodeCount(height, f.spacingY);
    const int nodesX = f.nodesX;
    nodes.resize(std::size_t(nodesX) * std::size_t(f.nodesY));
    std::atomic<std::int64_t> nodeHits{0};
    parallelFor(std::size_t(f.nodesY), detail::stageOptions(f.settings.threads, f.grainFor(f.nodesY), callbacks, "surface nodes"),
                [&](std::size_t begin, std::size_t end, int worker) {
        SurfaceBatch batch(std::size_t(nodesX), fields->coefficientCount());
        for (std::size_t j = begin; j < end; ++j) {
            const int py = nodePixel(int(j), height, f.spacingY);
            int count = 0;
            for (int i = 0; i < nodesX; ++i) {
                const int px = nodePixel(i, width, f.spacingX);
                const PrimaryHit& hit = hits[std::size_t(py) * std::size_t(width) + std::size_t(px)];
                SurfaceNode& node = nodes[j * std::size_t(nodesX) + std::size_t(i)];
                node = SurfaceNode{};
                if (hit.object == scene::Hit::kInvalidId) continue;
                const Vec3& d = pixelDirections[std::size_t(py) * std::size_t(width) + std::size_t(px)];
                node.object = hit.object;
                node.position = f.origin + d * double(hit.t);
                node.normal = detail::shadingNormal(geometry, hit, d);
                batch.points[std::size_t(count)] = node.position;
                batch.normals[std::size_t(count)] = node.normal;
                batch.object[std::size_t(count)] = hit.object;
                batch.pixel[std::size_t(count)] = i;
                ++count;
            }
            batch.evaluate(*fields, count, f.occluderProxies(), scratch[std::size_t(worker)]);
            nodeHits.fetch_add(count, std::memory_order_relaxed);
            for (int q = 0; q < count; ++q)
                nodes[j * std::size_t(nodesX) + std::size_t(batch.pixel[std::size_t(q)])].irradiance =
                    batch.irradiance[std::size_t(q)];
        }
    });
    statistics.surfaceNodes = nodeHits.load();
}

// The irradiance of every surface pixel of row py: interpolated from the
// nodes where the pixel and its nodes lie on one smooth piece, else
// evaluated at the pixel (`fallback`).
void FieldsRenderer::Impl::rowIrradiance(const Frame& f, std::size_t py, SurfaceBatch& fallback,
                                         std::vector<Vec3>& irradiance, FieldEvaluator::Scratch& scratch) {
    const int width = f.width;
    const Vec3* directions = pixelDirections.data() + py * std::size_t(width);
    const Tap ny = nodeTap(int(py), f.height, f.spacingY);
    const SurfaceNode* row0 = nodes.data() + std::size_t(ny.i0) * std::size_t(f.nodesX);
    const SurfaceNode* row1 = nodes.data() + std::size_t(ny.i1) * std::size_t(f.nodesX);
    int count = 0;
    for (int px = 0; px < width; ++px) {
        const PrimaryHit& hit = hits[py * std::size_t(width) + std::size_t(px)];
        if (hit.object == scene::Hit::kInvalidId) continue;
        const Vec3& d = directions[std::size_t(px)];
        const Vec3 x = f.origin + d * double(hit.t);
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
    fallback.evaluate(*fields, count, f.occluderProxies(), scratch);
    for (int q = 0; q < count; ++q)
        irradiance[std::size_t(fallback.pixel[std::size_t(q)])] = fallback.irradiance[std::size_t(q)];
    mFallbacks.fetch_add(count, std::memory_order_relaxed);
}

// 3b + 4b. Compositing and surfaces, per pixel.
void FieldsRenderer::Impl::composite(const Frame& f, Image& image, const RenderCallbacks& callbacks) {
    const int width = f.width, height = f.height, planes = f.settings.planes;
    auto hasLayer = [&](const char* name, int channels) {
        const Layer* layer = image.find(name);
        return layer && layer->channels == channels && layer->pixels.size() == f.pixelCount * std::size_t(channels);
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
    for (int px = 0; px < width; ++px) nodeColumns[std::size_t(px)] = nodeTap(px, width, f.spacingX);
    mFallbacks = 0;
    const double sigmaT = f.medium.sigmaT, zNear = f.zNear, dz = f.dz;
    const std::size_t rayStride = f.rayStride();
    parallelFor(std::size_t(height), detail::stageOptions(f.settings.threads, f.grainFor(height), callbacks, "compositing"),
                [&](std::size_t begin, std::size_t end, int worker) {
        SurfaceBatch fallback(static_cast<std::size_t>(width), fields->coefficientCount());
        std::vector<Vec3> irradiance(static_cast<std::size_t>(width));
        for (std::size_t py = begin; py < end; ++py) {
            rowIrradiance(f, py, fallback, irradiance, scratch[std::size_t(worker)]);
            const Vec3* directions = pixelDirections.data() + py * std::size_t(width);
            const Tap lb = latticeTap(int(py), height, f.lh);
            const float* rays0 = rays.data() + std::size_t(lb.i0) * std::size_t(f.lw) * rayStride;
            const float* rays1 = rays.data() + std::size_t(lb.i1) * std::size_t(f.lw) * rayStride;
            for (int px = 0; px < width; ++px) {
                const std::size_t i = py * std::size_t(width) + std::size_t(px);
                const PrimaryHit& hit = hits[i];
                const double tHit = double(hit.t);
                Vec3 c;
                if (f.anyAirlight) {
                    const double cosAxis = dot(directions[std::size_t(px)], f.forward);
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
    });
    statistics.surfaceFallbacks = mFallbacks.load();
}

} // namespace haze::view
