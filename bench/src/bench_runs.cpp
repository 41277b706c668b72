#include "bench_runs.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "bench_scenes.h"
#include "direction_set.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/scene/embree_ceiling.h"
#include "haze/view/compare.h"
#include "haze/view/render.h"

namespace haze::bench {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string mb(double bytes) { return formatNumber(bytes / 1e6) + " MB"; }

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v[v.size() / 2];
}

// The cone-stratified rays of one bake sample, from the layout alone
// (direction_set.h: the bake's bounding cone, frame and Fibonacci set).
void coneRays(const ShellLayout& layout, std::size_t sample, int rays, std::vector<scene::Ray>& out) {
    const int k = int(sample % std::size_t(layout.nPhi)), j = int(sample / std::size_t(layout.nPhi) % std::size_t(layout.nTheta));
    const int i = int(sample / (std::size_t(layout.nPhi) * std::size_t(layout.nTheta)));
    const Vec3 point = layout.samplePosition(i, j, k);
    const bake::Cone cone = bake::boundingCone(point, layout.centre, layout.boundingRadius * (1 + 1e-4) + 1e-6);
    const bake::Frame frame(cone.axis);
    const double offset = 2 * M_PI * (bake::hash32(std::uint32_t(sample) * 2654435761u + 0x9e3779b9u) / 4294967296.0);
    for (int n = 0; n < rays; ++n) {
        const Vec3 d = normalize(bake::fibonacciDirection(cone, frame, std::uint32_t(n), std::uint32_t(rays), offset));
        scene::Ray r;
        r.origin[0] = float(point.x), r.origin[1] = float(point.y), r.origin[2] = float(point.z);
        r.direction[0] = float(d.x), r.direction[1] = float(d.y), r.direction[2] = float(d.z);
        out.push_back(r);
    }
}

struct StageTimer {
    std::map<std::string, double> last;
    double start = nowSeconds();
    view::RenderCallbacks callbacks() {
        view::RenderCallbacks c;
        c.progress = [this](const std::string& stage, double) { last[stage] = nowSeconds(); };
        return c;
    }
};

view::RenderSettings paperSettings(int threads) {
    view::RenderSettings s;
    s.width = s.height = 512;
    s.planes = 32;
    s.latticeWidth = s.latticeHeight = 128;
    s.threads = threads;
    return s;
}

// Median seconds per frame of the fields method over `frames` frames (after one warm-up).
double fieldsFrameSeconds(const scene::Scene& scene, const view::FieldSet& fields, const view::RenderSettings& s,
                          int frames) {
    view::renderFields(scene, fields, s);
    std::vector<double> t;
    for (int f = 0; f < frames; ++f) {
        const double t0 = nowSeconds();
        view::renderFields(scene, fields, s);
        t.push_back(nowSeconds() - t0);
    }
    return median(t);
}

view::FieldSet loadFields(const scene::Scene& scene, const std::string& dir) {
    view::FieldSet::Options options;
    options.sigmaT = view::resolveMedium(scene, {}).sigmaT;
    return view::FieldSet::load(scene, dir, options);
}

double airlightError(const view::Image& a, const view::Image& b) {
    view::CompareOptions options;
    options.layers = {"airlight"};
    return view::compareImages(a, b, options).find("airlight")->relativeRmse;
}

} // namespace

