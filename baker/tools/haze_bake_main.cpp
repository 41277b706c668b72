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

#include "haze_cli.h"

#include "haze/bake/bake.h"
#include "haze/bake/job_manifest.h"
#include "haze/bake/parameters.h"
#include "haze/format/error.h"
#include "haze/format/version.h"

namespace {

using haze::cli::kExitOk;
using haze::cli::kExitUsage;
constexpr int kExitBadInput = haze::cli::kExitFailure;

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

/// A CLI11 check of one table row: the manifest's wording, naming the flag.
CLI::Validator specCheck(const haze::bake::BakeParameterSpec& spec) {
    return haze::cli::numberCheck([&spec](double v) { return spec.problem(v); }, spec.rangeText());
}

/// The bake parameters' flags, from the table (haze/bake/parameters.h).
void addParameterOptions(CLI::App& app, haze::bake::BakeParameters& parameters) {
    using Type = haze::bake::BakeParameterSpec::Type;
    for (const haze::bake::BakeParameterSpec& spec : haze::bake::bakeParameterSpecs()) {
        if (!spec.flag) continue;
        const std::string help = std::string(spec.help) + " [manifest: " + spec.key + "]";
        switch (spec.type) {
        case Type::Integer:
            app.add_option(spec.flag, parameters.*(spec.integer), help)->capture_default_str()->check(specCheck(spec));
            break;
        case Type::Number:
            app.add_option(spec.flag, parameters.*(spec.number), help)->capture_default_str()->check(specCheck(spec));
            break;
        case Type::OptionalNumber:
            app.add_option_function<double>(
                   spec.flag, [&parameters, &spec](double v) { parameters.*(spec.optional) = v; }, help)
                ->check(specCheck(spec));
            break;
        case Type::Boolean: {
            const bool set = !(parameters.*(spec.boolean));
            app.add_flag_callback(spec.flag, [&parameters, &spec, set] { parameters.*(spec.boolean) = set; }, help);
            break;
        }
        case Type::Choice:
            app.add_option_function<std::string>(
                   spec.flag, [&parameters, &spec](const std::string& v) { spec.assignChoice(parameters, v); }, help)
                ->default_str(spec.defaultChoice())
                ->check(CLI::IsMember(spec.choices));
            break;
        }
    }
}

/// The terminal's side of a bake: log lines, the progress bar, --json events.
haze::bake::BakeCallbacks terminalCallbacks(Terminal& terminal) {
    namespace bake = haze::bake;
    bake::BakeCallbacks callbacks;
    callbacks.cancel = &gCancel;
    callbacks.log = [&terminal](bake::LogLevel level, const std::string& message) { terminal.log(level, message); };
    callbacks.progress = [&terminal](const bake::Progress& p) { terminal.progress(p); };
    callbacks.event = [&terminal](const bake::BakeEvent& event) {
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
    return callbacks;
}

/// Bakes the scene or the manifest; the exit code.
int runBake(const std::string& scenePath, const std::string& manifestPath, const std::string& outputDirectory,
            const haze::bake::BakeParameters& parameters, const haze::bake::RunOptions& run, Terminal& terminal) {
    namespace bake = haze::bake;
    const bake::BakeCallbacks callbacks = terminalCallbacks(terminal);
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

int main(int argc, char** argv) {
    std::setlocale(LC_ALL, "C");
    namespace bake = haze::bake;
    bake::BakeParameters parameters;
    bake::RunOptions run;
    std::string scenePath, manifestPath, outputDirectory, shard;
    Terminal terminal;

    CLI::App app{"haze-bake: bakes scenes into field assets, one Source Radiance Field (SRF) per light and one "
                 "Object Occlusion Field (OOF) per object: <DIR>/<name>.srf.vdb, <name>.oof.vdb, then "
                 "<DIR>/manifest.json. Unchanged assets (same cache key) are skipped.",
                 "haze-bake"};
    app.set_version_flag("-V,--version", haze::versionText("haze-bake"));
    auto* sceneOption = app.add_option("scene", scenePath, "Scene: .gltf, .glb, .obj, .ply, .off or .stl");
    auto* manifestOption = app.add_option("--manifest", manifestPath,
                                          "Job manifest (schemas/bake-jobs.schema.json); job J's assets go to DIR/J/");
    sceneOption->excludes(manifestOption);
    app.add_option("-o,--output", outputDirectory, "Output folder (created if missing)")->required();
    addParameterOptions(app, parameters);
    std::string storage = "quantized";
    haze::cli::addChoice(app, "--storage", storage, {"quantized", "float16", "float32"},
                         "Coefficient storage: quantized (error ≤ --tolerance × each shell's mean |DC|, half rounding "
                         "included; per coefficient grid float16 where that holds, else float32; Blosc), float16 (plain "
                         "half: |error| ≤ 2^-11·|x|) or float32 (lossless) [manifest: storage_tolerance, half]");
    bool half = false;
    app.add_flag("--half", half, "Same as --storage float16");
    std::string format = "2.1";
    haze::cli::addChoice(app, "--format", format, {"1.0", "1.1", "2.0", "2.1"},
                         "Asset format: 2.x stores the SRF of a light of one emission colour as colour x scalar field "
                         "(a third of the size), 1.x as RGB grids that 1.x readers can read; x.1 adds light and "
                         "occluder proxies (the renderer's accurate default method needs them), x.0 leaves them out. "
                         "OOFs are 1.x files either way [manifest: scalar_srf, proxies]");
    app.add_option("--only", parameters.only, "Bake only these objects (names as in the manifest)");
    app.add_option("-j,--threads", run.threads, "Worker threads in all (0: the CPUs this process may use)")
        ->capture_default_str()
        ->check(CLI::Range(0, 1024));
    app.add_option("--jobs", run.jobs, "Assets baked concurrently (threads are shared among them)")
        ->capture_default_str()
        ->check(CLI::Range(1, 256));
    app.add_option("--shard", shard, "Bake only shard I of N (0 <= I < N), balanced by estimated cost");
    app.add_flag("--force", run.force, "Rebake assets whose cache key is unchanged");
    double maxMemoryGiB = 0;
    app.add_option("--max-memory", maxMemoryGiB,
                   "Memory budget in GiB; assets that would need more are refused (0: half the memory this process "
                   "may use, physical memory capped by the cgroup limit)")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 1e6));
    app.add_flag("-v,--verbose", terminal.verbose, "More detail");
    app.add_flag("-q,--quiet", terminal.quiet, "Errors and warnings only");
    app.add_flag("--json", terminal.json, "Print one JSON event per line on stdout (job started/failed, asset written/skipped/failed)");
    app.footer("With --manifest, the bake parameter flags are ignored: the manifest's defaults and per-job\n"
               "overrides apply (its keys are the [manifest: ...] names above). Shard manifests are named\n"
               "manifest.shard-I-of-N.json.\n\n"
               "Exit codes: 0 success, 1 bad input or some job failed, 2 usage error (a bad flag value among them).\n\n"
               "Examples:\n"
               "  haze-bake examples/table/scene.gltf -o out/table\n"
               "  haze-bake lamp.glb -o out --sigma-t 0.1 --shells 16 --theta 16 --phi 32 --storage float32\n"
               "  haze-bake scene.gltf -o out --only AreaLight Table --json\n"
               "  haze-bake --manifest examples/batch/jobs.json -o out/batch --jobs 2\n"
               "  haze-bake --manifest jobs.json -o out --shard 3/8      # one task of an array of 8");
    try {
        if (int code = 0; !haze::cli::parse(app, argc, argv, code)) return code;
        if (scenePath.empty() && manifestPath.empty()) throw CLI::RequiredError("scene or --manifest");
        if (!shard.empty() && !parseShard(shard, run))
            throw CLI::ValidationError("--shard", "must be I/N with 0 <= I < N (got " + shard + ")");
        if (const auto conflict = bake::parameterConflict(
                parameters, [](const bake::BakeParameterSpec& s) { return std::string(s.flag ? s.flag : s.key); }))
            throw CLI::ValidationError(conflict->spec->flag, conflict->problem);
    } catch (const CLI::ParseError& e) {
        const int code = app.exit(e);
        return code == 0 ? kExitOk : kExitUsage;
    }
    run.maxMemoryBytes = std::uint64_t(maxMemoryGiB * 1073741824.0);
    if (half) storage = "float16";
    if (storage != "quantized") parameters.storageTolerance = 0;
    parameters.halfStorage = storage == "float16";
    parameters.scalarSrf = format[0] == '2';
    parameters.proxies = format[2] == '1';
    if (!parameters.proxies && !terminal.quiet && manifestPath.empty())
        std::fprintf(stderr, "haze-bake: warning: --format %s writes no light or occluder proxies (they need format "
                             "%c.1); renderers will use the plain SH path for these assets\n",
                     format.c_str(), format[0]);

    std::signal(SIGINT, onSignal);
    std::signal(SIGTERM, onSignal);
    return runBake(scenePath, manifestPath, outputDirectory, parameters, run, terminal);

}
