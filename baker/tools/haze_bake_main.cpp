// haze-bake: bakes a scene's lights and objects into SRF/OOF field assets.
// A thin main over haze::bake::bake().

#include <unistd.h>

#include <atomic>
#include <clocale>
#include <csignal>
#include <cstdio>
#include <algorithm>
#include <string>

#include <CLI/CLI.hpp>

#include "haze/bake/bake.h"
#include "haze/bake/job_manifest.h"
#include "haze/format/error.h"
#include "haze/format/version.h"

namespace {

constexpr int kExitOk = 0, kExitBadInput = 1, kExitUsage = 2;

std::atomic<bool> gCancel{false};
extern "C" void onSignal(int) { gCancel.store(true); }

struct Terminal {
    bool quiet = false, verbose = false, json = false;
    bool progressBar = isatty(STDERR_FILENO) != 0;
    bool barShown = false;

    void clearBar() {
        if (barShown) std::fputs("\r\033[K", stderr);
        barShown = false;
    }
    void log(haze::bake::LogLevel level, const std::string& message) {
        if (quiet && level != haze::bake::LogLevel::Warning) return;
        if (level == haze::bake::LogLevel::Detail && !verbose) return;
        clearBar();
        std::fprintf(stderr, "%s%s\n", level == haze::bake::LogLevel::Warning ? "haze-bake: warning: " : "",
                     message.c_str());
    }
    void progress(const haze::bake::Progress& p) {
        if (quiet || !progressBar) return;
        constexpr int kWidth = 30;
        const int filled = static_cast<int>(p.overallFraction * kWidth + 0.5);
        char bar[kWidth + 1];
        for (int i = 0; i < kWidth; ++i) bar[i] = i < filled ? '#' : '.';
        bar[kWidth] = 0;
        const double eta = p.overallFraction > 1e-3 ? p.elapsedSeconds * (1 / p.overallFraction - 1) : 0;
        std::fprintf(stderr, "\r\033[K[%s] %3.0f%%  asset %d/%d %s.%s %3.0f%%  %.0fs elapsed, ETA %.0fs", bar,
                     p.overallFraction * 100, std::min(p.assetsDone + 1, p.assetCount), p.assetCount, p.objectName.c_str(),
                     std::string(haze::toString(p.kind)).c_str(), p.assetFraction * 100, p.elapsedSeconds, eta);
        std::fflush(stderr);
        barShown = true;
    }
};

} // namespace

bool parseShard(const std::string& text, haze::bake::RunOptions& options) {
    int index = -1, count = -1;
    char tail = 0;
    if (std::sscanf(text.c_str(), "%d/%d%c", &index, &count, &tail) != 2) return false;
    if (count < 1 || index < 0 || index >= count) return false;
    options.shardIndex = index;
    options.shardCount = count;
    return true;
}