Section paperBake(const RunConfig& config) {
    Section out;
    const scene::Scene scene = scene::loadScene(config.scenePath);
    const std::string floatDir = config.outputDir + "/fields", halfDir = config.outputDir + "/fields-half";
    bake::BakeParameters parameters; // the paper's: 32 shells, 32 × 32 directions, L = 4
    const double t0 = nowSeconds();
    const bake::BakeReport report = bakeQuietly(scene, parameters, floatDir, config.threads);
    const double total = nowSeconds() - t0;
    fs::create_directories(halfDir);

    Table bake{"Bake (paper configuration: 32 shells, 32 × 32 directions, L = 4; " + std::to_string(config.threads) +
                   " threads)",
               {"asset", "rays/sample", "rays", "seconds", "M rays/s", "bare Embree M rays/s", "fraction of ceiling",
                "noise / DC"},
               {},
               ""};
    Table size{"File size and half-float error",
               {"asset", "float32", "float16 (Blosc)", "max abs(half − float) / shell DC", "RMS / shell DC"},
               {},
               "Error: per shell, the largest (and RMS) difference of any coefficient between the half and the float "
               "file, divided by the mean |DC| of that shell (per channel); the worst shell is shown."};
    double floatBytes = 0, halfBytes = 0, worstHalf = 0;
    json assets = json::array();
    for (const bake::AssetRecord& a : report.jobs.at(0).assets) {
        const Field field = readField(a.path);
        // The ceiling: the same sample points and cone directions, a bare
        // Embree loop over the object's triangles, same thread count.
        const scene::Object* object = nullptr;
        for (const scene::Object& o : scene.objects)
            if (o.name == a.objectName) object = &o;
        if (!object) throw Error(a.path + ": no object \"" + a.objectName + "\"");
        const std::vector<Vec3> world = scene::worldPositions(*object);
        const int rays = int(std::max<std::int64_t>(16, a.raysPerSample));
        const std::size_t samples = field.layout.sampleCount();
        const std::size_t stride = std::max<std::size_t>(1, samples * std::size_t(rays) / 4'000'000);
        std::vector<scene::Ray> ceilingRays;
        for (std::size_t s = 0; s < samples; s += stride) coneRays(field.layout, s, rays, ceilingRays);
        const bool srf = a.kind == FieldKind::SourceRadiance;
        const scene::CeilingResult ceiling = scene::bareEmbreeThroughput(
            world, object->triangles, ceilingRays, config.threads,
            srf ? scene::CeilingQuery::Intersect : scene::CeilingQuery::Occluded, 2);
        const double rate = double(a.raysTraced) / std::max(a.bakeSeconds, 1e-9);

        // Half storage: write, read back, compare per shell.
        FieldWriteOptions half;
        half.precision = StoragePrecision::Float16;
        half.compression = Compression::Blosc;
        const std::string halfPath = halfDir + "/" + fs::path(a.path).filename().string();
        writeField(field, halfPath, half);
        const Field back = readField(halfPath);
        const int channels = field.channelCount(), n = field.coefficientCount();
        const std::size_t perShell = std::size_t(field.layout.nTheta) * std::size_t(field.layout.nPhi);
        double worstMax = 0, worstRms = 0;
        for (int shell = 0; shell < field.layout.nShells; ++shell)
            for (int c = 0; c < channels; ++c) {
                double dc = 0, maxErr = 0, sumSq = 0;
                for (std::size_t s = 0; s < perShell; ++s) {
                    const std::size_t base = ((std::size_t(shell) * perShell + s) * std::size_t(channels) + std::size_t(c)) * std::size_t(n);
                    dc += std::abs(field.coefficients[base]);
                    for (int k = 0; k < n; ++k) {
                        const double e = double(back.coefficients[base + std::size_t(k)]) - field.coefficients[base + std::size_t(k)];
                        maxErr = std::max(maxErr, std::abs(e));
                        sumSq += e * e;
                    }
                }
                dc /= double(perShell);
                if (dc <= 0) continue;
                worstMax = std::max(worstMax, maxErr / dc);
                worstRms = std::max(worstRms, std::sqrt(sumSq / double(perShell * std::size_t(n))) / dc);
            }
        const double halfSize = double(fs::file_size(halfPath));
        floatBytes += double(a.fileSizeBytes);
        halfBytes += halfSize;
        worstHalf = std::max(worstHalf, worstMax);
        const std::string name = fs::path(a.path).filename().string();
        bake.rows.push_back({name, std::to_string(a.raysPerSample), formatNumber(double(a.raysTraced)),
                             formatNumber(a.bakeSeconds), formatNumber(rate * 1e-6),
                             formatNumber(ceiling.raysPerSecond * 1e-6), formatNumber(rate / ceiling.raysPerSecond),
                             formatNumber(a.projectionNoise)});
        size.rows.push_back({name, mb(double(a.fileSizeBytes)), mb(halfSize), formatNumber(worstMax),
                             formatNumber(worstRms)});
        assets.push_back({{"asset", name},
                          {"kind", srf ? "srf" : "oof"},
                          {"rays_per_sample", a.raysPerSample},
                          {"rays", a.raysTraced},
                          {"bake_seconds", a.bakeSeconds},
                          {"rays_per_second", rate},
                          {"ceiling_rays_per_second", ceiling.raysPerSecond},
                          {"ceiling_rays", ceiling.rays},
                          {"fraction_of_ceiling", rate / ceiling.raysPerSecond},
                          {"projection_noise", a.projectionNoise},
                          {"float_bytes", a.fileSizeBytes},
                          {"half_bytes", halfSize},
                          {"half_max_error_over_dc", worstMax},
                          {"half_rms_error_over_dc", worstRms}});
    }
    bake.note = "Bake wall time in all: " + formatNumber(total) +
                " s. Ceiling: the same sample points and cone-stratified directions (every k-th sample, ~4 M rays "
                "per asset, twice), traced by rtcOccluded16 (OOF) / rtcIntersect16 (SRF) in a bare loop on the same "
                "threads (scene/embree_ceiling.h); for the SRF the bake also traces MIS surface-point rays. The ceiling "
                "packs every ray from a ~4 M-ray array, the OOF bake builds its directions in cache, so an OOF can "
                "exceed 1.";
    size.rows.push_back({"SRF + OOFs", mb(floatBytes), mb(halfBytes), formatNumber(worstHalf), ""});
    out.tables = {bake, size};
    out.json = {{"assets", assets},
                {"bake_wall_seconds", total},
                {"float_bytes", floatBytes},
                {"half_bytes", halfBytes},
                {"half_worst_max_error_over_dc", worstHalf}};
    return out;
}

