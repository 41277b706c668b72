// `haze-view render`: command-line parsing (one declarative option table that
// also generates --help), the progress bar, and the calls into render().

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/version.h"
#include "haze/view/image.h"
#include "haze/view/render.h"

namespace haze::view {

namespace {

struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

struct RenderOptions {
    std::string scenePath, fieldsDir, output, png;
    RenderSettings settings;
    double exposure = 0;
    bool half = false, quiet = false, verbose = false, help = false;
};

double parseDouble(const std::string& flag, const std::string& text) {
    char* end = nullptr;
    const double v = std::strtod(text.c_str(), &end);
    if (text.empty() || *end != '\0' || !std::isfinite(v))
        throw UsageError(flag + ": \"" + text + "\" is not a number");
    return v;
}
long long parseInteger(const std::string& flag, const std::string& text, long long lo, long long hi) {
    char* end = nullptr;
    const long long v = std::strtoll(text.c_str(), &end, 10);
    if (text.empty() || *end != '\0') throw UsageError(flag + ": \"" + text + "\" is not an integer");
    if (v < lo || v > hi)
        throw UsageError(flag + ": " + text + " out of range (" + std::to_string(lo) + " to " + std::to_string(hi) + ")");
    return v;
}

struct Option {
    const char* longName;  // without "--"
    char shortName;        // 0: none
    const char* argument;  // nullptr: a switch
    const char* help;      // includes default and range
    std::function<void(RenderOptions&, const std::string& flag, const std::string& value)> apply;
};

const std::vector<Option>& optionTable() {
    static const std::vector<Option> table = {
        {"fields", 'f', "DIR", "folder of <object>.srf.vdb / <object>.oof.vdb assets (required for --method fields)",
         [](RenderOptions& o, const std::string&, const std::string& v) { o.fieldsDir = v; }},
        {"output", 'o', "OUT.exr", "multi-layer EXR: airlight, surface, combined (RGB) and depth (required)",
         [](RenderOptions& o, const std::string&, const std::string& v) { o.output = v; }},
        {"method", 'm', "NAME", "fields (the paper's sample planes) or reference (Monte Carlo) (default: fields)",
         [](RenderOptions& o, const std::string& f, const std::string& v) {
             if (v == "fields") o.settings.method = RenderMethod::Fields;
             else if (v == "reference") o.settings.method = RenderMethod::Reference;
             else throw UsageError(f + ": \"" + v + "\" is not a method (fields, reference)");
         }},
        {"sigma-t", 0, "K", "extinction 1/m, >= 0 (default: the scene's extras.haze.medium, else 0.1)",
         [](RenderOptions& o, const std::string& f, const std::string& v) { o.settings.sigmaT = parseDouble(f, v); }},
        {"sigma-s", 0, "S", "scattering 1/m, 0 <= S <= sigma-t (default: the scene's, else sigma-t)",
         [](RenderOptions& o, const std::string& f, const std::string& v) { o.settings.sigmaS = parseDouble(f, v); }},
        {"g", 0, "G", "Henyey-Greenstein asymmetry, -1 < G < 1 (default: the scene's, else 0)",
         [](RenderOptions& o, const std::string& f, const std::string& v) { o.settings.g = parseDouble(f, v); }},
        {"width", 0, "W", "image width in pixels, 1 to 32768 (default: 640)",
         [](RenderOptions& o, const std::string& f, const std::string& v) {
             o.settings.width = int(parseInteger(f, v, 1, 32768));
         }},
        {"height", 0, "H", "image height in pixels, 1 to 32768 (default: 480)",
         [](RenderOptions& o, const std::string& f, const std::string& v) {
             o.settings.height = int(parseInteger(f, v, 1, 32768));
         }},
        {"camera", 'c', "NAME|INDEX", "glTF perspective camera by name or index (default: the first)",
         [](RenderOptions& o, const std::string&, const std::string& v) { o.settings.camera = v; }},
        {"planes", 'p', "P", "fields: number of sample planes, 1 to 65536 (default: 64)",
         [](RenderOptions& o, const std::string& f, const std::string& v) {
             o.settings.planes = int(parseInteger(f, v, 1, 65536));
         }},
        {"lattice", 0, "WxH", "fields: lattice points per plane, capped at the image size (default: 128x128)",
         [](RenderOptions& o, const std::string& f, const std::string& v) {
             const std::size_t x = v.find('x');
             if (x == std::string::npos) throw UsageError(f + ": \"" + v + "\" is not WxH");
             o.settings.latticeWidth = int(parseInteger(f, v.substr(0, x), 1, 32768));
             o.settings.latticeHeight = int(parseInteger(f, v.substr(x + 1), 1, 32768));
         }},
        {"surface-spacing", 0, "N",
         "fields: surface irradiance every N pixels, interpolated where the surface is smooth; 1: every pixel "
         "(default: 0, the lattice spacing)",
         [](RenderOptions& o, const std::string& f, const std::string& v) {
             o.settings.surfaceSpacing = int(parseInteger(f, v, 0, 32768));
         }},
        {"allow-sigma-mismatch", 0, nullptr, "fields: warn instead of failing when a light was baked with another sigma-t",
         [](RenderOptions& o, const std::string&, const std::string&) { o.settings.allowSigmaMismatch = true; }},
        {"max-memory", 0, "GiB", "fields: refuse assets that need more memory than this (default: half the physical memory)",
         [](RenderOptions& o, const std::string& f, const std::string& v) {
             const double gib = parseDouble(f, v);
             if (!(gib > 0)) throw UsageError(f + ": must be a positive number of GiB (got " + v + ")");
             o.settings.maxMemoryBytes = std::uint64_t(gib * 1073741824.0);
         }},
        {"spp", 's', "N", "reference: samples per pixel, 1 to 16777216 (default: 64)",
         [](RenderOptions& o, const std::string& f, const std::string& v) {
             o.settings.spp = int(parseInteger(f, v, 1, 1 << 24));
         }},
        {"seed", 0, "S", "reference: random seed, >= 0 (default: 0)",
         [](RenderOptions& o, const std::string& f, const std::string& v) {
             o.settings.seed = std::uint64_t(parseInteger(f, v, 0, std::numeric_limits<long long>::max()));
         }},
        {"png", 0, "OUT.png", "also write a tone-mapped sRGB preview of the combined layer",
         [](RenderOptions& o, const std::string&, const std::string& v) { o.png = v; }},
        {"exposure", 0, "EV", "preview exposure in stops (default: 0)",
         [](RenderOptions& o, const std::string& f, const std::string& v) { o.exposure = parseDouble(f, v); }},
        {"half", 0, nullptr, "write half-float EXR channels (default: float)",
         [](RenderOptions& o, const std::string&, const std::string&) { o.half = true; }},
        {"threads", 'j', "N", "worker threads, 0 to 4096; 0: all cores (default: 0); the image does not depend on it",
         [](RenderOptions& o, const std::string& f, const std::string& v) {
             o.settings.threads = int(parseInteger(f, v, 0, 4096));
         }},
        {"quiet", 'q', nullptr, "errors only (no warnings, no progress)",
         [](RenderOptions& o, const std::string&, const std::string&) { o.quiet = true; }},
        {"verbose", 'v', nullptr, "print the settings and timings",
         [](RenderOptions& o, const std::string&, const std::string&) { o.verbose = true; }},
        {"help", 'h', nullptr, "print this help and exit",
         [](RenderOptions& o, const std::string&, const std::string&) { o.help = true; }},
    };
    return table;
}

void printHelp(std::FILE* out) {
    std::fprintf(out,
                 "Usage: haze-view render SCENE [options] -o OUT.exr\n\n"
                 "Renders fog light shafts of SCENE (.gltf/.glb/...) from its baked fields (the paper's\n"
                 "sample planes) or with the Monte Carlo reference. Flags override the scene's\n"
                 "extras.haze.medium.\n\nOptions:\n");
    for (const Option& o : optionTable()) {
        std::string left = o.shortName ? std::string("-") + o.shortName + ", " : std::string("    ");
        left += std::string("--") + o.longName;
        if (o.argument) left += std::string(" ") + o.argument;
        std::fprintf(out, "  %-32s %s\n", left.c_str(), o.help);
    }
    std::fprintf(out,
                 "\nExamples:\n"
                 "  haze-view render scene.gltf --fields baked/ -o shafts.exr --png shafts.png\n"
                 "  haze-view render scene.gltf --method reference --spp 1024 -o truth.exr\n"
                 "  haze-view render scene.gltf -f baked/ --planes 128 --lattice 256x256 --g 0.6 -o out.exr\n"
                 "\nExit status: 0 success, 1 failure (bad scene, missing/stale/mismatched asset, I/O),\n"
                 "2 usage error.\n");
}

RenderOptions parseArguments(int argc, char** argv) {
    RenderOptions options;
    const std::vector<Option>& table = optionTable();
    for (int i = 1; i < argc; ++i) {
        std::string arg = argv[i];
        const Option* match = nullptr;
        std::string flag = arg, value;
        bool hasInlineValue = false;
        if (arg.size() > 2 && arg.compare(0, 2, "--") == 0) {
            std::string name = arg.substr(2);
            if (const std::size_t eq = name.find('='); eq != std::string::npos) {
                value = name.substr(eq + 1);
                name = name.substr(0, eq);
                flag = "--" + name;
                hasInlineValue = true;
            }
            for (const Option& o : table)
                if (name == o.longName) match = &o;
        } else if (arg.size() == 2 && arg[0] == '-' && arg[1] != '-') {
            for (const Option& o : table)
                if (o.shortName == arg[1]) match = &o;
        } else if (!arg.empty() && arg[0] != '-') {
            if (!options.scenePath.empty())
                throw UsageError("unexpected argument \"" + arg + "\" (the scene is \"" + options.scenePath + "\")");
            options.scenePath = arg;
            continue;
        }
        if (!match) throw UsageError("unknown option \"" + arg + "\" (see haze-view render --help)");
        if (match->argument) {
            if (!hasInlineValue) {
                if (i + 1 >= argc) throw UsageError(flag + ": missing value " + match->argument);
                value = argv[++i];
            }
        } else if (hasInlineValue) {
            throw UsageError(flag + " takes no value");
        }
        match->apply(options, flag, value);
    }
    return options;
}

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

} // namespace

int runRender(int argc, char** argv) {
    RenderOptions options;
    try {
        options = parseArguments(argc, argv);
        if (options.help) {
            printHelp(stdout);
            return 0;
        }
        if (options.scenePath.empty()) throw UsageError("missing SCENE (see haze-view render --help)");
        if (options.output.empty()) throw UsageError("missing -o OUT.exr (see haze-view render --help)");
    } catch (const UsageError& e) {
        std::fprintf(stderr, "haze-view render: %s\n", e.what());
        return 2;
    }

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
            std::fprintf(stderr, "render: %s, method %s, %dx%d, sigma_t %g, sigma_s %g, g %g\n",
                         options.scenePath.c_str(),
                         options.settings.method == RenderMethod::Fields ? "fields" : "reference",
                         options.settings.width, options.settings.height, m.sigmaT, m.sigmaS, m.g);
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
