#include "bench_runs.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "bench_scenes.h"
#include "direction_set.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/quantize.h"
#include "embree_ceiling.h"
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

view::RenderSettings paperSettings(int threads) {
    view::RenderSettings s;
    s.width = s.height = 512;
    s.planes = 32;
    s.latticeWidth = s.latticeHeight = 128;
    s.threads = threads;
    return s;
}

} // namespace

FrameTiming fieldsFrameTiming(const scene::Scene& scene, const view::FieldSet& fields, const view::RenderSettings& s,
                              int frames) {
    view::FieldsRenderer renderer(scene, fields);
    view::Image image;
    renderer.render(s, image); // warm-up: BVH, scratch and buffers
    std::vector<double> total;
    std::map<std::string, std::vector<double>> stages;
    std::vector<std::string> order;
    for (int f = 0; f < std::max(1, frames); ++f) {
        std::vector<std::pair<std::string, double>> ends;
        view::RenderCallbacks callbacks;
        callbacks.progress = [&](const std::string& stage, double fraction) {
            if (fraction >= 1) ends.push_back({stage, nowSeconds()});
        };
        const double t0 = nowSeconds();
        renderer.render(s, image, callbacks);
        const double t1 = nowSeconds();
        total.push_back(t1 - t0);
        double last = t0;
        for (const auto& [stage, at] : ends) {
            if (!stages.count(stage)) order.push_back(stage);
            stages[stage].push_back(at - last);
            last = at;
        }
    }
    FrameTiming out;
    out.seconds = median(total);
    out.fastest = *std::min_element(total.begin(), total.end());
    out.statistics = renderer.lastFrameStatistics();
    for (const std::string& stage : order) out.stages.push_back({stage, median(stages[stage])});
    return out;
}

std::string FrameTiming::describe() const {
    std::string text;
    for (const auto& [stage, seconds] : stages)
        text += (text.empty() ? "" : ", ") + stage + " " + formatNumber(seconds) + " s";
    return text + "; " + std::to_string(statistics.latticePoints) + " lattice points, " +
           std::to_string(statistics.surfaceNodes) + " surface nodes, " + std::to_string(statistics.surfaceFallbacks) +
           " pixels shaded at the pixel";
}

nlohmann::json FrameTiming::stagesJson() const {
    nlohmann::json j = nlohmann::json::object();
    for (const auto& [stage, seconds] : stages) j[stage] = seconds;
    j["lattice_points"] = statistics.latticePoints;
    j["surface_nodes"] = statistics.surfaceNodes;
    j["surface_pixels_shaded_at_pixel"] = statistics.surfaceFallbacks;
    return j;
}