Section paperRender(const RunConfig& config) {
    Section out;
    const scene::Scene scene = scene::loadScene(config.scenePath);
    const view::FieldSet fields = loadFields(scene, config.outputDir + "/fields");
    const view::RenderSettings settings = paperSettings(config.threads);

    // Fields method: frame time and its stages.
    const double frame = fieldsFrameSeconds(scene, fields, settings, config.quick ? 2 : 7);
    StageTimer timer;
    const double s0 = nowSeconds();
    view::renderFields(scene, fields, settings, timer.callbacks());
    const double planesSeconds = timer.last["sample planes"] - timer.last["primary rays"];
    const double compositeSeconds = timer.last["compositing"] - timer.last["sample planes"];
    const double primarySeconds = timer.last["primary rays"] - s0;

    // Lattice points per second on one core: every plane of every lattice ray
    // between the light's support bounds (no surface culling).
    double pointsPerSecond = 0;
    {
        const view::PinholeCamera camera(view::selectCamera(scene, ""), 512, 512);
        double zNear = 1e300, zFar = 0;
        for (const view::FieldSet::Support& s : fields.lightSupports()) {
            const double zc = dot(s.centre - camera.origin(), camera.forward());
            zNear = std::min(zNear, std::max(zc - s.radius, camera.znear()));
            zFar = std::max(zFar, zc + s.radius);
        }
        zFar = std::min(zFar, zNear + 10.0); // the example's surfaces end within 10 m
        view::FieldSet::Scratch scratch(fields);
        std::vector<Vec3> points(32), values(32);
        float rho[64];
        const double dz = (zFar - zNear) / 32;
        std::int64_t count = 0;
        const double t0 = nowSeconds();
        for (int rep = 0; rep < (config.quick ? 1 : 3); ++rep)
            for (int b = 0; b < 128; ++b)
                for (int a = 0; a < 128; ++a) {
                    const Vec3 d = camera.direction((a + 0.5) * 4, (b + 0.5) * 4);
                    fields.phaseCoefficients(d, 0.3, rho);
                    for (int p = 0; p < 32; ++p)
                        points[std::size_t(p)] = camera.origin() + d * ((zNear + (p + 0.5) * dz) / dot(d, camera.forward()));
                    fields.integrateMany(points.data(), 32, rho, 0, -1, scratch, values.data());
                    count += 32;
                }
        pointsPerSecond = double(count) / (nowSeconds() - t0);
    }

    // Reference at equal error (airlight, against a high-spp reference at
    // 128 × 128, where that is affordable); time at 512 × 512 scales with spp.
    view::RenderSettings small = settings;
    small.width = small.height = 128;
    view::RenderSettings ref = small;
    ref.method = view::RenderMethod::Reference;
    ref.spp = 16;
    double t0 = nowSeconds();
    view::renderReference(scene, ref);
    const double perSpp128 = (nowSeconds() - t0) / 16;
    const int truthSpp = int(std::clamp(std::pow(2, std::floor(std::log2((config.quick ? 5 : 40) / perSpp128))), 64.0, 8192.0));
    ref.spp = truthSpp;
    ref.seed = 12345;
    const view::Image truth = view::renderReference(scene, ref);
    const double fieldsError = airlightError(view::renderFields(scene, fields, small), truth);
    std::vector<int> spps = {4, 16, 64};
    double c2 = 0;
    json curve = json::array();
    for (int spp : spps) {
        ref.spp = spp;
        ref.seed = 7;
        const double e = airlightError(view::renderReference(scene, ref), truth);
        // e² ≈ c²/spp + c²/truthSpp (both references are noisy).
        c2 += e * e / (1.0 / spp + 1.0 / truthSpp) / double(spps.size());
        curve.push_back({{"spp", spp}, {"relative_rmse", e}});
    }
    const double excess = fieldsError * fieldsError / c2 - 1.0 / truthSpp;
    const bool bounded = excess <= 0;
    const double sppEqual = bounded ? double(truthSpp) : 1.0 / excess;
    ref = settings;
    ref.method = view::RenderMethod::Reference;
    ref.spp = 4;
    t0 = nowSeconds();
    view::renderReference(scene, ref);
    const double perSpp512 = (nowSeconds() - t0) / 4;
    const double referenceSeconds = perSpp512 * sppEqual;

    Table render{"Render (512 × 512, 32 planes, 128 × 128 lattice, " + std::to_string(config.threads) + " threads)",
                 {"method", "seconds/frame", "frames/s", "airlight rel. RMSE vs high-spp reference", "speed-up"},
                 {},
                 ""};
    render.rows.push_back({"fields", formatNumber(frame), formatNumber(1 / frame), formatNumber(fieldsError), "1"});
    render.rows.push_back({"reference @ " + formatNumber(sppEqual) + (bounded ? "+" : "") + " spp (equal error)",
                           formatNumber(referenceSeconds), formatNumber(1 / referenceSeconds), formatNumber(fieldsError),
                           formatNumber(referenceSeconds / frame)});
    render.note = "Fields stages of one frame: primary rays " + formatNumber(primarySeconds) + " s, sample planes " +
                  formatNumber(planesSeconds) + " s, compositing + surfaces " + formatNumber(compositeSeconds) +
                  " s. Lattice points per second on one core (1 light, 2 occluders, L = 4): " +
                  formatNumber(pointsPerSecond * 1e-6) + " M. Error measured at 128 × 128 against the reference at " +
                  std::to_string(truthSpp) + " spp; reference MC error fitted as c/√spp at 4, 16, 64 spp; reference " +
                  "time at 512 × 512 = (measured seconds per spp at 4 spp) × spp" +
                  (bounded ? "; the fields error is below the high-spp reference's own noise: the spp is a lower bound." : ".");
    out.tables = {render};
    out.json = {{"fields_seconds_per_frame", frame},
                {"fields_stage_seconds", {{"primary_rays", primarySeconds}, {"sample_planes", planesSeconds}, {"compositing_surfaces", compositeSeconds}}},
                {"lattice_points_per_second_one_core", pointsPerSecond},
                {"fields_airlight_relative_rmse", fieldsError},
                {"truth_spp", truthSpp},
                {"reference_curve", curve},
                {"reference_spp_equal_error", sppEqual},
                {"reference_spp_is_lower_bound", bounded},
                {"reference_seconds_per_spp_512", perSpp512},
                {"reference_seconds_equal_error", referenceSeconds},
                {"speedup", referenceSeconds / frame}};
    return out;
}