int main(int argc, char** argv) {
    std::setlocale(LC_ALL, "C");
    namespace bake = haze::bake;
    bake::BakeParameters parameters;
    bake::RunOptions run;
    std::string scenePath, manifestPath, outputDirectory, shard;
    double sigmaT = -1, rMin = -1, rMax = -1;
    bool noRepair = false;
    Terminal terminal;

    CLI::App app{"haze-bake: bakes scenes into field assets, one Source Radiance Field (SRF) per light and one "
                 "Object Occlusion Field (OOF) per object: <DIR>/<name>.srf.vdb, <name>.oof.vdb, then "
                 "<DIR>/manifest.json. Unchanged assets (same cache key) are skipped.",
                 "haze-bake"};
    app.set_version_flag("--version",
                         std::string("haze-bake ") + haze::kHazeVersion + "\nwrites haze-field " +
                             std::to_string(haze::kFieldFormatMajor) + "." +
                             std::to_string(haze::kFieldFormatMinor));
    auto* sceneOption = app.add_option("scene", scenePath, "Scene: .gltf, .glb, .obj, .ply, .off or .stl");
    auto* manifestOption = app.add_option("--manifest", manifestPath,
                                          "Job manifest (schemas/bake-jobs.schema.json); job J's assets go to DIR/J/");
    sceneOption->excludes(manifestOption);
    app.add_option("-o,--output", outputDirectory, "Output folder (created if missing)")->required();
    app.add_option("--sigma-t", sigmaT,
                   "Extinction σt in 1/m (default: the scene's extras.haze.medium.sigma_t; required with lights)");
    app.add_option("--shells", parameters.nShells, "Number of shells")->default_val(32)->check(CLI::Range(2, 1024));
    app.add_option("--theta", parameters.nTheta, "Polar samples per shell")->default_val(32)->check(CLI::Range(1, 1024));
    app.add_option("--phi", parameters.nPhi, "Azimuth samples per shell")->default_val(32)->check(CLI::Range(1, 2048));
    app.add_option("--sh-order", parameters.shOrder, "SH order L (N = L² coefficients)")
        ->default_val(4)
        ->check(CLI::Range(2, 8));
    app.add_option("--rays", parameters.raysPerSample,
                   "Rays per sample (0: automatic, enough for --noise-target; else 16..4194304)")
        ->default_val(0)
        ->check(CLI::Range(0, 1 << 22));
    app.add_option("--noise-target", parameters.noiseTarget,
                   "Automatic settings: estimated RMS projection error / RMS DC term to reach in every shell")
        ->default_val(1e-3)
        ->check(CLI::Range(1e-6, 1.0));
    std::string estimator = "auto";
    app.add_option("--estimator", estimator,
                   "auto: with --rays 0, the estimator whose pilot meets --noise-target at the least work (with "
                   "--rays N: monte-carlo); quadrature: SRFs face by face over their spherical triangles, OOFs by "
                   "silhouette cells (rays only where the silhouette is; needs --rays 0); monte-carlo: randomised "
                   "quasi-Monte Carlo over the bounding cone")
        ->default_val("auto")
        ->check(CLI::IsMember({"auto", "quadrature", "monte-carlo"}));
    app.add_option("--r-min", rMin, "Innermost shell radius in m (default: 0.2 × bounding radius)");
    app.add_option("--r-max", rMax, "Outermost shell radius in m (default: 8 × R for OOFs, from --srf-cutoff for SRFs)");
    app.add_option("--srf-cutoff", parameters.srfCutoff, "SRF r_max: fraction of the peak left beyond it")
        ->default_val(1e-3)
        ->check(CLI::Range(1e-9, 0.5));
    std::string storage = "quantized";
    app.add_option("--storage", storage,
                   "Coefficient storage: quantized (error ≤ --tolerance × each shell's mean |DC|, half rounding "
                   "included; per coefficient grid float16 where that holds, else float32; Blosc), float16 (plain half: |error| ≤ "
                   "2^-11·|x|) or float32 (lossless)")
        ->default_val("quantized")
        ->check(CLI::IsMember({"quantized", "float16", "float32"}));
    app.add_option("--tolerance", parameters.storageTolerance,
                   "--storage quantized: largest error relative to the shell's mean |DC|")
        ->default_val(1e-3)
        ->check(CLI::Range(1e-6, 1e-2));
    bool half = false;
    app.add_flag("--half", half, "Same as --storage float16");
    std::string format = "2.0";
    app.add_option("--format", format,
                   "Asset format: 2.0 stores the SRF of a light of one emission colour as colour x scalar field (a "
                   "third of the size); 1.0 writes RGB SRFs that 1.x readers can read. OOFs are 1.0 files either way")
        ->default_val("2.0")
        ->check(CLI::IsMember({"1.0", "2.0"}));
    app.add_option("--only", parameters.only, "Bake only these objects (names as in the manifest)");
    app.add_flag("--no-repair", noRepair, "Bake the meshes as they are (no CGAL repair)");
    app.add_option("--threads", run.threads, "Worker threads in all (0: all cores)")->default_val(0)->check(CLI::Range(0, 1024));
    app.add_option("--jobs", run.jobs, "Assets baked concurrently (threads are shared among them)")
        ->default_val(1)
        ->check(CLI::Range(1, 256));
    app.add_option("--shard", shard, "Bake only shard I of N (0 <= I < N), balanced by estimated cost");
    app.add_flag("--force", run.force, "Rebake assets whose cache key is unchanged");
    double maxMemoryGiB = 0;
    app.add_option("--max-memory", maxMemoryGiB,
                   "Memory budget in GiB; assets that would need more are refused (0: half the physical memory)")
        ->default_val(0)
        ->check(CLI::Range(0.0, 1e6));
    app.add_flag("-v,--verbose", terminal.verbose, "More detail");
    app.add_flag("-q,--quiet", terminal.quiet, "Errors and warnings only");
    app.add_flag("--json", terminal.json, "Print one JSON event per line on stdout (job started/failed, asset written/skipped/failed)");
    app.footer("With --manifest, the bake parameter flags are ignored: the manifest's defaults and per-job\n"
               "overrides apply. Shard manifests are named manifest.shard-I-of-N.json.\n\n"
               "Exit codes: 0 success, 1 bad input or some job failed, 2 usage error.\n\n"
               "Examples:\n"
               "  haze-bake examples/table/scene.gltf -o out/table\n"
               "  haze-bake lamp.glb -o out --sigma-t 0.1 --shells 16 --theta 16 --phi 32 --storage float32\n"
               "  haze-bake scene.gltf -o out --only AreaLight Table --json\n"
               "  haze-bake --manifest examples/batch/jobs.json -o out/batch --jobs 2\n"
               "  haze-bake --manifest jobs.json -o out --shard 3/8      # one task of an array of 8");
    try {
        app.parse(argc, argv);
        if (scenePath.empty() && manifestPath.empty()) throw CLI::RequiredError("scene or --manifest");
        if (estimator == "quadrature" && parameters.raysPerSample != 0)
            throw CLI::ValidationError("--rays", "must be 0 with --estimator quadrature (its settings follow --noise-target)");
        if (!shard.empty() && !parseShard(shard, run))
            throw CLI::ValidationError("--shard", "must be I/N with 0 <= I < N (got " + shard + ")");
    } catch (const CLI::ParseError& e) {
        const int code = app.exit(e);
        return code == 0 ? kExitOk : kExitUsage;
    }
    run.maxMemoryBytes = std::uint64_t(maxMemoryGiB * 1073741824.0);
    if (half) storage = "float16";
    if (storage != "quantized") parameters.storageTolerance = 0;
    parameters.halfStorage = storage == "float16";
    parameters.scalarSrf = format == "2.0";
    if (sigmaT >= 0) parameters.sigmaT = sigmaT;
    if (rMin > 0) parameters.rMin = rMin;
    if (rMax > 0) parameters.rMax = rMax;
    parameters.repair = !noRepair;
    haze::bake::parseEstimator(estimator, parameters.estimator);

    std::signal(SIGINT, onSignal);
    std::signal(SIGTERM, onSignal);
    bake::BakeCallbacks callbacks;
    callbacks.cancel = &gCancel;
    callbacks.log = [&](bake::LogLevel level, const std::string& message) { terminal.log(level, message); };
    callbacks.progress = [&](const bake::Progress& p) { terminal.progress(p); };
    callbacks.event = [&](const bake::BakeEvent& event) {
        if (terminal.json) {
            terminal.clearBar();
            std::printf("%s\n", bake::eventJson(event).c_str());
            std::fflush(stdout);
        }
        if (event.type == bake::BakeEvent::Type::JobFailed)
            terminal.log(bake::LogLevel::Warning, "job " + event.jobName + " failed: " + event.error);
        if (event.type == bake::BakeEvent::Type::AssetFailed && event.asset)
            terminal.log(bake::LogLevel::Warning, event.asset->path + ": not written: " + event.asset->error);
    };
    try {
        bake::BakeReport report;
        if (!manifestPath.empty()) {
            const std::vector<bake::BakeJob> jobs = bake::loadJobManifest(manifestPath, outputDirectory);
            const std::string name = run.shardCount > 1 ? "manifest.shard-" + std::to_string(run.shardIndex) + "-of-" +
                                                              std::to_string(run.shardCount) + ".json"
                                                        : "manifest.json";
            report = bake::bakeBatch(jobs, outputDirectory + "/" + name, run, callbacks);
        } else {
            haze::scene::LoadOptions load;
            load.warnUser = &terminal;
            load.warn = [](void* user, const std::string& message) {
                static_cast<Terminal*>(user)->log(bake::LogLevel::Warning, message);
            };
            const haze::scene::Scene scene = haze::scene::loadScene(scenePath, load);
            report = bake::bake(scene, parameters, outputDirectory, run, callbacks);
        }
        terminal.clearBar();
        if (!terminal.quiet)
            std::fprintf(stderr, "haze-bake: %d written, %d skipped (unchanged), %d failed in %.1f s; manifest %s\n",
                         report.written, report.skipped, report.failed, report.totalSeconds,
                         report.manifestPath.c_str());
        if (!report.allSucceeded()) {
            for (const bake::JobResult& job : report.jobs)
                if (!job.error.empty()) std::fprintf(stderr, "haze-bake: job %s: %s\n", job.name.c_str(), job.error.c_str());
            return kExitBadInput;
        }
        return kExitOk;
    } catch (const haze::Error& e) {
        terminal.clearBar();
        std::fprintf(stderr, "haze-bake: %s\n", e.what());
        return kExitBadInput;
    } catch (const std::exception& e) {
        terminal.clearBar();
        std::fprintf(stderr, "haze-bake: internal error: %s\n", e.what());
        return kExitBadInput;
    }
}