namespace {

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

namespace {

/// The true error of a field: per shell √(Σ‖baked − reference‖² / Σ DC²)
/// over its samples and channels (DC of the reference), the largest over
/// the shells with a DC term (format/SPEC.md §6.2.2, the quantity
/// haze:projection_noise estimates).
double trueError(const Field& baked, const Field& reference) {
    const ShellLayout& layout = baked.layout;
    if (reference.coefficients.size() != baked.coefficients.size())
        throw Error("trueError: the reference has another layout");
    const std::size_t perShell = std::size_t(layout.nTheta) * layout.nPhi;
    const std::size_t stride = std::size_t(baked.sampleStride()), n = std::size_t(baked.coefficientCount());
    std::vector<double> error(std::size_t(layout.nShells)), dc(error.size());
    for (std::size_t s = 0; s < layout.sampleCount(); ++s) {
        const std::size_t shell = s / perShell;
        for (std::size_t c = 0; c < stride; ++c) {
            const double d = double(baked.coefficients[s * stride + c]) - reference.coefficients[s * stride + c];
            error[shell] += d * d;
        }
        for (std::size_t ch = 0; ch < std::size_t(baked.channelCount()); ++ch)
            dc[shell] += std::pow(double(reference.coefficients[s * stride + ch * n]), 2);
    }
    const double largestDc = *std::max_element(dc.begin(), dc.end());
    double worst = 0;
    for (std::size_t i = 0; i < dc.size(); ++i)
        if (dc[i] > 1e-18 * largestDc) worst = std::max(worst, std::sqrt(error[i] / dc[i]));
    return worst;
}

std::string estimatorOf(const bake::AssetRecord& a) {
    return json::parse(a.parametersJson).value("estimator", std::string("?"));
}

const bake::AssetRecord& sameAsset(const bake::BakeReport& report, const bake::AssetRecord& a) {
    for (const bake::AssetRecord& b : report.jobs.at(0).assets)
        if (b.objectName == a.objectName && b.kind == a.kind) return b;
    throw Error(a.path + ": not in the other bake");
}

/// The four bakes of the paper configuration in one run.
struct EstimatorBakes {
    bake::BakeParameters parameters;          ///< the default (automatic) bake's, storage lossless
    bake::BakeReport automatic, monteCarlo;   ///< the default bake; estimator = monte-carlo at the same target
    double automaticSeconds = 0, monteCarloSeconds = 0;
    /// The quadrature estimators at a 100 times smaller target.
    bake::BakeParameters quadratureReference;
    bake::BakeReport quadrature;
    /// The literal reference: 65536 Monte Carlo rays per sample with
    /// seed 1, independent of every other bake here (the Monte Carlo and the
    /// silhouette-cell bakes use seed 0; the quadrature SRF is not random).
    bake::BakeParameters raysReference;
    bake::BakeReport rays;
    double raysSeconds = 0;
};

EstimatorBakes bakeEstimators(const scene::Scene& scene, const RunConfig& config) {
    EstimatorBakes b;
    b.parameters.storageTolerance = 0; // lossless: the size table needs the exact values
    double t = nowSeconds();
    b.automatic = bakeQuietly(scene, b.parameters, config.outputDir + "/fields", config.threads);
    b.automaticSeconds = nowSeconds() - t;
    bake::BakeParameters monteCarlo = b.parameters;
    monteCarlo.estimator = bake::Estimator::MonteCarlo;
    t = nowSeconds();
    b.monteCarlo = bakeQuietly(scene, monteCarlo, config.outputDir + "/fields-monte-carlo", config.threads);
    b.monteCarloSeconds = nowSeconds() - t;
    b.quadratureReference = b.parameters;
    b.quadratureReference.estimator = bake::Estimator::Quadrature;
    b.quadratureReference.noiseTarget = b.parameters.noiseTarget / 100;
    b.quadrature = bakeQuietly(scene, b.quadratureReference, config.outputDir + "/fields-reference", config.threads);
    b.raysReference = b.parameters;
    b.raysReference.estimator = bake::Estimator::MonteCarlo;
    b.raysReference.raysPerSample = 65536;
    b.raysReference.seed = 1;
    t = nowSeconds();
    b.rays = bakeQuietly(scene, b.raysReference, config.outputDir + "/fields-reference-65536", config.threads);
    b.raysSeconds = nowSeconds() - t;
    return b;
}

/// The automatic estimators against Monte Carlo (seconds, recorded noise,
/// true error against the quadrature reference, speed-ups), and the true
/// errors against both references; `json` gets their figures.
std::vector<Table> estimatorTables(const EstimatorBakes& b, const RunConfig& config, json& out) {
    Table comparison{"Bake: the automatic estimators against Monte Carlo (paper configuration: 32 shells, 32 × 32 "
                     "directions, L = 4, noise target " + formatNumber(b.parameters.noiseTarget) + "; " +
                         std::to_string(config.threads) + " threads, one run)",
                     {"asset", "estimator", "rays/sample", "seconds", "noise / DC", "true error", "Monte Carlo rays/sample",
                      "Monte Carlo seconds", "Monte Carlo noise / DC", "Monte Carlo true error", "speed-up"},
                     {},
                     ""};
    Table references{"True error against both references (the same run)",
                     {"asset", "estimator", "vs quadrature reference", "vs 65536-ray reference",
                      "Monte Carlo vs quadrature reference", "Monte Carlo vs 65536-ray reference",
                      "65536-ray reference: recorded noise", "65536-ray reference vs quadrature reference",
                      "quadrature reference: recorded noise"},
                     {},
                     ""};
    json rows = json::array();
    double srfSeconds = 0, srfMonteCarloSeconds = 0, worstRatio = 1e300, bestRatio = 0;
    double worstLiteralRatio = 1e300, bestLiteralRatio = 0, quadratureNoise = 0;
    for (const bake::AssetRecord& a : b.automatic.jobs.at(0).assets) {
        const bake::AssetRecord& m = sameAsset(b.monteCarlo, a);
        const bake::AssetRecord& q = sameAsset(b.quadrature, a);
        const bake::AssetRecord& r = sameAsset(b.rays, a);
        const Field quadrature = readField(q.path), rays = readField(r.path);
        const Field automatic = readField(a.path), monteCarlo = readField(m.path);
        const double error = trueError(automatic, quadrature), monteCarloError = trueError(monteCarlo, quadrature);
        const double literal = trueError(automatic, rays), monteCarloLiteral = trueError(monteCarlo, rays);
        const double raysError = trueError(rays, quadrature);
        quadratureNoise = std::max(quadratureNoise, q.projectionNoise);
        for (const double ratio : {a.projectionNoise / error, m.projectionNoise / monteCarloError})
            worstRatio = std::min(worstRatio, ratio), bestRatio = std::max(bestRatio, ratio);
        for (const double ratio : {a.projectionNoise / literal, m.projectionNoise / monteCarloLiteral})
            worstLiteralRatio = std::min(worstLiteralRatio, ratio), bestLiteralRatio = std::max(bestLiteralRatio, ratio);
        if (a.kind == FieldKind::SourceRadiance) srfSeconds += a.bakeSeconds, srfMonteCarloSeconds += m.bakeSeconds;
        const std::string name = fs::path(a.path).filename().string();
        comparison.rows.push_back({name, estimatorOf(a), std::to_string(a.raysPerSample), formatNumber(a.bakeSeconds),
                                   formatNumber(a.projectionNoise), formatNumber(error), std::to_string(m.raysPerSample),
                                   formatNumber(m.bakeSeconds), formatNumber(m.projectionNoise),
                                   formatNumber(monteCarloError), formatNumber(m.bakeSeconds / a.bakeSeconds)});
        references.rows.push_back({name, estimatorOf(a), formatNumber(error), formatNumber(literal),
                                   formatNumber(monteCarloError), formatNumber(monteCarloLiteral),
                                   formatNumber(r.projectionNoise), formatNumber(raysError),
                                   formatNumber(q.projectionNoise)});
        rows.push_back({{"asset", name},
                        {"estimator", estimatorOf(a)},
                        {"rays_per_sample", a.raysPerSample},
                        {"bake_seconds", a.bakeSeconds},
                        {"projection_noise", a.projectionNoise},
                        {"true_error", error},
                        {"true_error_vs_65536_rays", literal},
                        {"monte_carlo_estimator", estimatorOf(m)},
                        {"monte_carlo_rays_per_sample", m.raysPerSample},
                        {"monte_carlo_bake_seconds", m.bakeSeconds},
                        {"monte_carlo_projection_noise", m.projectionNoise},
                        {"monte_carlo_true_error", monteCarloError},
                        {"monte_carlo_true_error_vs_65536_rays", monteCarloLiteral},
                        {"reference_projection_noise", q.projectionNoise},
                        {"reference_65536_rays_projection_noise", r.projectionNoise},
                        {"reference_65536_rays_true_error", raysError},
                        {"reference_65536_rays_bake_seconds", r.bakeSeconds},
                        {"speedup", m.bakeSeconds / a.bakeSeconds}});
    }
    comparison.rows.push_back({"whole bake (wall)", "", "", formatNumber(b.automaticSeconds), "", "", "",
                               formatNumber(b.monteCarloSeconds), "", "",
                               formatNumber(b.monteCarloSeconds / b.automaticSeconds)});
    comparison.note =
        "Seconds per asset include the automatic choice's pilots. noise / DC: the recorded haze:projection_noise "
        "(format/SPEC.md §6.2.2: the estimated RMS projection error over the RMS DC term, worst shell). True error: "
        "the same ratio measured against a reference bake, the largest over the shells; here against the "
        "quadrature estimators at noise target " + formatNumber(b.quadratureReference.noiseTarget) +
        " (recorded noise at most " + formatNumber(quadratureNoise) +
        "); the next table gives it against a 65536-ray Monte Carlo bake too. Recorded / true error over all eight "
        "estimates: " + formatNumber(worstRatio) + " to " + formatNumber(bestRatio) +
        ". SRF alone: " + formatNumber(srfMonteCarloSeconds / srfSeconds) + "x.";
    references.note =
        "The 65536-ray reference is the issue's literal one: the Monte Carlo estimator at 65536 rays per sample with "
        "seed 1 (haze-bake --estimator monte-carlo --rays 65536 --seed 1; wall time " + formatNumber(b.raysSeconds) +
        " s), independent of the bakes it measures. Its own error (recorded, and measured against the quadrature "
        "reference) enters every figure against it: the errors add in quadrature per shell, so against it every "
        "estimator looks at least about as bad as the reference itself. Recorded / true error against it over all "
        "eight estimates: " + formatNumber(worstLiteralRatio) + " to " + formatNumber(bestLiteralRatio) + ".";
    out["comparison"] = rows;
    out["bake_wall_seconds"] = b.automaticSeconds;
    out["monte_carlo_bake_wall_seconds"] = b.monteCarloSeconds;
    out["reference_65536_rays_bake_wall_seconds"] = b.raysSeconds;
    out["whole_bake_speedup"] = b.monteCarloSeconds / b.automaticSeconds;
    out["srf_speedup"] = srfMonteCarloSeconds / srfSeconds;
    out["recorded_over_true_error"] = {worstRatio, bestRatio};
    out["recorded_over_true_error_vs_65536_rays"] = {worstLiteralRatio, bestLiteralRatio};
    return {comparison, references};
}

} // namespace

Section paperBake(const RunConfig& config) {
    Section out;
    const scene::Scene scene = scene::loadScene(config.scenePath);
    const std::string halfDir = config.outputDir + "/fields-half";
    const std::string quantizedDir = config.outputDir + "/fields-quantized";
    // The default (automatic) bake, the Monte Carlo estimator in the same run
    // at the same noise target, and two references for the true errors.
    const EstimatorBakes bakes = bakeEstimators(scene, config);
    const bake::BakeReport& report = bakes.automatic;
    const bake::BakeReport& monteCarlo = bakes.monteCarlo;
    fs::create_directories(halfDir);
    fs::create_directories(quantizedDir);
    json estimatorJson;
    const std::vector<Table> estimators = estimatorTables(bakes, config, estimatorJson);

    Table bake{"Monte Carlo bake against the bare-Embree ceiling (the same run's Monte Carlo bake)",
               {"asset", "rays/sample", "rays", "seconds", "M rays/s", "bare Embree M rays/s", "fraction of ceiling",
                "noise / DC"},
               {},
               ""};
    const bake::BakeParameters defaults;
    Table size{"File size and storage error",
               {"asset", "float32", "float16", "default", "default, zip", "default, format 1.0", "default stored as", "half max / DC",
                "half RMS / DC", "default max / DC", "default RMS / DC"},
               {},
               "Blosc unless marked zip. default: haze-bake's default storage, error-bounded quantisation with ε = " +
                   formatNumber(defaults.storageTolerance) +
                   " (format/SPEC.md §6.7; each coefficient grid float16 where half rounding keeps the bound in "
                   "every shell, else float32; 'stored as' counts the half grids). default, zip: the same values "
                   "with Zip compression. default, format 1.0: the same values with the SRF as RGB grids (haze-bake "
                   "--format 1.0; the default stores a one-colour light's SRF as colour × scalar, format 2.0, "
                   "SPEC §6.8). float32 and float16 are format 2.0 too. Error: per "
                   "shell and channel, the largest (and RMS) |stored − float32| over all coefficients of the shell, "
                   "divided by the shell's mean |DC|; the worst shell is shown (max and RMS maximised separately)."};
    double floatBytes = 0, halfBytes = 0, quantizedBytes = 0, zipBytes = 0, rgbBytes = 0, worstHalf = 0, worstQuantized = 0;
    double lightFloat = 0, lightHalf = 0, lightQuantized = 0, lightZip = 0, lightRgb = 0; // SRF + OOF of the area light
    json assets = json::array();
    for (const bake::AssetRecord& a : report.jobs.at(0).assets) {
        const Field field = readField(a.path);
        const bake::AssetRecord& mc = sameAsset(monteCarlo, a);
        // The ceiling: the same sample points and cone directions, a bare
        // Embree loop over the object's triangles, same thread count.
        const scene::Object* object = nullptr;
        for (const scene::Object& o : scene.objects)
            if (o.name == a.objectName) object = &o;
        if (!object) throw Error(a.path + ": no object \"" + a.objectName + "\"");
        const std::vector<Vec3> world = scene::worldPositions(*object);
        const int rays = int(std::max<std::int64_t>(16, mc.raysPerSample));
        const std::size_t samples = field.layout.sampleCount();
        const std::size_t stride = std::max<std::size_t>(1, samples * std::size_t(rays) / 4'000'000);
        const bool srf = a.kind == FieldKind::SourceRadiance;
        // Best of three: a ceiling is what the machine can do, and a short
        // loop on a shared machine is easily slowed (it read 2x the bake once).
        scene::CeilingResult ceiling;
        for (int attempt = 0; attempt < 3; ++attempt) {
            const scene::CeilingResult r = scene::bareEmbreeThroughput(
                world, object->triangles, (samples + stride - 1) / stride,
                [&](std::size_t batch, std::vector<scene::Ray>& out) { coneRays(field.layout, batch * stride, rays, out); },
                config.threads, srf ? scene::CeilingQuery::Intersect : scene::CeilingQuery::Occluded, 2);
            if (r.raysPerSecond > ceiling.raysPerSecond) ceiling = r;
        }
        const double rate = double(mc.raysTraced) / std::max(mc.bakeSeconds, 1e-9);

        // Plain half and the default (quantised) storage: write, read back,
        // compare per shell against the lossless bake.
        const std::string fileName = fs::path(a.path).filename().string();
        FieldWriteOptions half;
        half.precision = StoragePrecision::Float16;
        half.compression = Compression::Blosc;
        const std::string halfPath = halfDir + "/" + fileName;
        writeField(field, halfPath, half);
        const ShellError halfError = measureShellError(field, readField(halfPath));
        FieldWriteOptions quantized = half; // haze-bake's default
        quantized.relativeTolerance = defaults.storageTolerance;
        const std::string quantizedPath = quantizedDir + "/" + fileName;
        const FieldWriteResult written = writeField(field, quantizedPath, quantized);
        const ShellError quantizedError = measureShellError(field, readField(quantizedPath));
        FieldWriteOptions zip = quantized;
        zip.compression = Compression::Zip;
        const std::string zipPath = quantizedDir + "/zip-" + fileName;
        writeField(field, zipPath, zip);
        const double zipSize = double(fs::file_size(zipPath));
        FieldWriteOptions rgb = quantized;
        rgb.scalarSrf = false;
        const std::string rgbPath = quantizedDir + "/v1-" + fileName;
        writeField(field, rgbPath, rgb);
        const double rgbSize = double(fs::file_size(rgbPath));
        rgbBytes += rgbSize;
        const double worstMax = halfError.maxOverDc, worstRms = halfError.rmsOverDc;
        const double halfSize = double(fs::file_size(halfPath)), quantizedSize = double(fs::file_size(quantizedPath));
        const auto halfGrids = std::count(written.gridSavedAsHalf.begin(), written.gridSavedAsHalf.end(), true);
        const std::string storedAs =
            halfGrids == 0 ? "float32"
                           : (std::size_t(halfGrids) == written.gridSavedAsHalf.size() ? "float16" : "mixed") +
                                 std::string(" (") + std::to_string(halfGrids) + "/" +
                                 std::to_string(written.gridSavedAsHalf.size()) + " half)";
        zipBytes += zipSize;
        floatBytes += double(a.fileSizeBytes);
        halfBytes += halfSize;
        quantizedBytes += quantizedSize;
        worstHalf = std::max(worstHalf, worstMax);
        worstQuantized = std::max(worstQuantized, quantizedError.maxOverDc);
        if (fileName == "AreaLight.srf.vdb" || fileName == "AreaLight.oof.vdb") {
            lightFloat += double(a.fileSizeBytes);
            lightHalf += halfSize;
            lightQuantized += quantizedSize;
            lightZip += zipSize;
            lightRgb += rgbSize;
        }
        const std::string name = fs::path(a.path).filename().string();
        bake.rows.push_back({name, std::to_string(mc.raysPerSample), formatNumber(double(mc.raysTraced)),
                             formatNumber(mc.bakeSeconds), formatNumber(rate * 1e-6),
                             formatNumber(ceiling.raysPerSecond * 1e-6), formatNumber(rate / ceiling.raysPerSecond),
                             formatNumber(mc.projectionNoise)});
        size.rows.push_back({name, mb(double(a.fileSizeBytes)), mb(halfSize), mb(quantizedSize), mb(zipSize), mb(rgbSize), storedAs,
                             formatNumber(worstMax), formatNumber(worstRms), formatNumber(quantizedError.maxOverDc),
                             formatNumber(quantizedError.rmsOverDc)});
        assets.push_back({{"asset", name},
                          {"kind", srf ? "srf" : "oof"},
                          {"monte_carlo_rays_per_sample", mc.raysPerSample},
                          {"monte_carlo_rays", mc.raysTraced},
                          {"monte_carlo_bake_seconds", mc.bakeSeconds},
                          {"monte_carlo_rays_per_second", rate},
                          {"ceiling_rays_per_second", ceiling.raysPerSecond},
                          {"ceiling_rays", ceiling.rays},
                          {"fraction_of_ceiling", rate / ceiling.raysPerSecond},
                          {"monte_carlo_projection_noise", mc.projectionNoise},
                          {"float_bytes", a.fileSizeBytes},
                          {"half_bytes", halfSize},
                          {"half_max_error_over_dc", worstMax},
                          {"half_rms_error_over_dc", worstRms},
                          {"default_bytes", quantizedSize},
                          {"default_storage", storedAs},
                          {"default_half_grids", halfGrids},
                          {"default_zip_bytes", zipSize},
                          {"default_format1_bytes", rgbSize},
                          {"default_tolerance", defaults.storageTolerance},
                          {"default_max_error_over_dc", quantizedError.maxOverDc},
                          {"default_rms_error_over_dc", quantizedError.rmsOverDc}});
    }
    bake.note = "Monte Carlo bake wall time in all: " + formatNumber(bakes.monteCarloSeconds) +
                " s. Ceiling: the same sample points and cone-stratified directions (every k-th sample, ~4 M rays "
                "per asset, twice; the best of three such runs), each sample's rays built in cache just before they are traced, as in the bake, "
                "and only the tracing timed: rtcOccluded16 (OOF) / rtcIntersect16 (SRF) in a bare loop on the same "
                "threads (baker/src/scene/embree_ceiling.h). The bake's rate includes everything else it does (ray generation, "
                "SH projection, for the SRF also its MIS surface-point rays).";
    size.rows.push_back({"SRF + OOF (one light: AreaLight)", mb(lightFloat), mb(lightHalf), mb(lightQuantized), mb(lightZip), mb(lightRgb), "",
                         "", "", "", ""});
    size.rows.push_back({"all assets", mb(floatBytes), mb(halfBytes), mb(quantizedBytes), mb(zipBytes), mb(rgbBytes), "",
                         formatNumber(worstHalf), "", formatNumber(worstQuantized), ""});
    out.tables = estimators;
    out.tables.push_back(bake);
    out.tables.push_back(size);
    out.json = estimatorJson;
    out.json.update(json{{"assets", assets},
                {"float_bytes", floatBytes},
                {"half_bytes", halfBytes},
                {"half_worst_max_error_over_dc", worstHalf},
                {"default_bytes", quantizedBytes},
                {"default_zip_bytes", zipBytes},
                {"default_format1_bytes", rgbBytes},
                {"default_worst_max_error_over_dc", worstQuantized},
                {"light_srf_plus_oof_float_bytes", lightFloat},
                {"light_srf_plus_oof_half_bytes", lightHalf},
                {"light_srf_plus_oof_default_bytes", lightQuantized},
                {"light_srf_plus_oof_default_zip_bytes", lightZip},
                {"light_srf_plus_oof_default_format1_bytes", lightRgb}});
    return out;
}

Section paperRender(const RunConfig& config) {
    Section out;
    const scene::Scene scene = scene::loadScene(config.scenePath);
    const view::FieldSet fields = loadFields(scene, config.outputDir + "/fields");
    const view::RenderSettings settings = paperSettings(config.threads);

    // Fields method: frame time and its stages, the default (light proxies)
    // and the paper's plain SH product in the same run.
    const FrameTiming timing = fieldsFrameTiming(scene, fields, settings, config.quick ? 2 : 15);
    const double frame = timing.seconds;
    view::RenderSettings plainSettings = settings;
    plainSettings.inScatter = InScatterMethod::PlainSh;
    const FrameTiming plainTiming = fieldsFrameTiming(scene, fields, plainSettings, config.quick ? 2 : 15);
    view::RenderSettings noClipSettings = settings;
    noClipSettings.useOccluderProxies = false;
    const FrameTiming noClipTiming = fieldsFrameTiming(scene, fields, noClipSettings, config.quick ? 2 : 15);

    // Lattice points per second on one core: every plane of every lattice ray
    // between the light's support bounds (no surface culling), both methods.
    auto latticePointsPerSecond = [&](InScatterMethod method) {
        const view::PinholeCamera camera(view::selectCamera(scene, ""), 512, 512);
        double zNear = 1e300, zFar = 0;
        for (const FieldEvaluator::Support& s : fields.evaluator().lightSupports()) {
            const double zc = dot(s.centre - camera.origin(), camera.forward());
            zNear = std::min(zNear, std::max(zc - s.radius, camera.znear()));
            zFar = std::max(zFar, zc + s.radius);
        }
        zFar = std::min(zFar, zNear + 10.0); // the example's surfaces end within 10 m
        FieldEvaluator::Scratch scratch(fields.evaluator());
        std::vector<Vec3> points(32), values(32);
        std::vector<int> viewOf(32, 0);
        float rho[64];
        const double dz = (zFar - zNear) / 32;
        std::int64_t count = 0;
        const double t0 = nowSeconds();
        for (int rep = 0; rep < (config.quick ? 1 : 3); ++rep)
            for (int b = 0; b < 128; ++b)
                for (int a = 0; a < 128; ++a) {
                    const Vec3 d = camera.direction((a + 0.5) * 4, (b + 0.5) * 4);
                    fields.evaluator().phaseCoefficients(d, 0.3, rho);
                    for (int p = 0; p < 32; ++p)
                        points[std::size_t(p)] = camera.origin() + d * ((zNear + (p + 0.5) * dz) / dot(d, camera.forward()));
                    // One view per ray, as the renderer batches a lattice row.
                    const PointViews views{&d, rho, viewOf.data()};
                    fields.evaluator().inScatteringMany(points.data(), 32, views, 1.0, 0.3, method, scratch,
                                                        values.data());
                    count += 32;
                }
        return double(count) / (nowSeconds() - t0);
    };
    const double pointsPerSecond = latticePointsPerSecond(InScatterMethod::Proxy);
    const double plainPointsPerSecond = latticePointsPerSecond(InScatterMethod::PlainSh);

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
    view::RenderSettings smallPlain = small;
    smallPlain.inScatter = InScatterMethod::PlainSh;
    const double plainError = airlightError(view::renderFields(scene, fields, smallPlain), truth);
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
    // The fastest of three (in the reference's favour): its time is one short
    // render, which a busy neighbour on a shared machine easily slows.
    double perSpp512 = 1e300;
    for (int attempt = 0; attempt < 3; ++attempt) {
        t0 = nowSeconds();
        view::renderReference(scene, ref);
        perSpp512 = std::min(perSpp512, (nowSeconds() - t0) / 4);
    }
    const double referenceSeconds = perSpp512 * sppEqual;
    // Side by side on equal terms: the fastest fields frame against the
    // fastest reference render (the frame rate above is the median frame).
    const double speedup = referenceSeconds / timing.fastest;

    Table render{"Render (512 × 512, 32 planes, 128 × 128 lattice, " + std::to_string(config.threads) + " threads)",
                 {"method", "seconds/frame", "frames/s", "airlight rel. RMSE vs high-spp reference", "speed-up"},
                 {},
                 ""};
    render.rows.push_back({"fields (light proxies, the default)", formatNumber(frame), formatNumber(1 / frame),
                           formatNumber(fieldsError), "1"});
    render.rows.push_back({"fields without occluder proxies (--no-occluder-proxies)", formatNumber(noClipTiming.seconds),
                           formatNumber(1 / noClipTiming.seconds), "", ""});
    render.rows.push_back({"fields-sh (the paper's plain SH product)", formatNumber(plainTiming.seconds),
                           formatNumber(1 / plainTiming.seconds), formatNumber(plainError), ""});
    render.rows.push_back({"reference @ " + formatNumber(sppEqual) + (bounded ? "+" : "") + " spp (equal error)",
                           formatNumber(referenceSeconds), formatNumber(1 / referenceSeconds), formatNumber(fieldsError),
                           formatNumber(speedup)});
    render.note = "Frame time of the default over fields-sh, same run: " + formatNumber(frame / plainTiming.seconds) +
                  "; over the default without occluder proxies: " + formatNumber(frame / noClipTiming.seconds) +
                  " (medians). Fields stages of one frame (median): " + timing.describe() + ". Lattice points per second on one core (1 light, 2 occluders, L = 4, g = 0.3): " +
                  formatNumber(pointsPerSecond * 1e-6) + " M with light proxies, " +
                  formatNumber(plainPointsPerSecond * 1e-6) + " M with the plain SH product (fields-sh frame stages: " +
                  plainTiming.describe() + "). Error measured at 128 × 128 against the reference at " +
                  std::to_string(truthSpp) + " spp; reference MC error fitted as c/√spp at 4, 16, 64 spp; reference " +
                  "time at 512 × 512 = (measured seconds per spp at 4 spp, fastest of 3) × spp; speed-up = that time / the fastest of the " +
                  std::to_string(config.quick ? 2 : 15) + " fields frames (" + formatNumber(timing.fastest) + " s; seconds/frame is their median)" +
                  (bounded ? "; the fields error is below the high-spp reference's own noise: the spp is a lower bound." : ".");
    out.tables = {render};
    out.json = {{"fields_seconds_per_frame", frame},
                {"fields_stage_seconds", timing.stagesJson()},
                {"lattice_points_per_second_one_core", pointsPerSecond},
                {"plain_sh_seconds_per_frame", plainTiming.seconds},
                {"plain_sh_fastest_seconds_per_frame", plainTiming.fastest},
                {"plain_sh_lattice_points_per_second_one_core", plainPointsPerSecond},
                {"plain_sh_airlight_relative_rmse", plainError},
                {"proxy_over_plain_frame_time", frame / plainTiming.seconds},
                {"no_occluder_proxies_seconds_per_frame", noClipTiming.seconds},
                {"fields_airlight_relative_rmse", fieldsError},
                {"truth_spp", truthSpp},
                {"reference_curve", curve},
                {"reference_spp_equal_error", sppEqual},
                {"reference_spp_is_lower_bound", bounded},
                {"reference_seconds_per_spp_512", perSpp512},
                {"reference_seconds_equal_error", referenceSeconds},
                {"fields_fastest_seconds_per_frame", timing.fastest},
                {"speedup", speedup}};
    return out;
}

Section frameOnly(const RunConfig& config, const std::string& fieldsDir) {
    Section out;
    const scene::Scene scene = scene::loadScene(config.scenePath);
    const view::FieldSet fields = loadFields(scene, fieldsDir);
    const FrameTiming timing = fieldsFrameTiming(scene, fields, paperSettings(config.threads), config.quick ? 3 : 15);
    Table t{"Fields frame (512 × 512, 32 planes, 128 × 128 lattice, " + std::to_string(config.threads) + " threads, " +
                fieldsDir + ")",
            {"seconds/frame", "frames/s"},
            {{formatNumber(timing.seconds), formatNumber(1 / timing.seconds)}},
            "Stages (median): " + timing.describe() + "."};
    out.tables = {t};
    out.json = {{"fields_seconds_per_frame", timing.seconds}, {"fields_stage_seconds", timing.stagesJson()}};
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
                const double frame = fieldsFrameTiming(scene, fields, paperSettings(threads), config.quick ? 1 : 3).seconds;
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
                const double frame = fieldsFrameTiming(scene, fields, s, config.quick ? 1 : 3).seconds;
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