Section scaling(const RunConfig& config) {
    Section out;
    const int threads = config.threads;
    json j;

    // Bake cost: shells × directions × rays (the example's table OOF).
    {
        const scene::Scene scene = scene::loadScene(config.scenePath);
        struct Case { int shells, dirs, rays; };
        const std::vector<Case> cases = config.quick ? std::vector<Case>{{4, 8, 64}, {8, 8, 64}}
                                                     : std::vector<Case>{{8, 16, 256}, {16, 16, 256}, {16, 32, 256}, {16, 32, 1024}, {32, 32, 1024}};
        Table t{"Bake time against shells × directions × rays (Table OOF)", {"shells", "directions", "rays/sample", "rays", "seconds", "M rays/s"}, {}, ""};
        Plot plot{"Bake time against rays traced", "rays traced", "seconds", true, true, {}, {{"Table OOF", {}}}};
        json rows = json::array();
        for (const Case& c : cases) {
            bake::BakeParameters p;
            p.nShells = c.shells;
            p.nTheta = p.nPhi = c.dirs;
            p.raysPerSample = c.rays;
            p.only = {"Table"};
            const bake::BakeReport r = bakeQuietly(scene, p, config.outputDir + "/sweep-bake", threads);
            for (const bake::AssetRecord& a : r.jobs.at(0).assets) {
                if (a.kind != FieldKind::ObjectOcclusion) continue;
                t.rows.push_back({std::to_string(c.shells), std::to_string(c.dirs) + " × " + std::to_string(c.dirs),
                                  std::to_string(a.raysPerSample), formatNumber(double(a.raysTraced)),
                                  formatNumber(a.bakeSeconds), formatNumber(a.raysTraced / a.bakeSeconds * 1e-6)});
                plot.x.push_back(double(a.raysTraced));
                plot.series[0].y.push_back(a.bakeSeconds);
                rows.push_back({{"shells", c.shells}, {"directions", c.dirs * c.dirs}, {"rays_per_sample", a.raysPerSample},
                                {"rays", a.raysTraced}, {"seconds", a.bakeSeconds}});
            }
        }
        out.tables.push_back(t);
        out.plots.push_back({"bake_vs_rays.svg", plot});
        j["bake_vs_rays"] = rows;
    }
    // Bake cost against triangle count (a bumpy sphere, no repair).
    {
        const std::vector<std::int64_t> counts = config.quick ? std::vector<std::int64_t>{1000, 10000}
                                                              : std::vector<std::int64_t>{10000, 100000, 1000000};
        Table t{"Bake time against triangle count (sphere OOF, 8 shells, 16 × 16, 256 rays/sample, no repair)", {"triangles", "rays", "seconds", "M rays/s"}, {}, ""};
        Plot plot{"Bake time against triangle count", "triangles", "seconds", true, true, {}, {{"sphere OOF", {}}}};
        json rows = json::array();
        for (std::int64_t n : counts) {
            const scene::Scene scene = sphereScene(n);
            bake::BakeParameters p;
            p.nShells = 8;
            p.nTheta = p.nPhi = 16;
            p.raysPerSample = 256;
            p.repair = false;
            p.sigmaT = 0.1;
            const bake::BakeReport r = bakeQuietly(scene, p, config.outputDir + "/sweep-triangles", threads);
            const bake::AssetRecord& a = r.jobs.at(0).assets.at(0);
            const double tris = double(scene.objects[0].triangles.size());
            t.rows.push_back({formatNumber(tris), formatNumber(double(a.raysTraced)), formatNumber(a.bakeSeconds),
                              formatNumber(a.raysTraced / a.bakeSeconds * 1e-6)});
            plot.x.push_back(tris);
            plot.series[0].y.push_back(a.bakeSeconds);
            rows.push_back({{"triangles", tris}, {"rays", a.raysTraced}, {"seconds", a.bakeSeconds}});
        }
        out.tables.push_back(t);
        out.plots.push_back({"bake_vs_triangles.svg", plot});
        j["bake_vs_triangles"] = rows;
    }
    // Render against lights and occluders (grid scenes, 16 rays/sample: the
    // content does not change the cost).
    {
        const std::vector<int> counts = config.quick ? std::vector<int>{1, 4} : std::vector<int>{1, 4, 16};
        Table t{"Render time against lights and occluders (512 × 512, 32 planes, 128 × 128 lattice)", {"lights", "occluders", "seconds/frame", "frames/s"}, {}, ""};
        Plot plot{"Render time against lights / occluders", "count", "seconds per frame", true, true, {}, {{"lights (1 occluder)", {}}, {"occluders (1 light)", {}}}};
        json rows = json::array();
        plot.x = std::vector<double>(counts.begin(), counts.end());
        for (int which = 0; which < 2; ++which)
            for (int n : counts) {
                const int lights = which == 0 ? n : 1, occluders = which == 0 ? 1 : n;
                const scene::Scene scene = gridScene(lights, occluders);
                bake::BakeParameters p;
                p.raysPerSample = 16;
                p.repair = false;
                const std::string dir = config.outputDir + "/sweep-grid";
                fs::remove_all(dir);
                bakeQuietly(scene, p, dir, threads);
                const view::FieldSet fields = loadFields(scene, dir);
                const double frame = fieldsFrameSeconds(scene, fields, paperSettings(threads), config.quick ? 1 : 3);
                t.rows.push_back({std::to_string(lights), std::to_string(occluders), formatNumber(frame), formatNumber(1 / frame)});
                plot.series[std::size_t(which)].y.push_back(frame);
                rows.push_back({{"lights", lights}, {"occluders", occluders}, {"seconds_per_frame", frame}});
            }
        out.tables.push_back(t);
        out.plots.push_back({"render_vs_objects.svg", plot});
        j["render_vs_objects"] = rows;
    }
    // Render against planes and lattice size (the example scene).
    {
        const scene::Scene scene = scene::loadScene(config.scenePath);
        const view::FieldSet fields = loadFields(scene, config.outputDir + "/fields");
        const std::vector<int> planes = {8, 16, 32, 64}, lattices = {32, 64, 128, 256};
        Table t{"Render time against planes and lattice size (example scene, 512 × 512)", {"planes", "lattice", "seconds/frame", "frames/s"}, {}, ""};
        Plot pp{"Render time against planes (128 × 128 lattice)", "planes", "seconds per frame", true, true, {}, {{"fields", {}}}};
        Plot pl{"Render time against lattice size (32 planes)", "lattice side", "seconds per frame", true, true, {}, {{"fields", {}}}};
        json rows = json::array();
        for (int which = 0; which < 2; ++which)
            for (int v : which == 0 ? planes : lattices) {
                view::RenderSettings s = paperSettings(threads);
                if (which == 0) s.planes = v;
                else s.latticeWidth = s.latticeHeight = v;
                const double frame = fieldsFrameSeconds(scene, fields, s, config.quick ? 1 : 3);
                t.rows.push_back({std::to_string(s.planes), std::to_string(s.latticeWidth) + " × " + std::to_string(s.latticeHeight),
                                  formatNumber(frame), formatNumber(1 / frame)});
                Plot& plot = which == 0 ? pp : pl;
                plot.x.push_back(v);
                plot.series[0].y.push_back(frame);
                rows.push_back({{"planes", s.planes}, {"lattice", s.latticeWidth}, {"seconds_per_frame", frame}});
            }
        out.tables.push_back(t);
        out.plots.push_back({"render_vs_planes.svg", pp});
        out.plots.push_back({"render_vs_lattice.svg", pl});
        j["render_vs_planes_lattice"] = rows;
    }
    out.json = j;
    return out;
}

} // namespace haze::bench
