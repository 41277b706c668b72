// `haze-view render`: the command line (CLI11, the option set shared with qa:
// render_cli.h), the progress bar, and the calls into render().

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "haze/format/error.h"
#include "haze/format/isa.h"
#include "haze/format/parallel.h"
#include "haze/view/image.h"
#include "haze/view/render.h"
#include "render_cli.h"

namespace haze::view {

namespace {

// A progress bar on stderr: stage, bar, elapsed, ETA (pbrt's ProgressReporter).
class ProgressBar {
public:
    explicit ProgressBar(bool enabled) : mEnabled(enabled) {}
    ~ProgressBar() { finish(); }
    void update(const std::string& stage, double fraction) {
        if (!mEnabled) return;
        const auto now = std::chrono::steady_clock::now();
        if (stage != mStage) {
            finish();
            mStage = stage;
            mStart = now;
        }
        const double elapsed = std::chrono::duration<double>(now - mStart).count();
        const int width = 30, filled = int(fraction * width + 0.5);
        std::string bar(std::size_t(filled), '#');
        bar.resize(width, '.');
        char eta[32] = "?";
        if (fraction > 0.01) std::snprintf(eta, sizeof eta, "%.1fs", elapsed * (1 - fraction) / fraction);
        std::fprintf(stderr, "\r%-14s [%s] %3d%%  %.1fs  ETA %s   ", stage.c_str(), bar.c_str(),
                     int(fraction * 100 + 0.5), elapsed, eta);
        std::fflush(stderr);
        mOpen = true;
    }
    void finish() {
        if (mOpen) std::fprintf(stderr, "\n");
        mOpen = false;
    }

private:
    bool mEnabled;
    bool mOpen = false;
    std::string mStage;
    std::chrono::steady_clock::time_point mStart;
};

struct RenderOptions {
    std::string scenePath, fieldsDir, output, png;
    RenderSettings settings;
    double exposure = 0;
    bool half = false, quiet = false, verbose = false;
};

} // namespace

int runRender(int argc, char** argv) {
    RenderOptions options;
    CLI::App app("Renders fog light shafts of SCENE (.gltf/.glb/...) from its baked fields (the paper's sample "
                 "planes) or with the Monte Carlo reference. Flags override the scene's extras.haze.medium.",
                 "haze-view render");
    app.add_option("SCENE", options.scenePath, "scene (.gltf, .glb, ...)")->required();
    app.add_option("-o,--output", options.output, "multi-layer EXR: airlight, surface, combined (RGB) and depth")
        ->required();
    std::string method = "fields";
    cli::addChoice(app, "-m,--method", method, {"fields", "fields-sh", "reference"},
                   "fields (sample planes; each light's phase lobe exact over its proxy, its shadows from the "
                   "fields), fields-sh (the paper's plain SH triple product for every light) or reference (Monte "
                   "Carlo)");
    detail::addRenderOptions(app, options.settings, options.fieldsDir, false);
    bool noOccluderProxies = false;
    app.add_flag(
        "--no-occluder-proxies", noOccluderProxies,
        "--method fields: ignore the objects' occluder proxies (every shadow from the fields' SH ratio, "
        "surfaces by the SH irradiance), for comparison with the default exact clipping of polygon lights");
    app.add_option("--png", options.png, "also write a tone-mapped sRGB preview of the combined layer");
    app.add_option("-e,--exposure", options.exposure, "preview exposure in stops")->capture_default_str();
    app.add_flag("--half", options.half, "write half-float EXR channels (default: float)");
    app.add_flag("-q,--quiet", options.quiet, "errors only (no warnings, no progress)");
    app.add_flag("-v,--verbose", options.verbose, "print the settings (threads included) and timings");
    app.footer("Examples:\n"
               "  haze-view render scene.gltf --fields baked/ -o shafts.exr --png shafts.png\n"
               "  haze-view render scene.gltf --method reference --spp 1024 -o truth.exr\n"
               "  haze-view render scene.gltf -f baked/ --planes 128 --lattice 256x256 --g 0.6 -o out.exr\n"
               "Exit codes: 0 success, 1 failure (bad scene, missing/stale/mismatched asset, I/O), 2 usage error "
               "(a bad flag value among them).");
    if (int code = 0; !cli::parse(app, argc, argv, code)) return code; // --help, --version or a usage error
    options.settings.method = method == "reference" ? RenderMethod::Reference : RenderMethod::Fields;
    options.settings.inScatter = method == "fields-sh" ? InScatterMethod::PlainSh : InScatterMethod::Proxy;
    if (noOccluderProxies && method != "fields") {
        std::fprintf(stderr, "error: --no-occluder-proxies applies to --method fields only (not %s)\n",
                     method.c_str());
        return 2;
    }
    options.settings.useOccluderProxies = !noOccluderProxies;

    const bool quiet = options.quiet;
    try {
        scene::LoadOptions loadOptions;
        loadOptions.warnUser = &options;
        loadOptions.warn = [](void* user, const std::string& message) {
            if (!static_cast<RenderOptions*>(user)->quiet) std::fprintf(stderr, "warning: %s\n", message.c_str());
        };
        const scene::Scene scene = scene::loadScene(options.scenePath, loadOptions);

        ProgressBar bar(!quiet && ::isatty(STDERR_FILENO));
        RenderCallbacks callbacks;
        callbacks.progress = [&](const std::string& stage, double f) { bar.update(stage, f); };
        callbacks.log = [&](const std::string& message) {
            if (quiet) return;
            bar.finish();
            std::fprintf(stderr, "warning: %s\n", message.c_str());
        };
        if (options.verbose) {
            const Medium m = resolveMedium(scene, options.settings);
            std::fprintf(stderr,
                         "render: %s, method %s, %dx%d, sigma_t %g, sigma_s %g, g %g, threads: %d, kernels: %s\n",
                         options.scenePath.c_str(),
                         method.c_str(),
                         options.settings.width, options.settings.height, m.sigmaT, m.sigmaS, m.g,
                         resolveThreadCount(options.settings.threads),
                         std::string(toString(activeIsaLevel())).c_str());
        }
        const auto start = std::chrono::steady_clock::now();
        const Image image = render(scene, options.fieldsDir, options.settings, callbacks);
        bar.finish();
        writeExr(image, options.output, options.half);
        if (!options.png.empty())
            writePng(*image.find("combined"), image.width, image.height, options.exposure, options.png);
        if (options.verbose)
            std::fprintf(stderr, "render: wrote %s in %.2f s\n", options.output.c_str(),
                         std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    } catch (const std::exception& e) {
        std::fprintf(stderr, "haze-view render: error: %s\n", e.what());
        return 1;
    }
    return 0;
}

} // namespace haze::view
