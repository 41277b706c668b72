// `haze-view qa SCENE --fields DIR -o REPORT_DIR`: render with both methods,
// compare, write the report, and exit 1 when the gate fails so that a
// pipeline can stop on it. Command-line layer only; the work is qa.h.

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>

#include <unistd.h>

#include <CLI/CLI.hpp>

#include "haze/format/error.h"
#include "haze/scene/scene.h"
#include "haze/view/qa.h"
#include "render_cli.h"

namespace haze::view {

namespace {

void printWarning(void*, const std::string& message) { std::fprintf(stderr, "haze-view qa: warning: %s\n", message.c_str()); }

} // namespace

int runQa(int argc, char** argv) {
    std::string scenePath, fieldsDir, reportDir;
    QaSettings qa;
    RenderSettings render;
    double exposureEv = 0;
    bool json = false, quiet = false;

    CLI::App app("Render SCENE with the fields method and with the reference (Monte Carlo) method using the same "
                 "settings, compare them per layer, and write REPORT_DIR/{fields,reference}.{exr,png}, diff.png, "
                 "report.json and report.html. The gate: relative RMSE (RMSE / RMS of the reference) of the gate "
                 "layer must not exceed --max-rel-error.",
                 "haze-view qa");
    app.add_option("SCENE", scenePath, "scene (.gltf, .glb, ...)")->required();
    app.add_option("--output,-o", reportDir, "report folder (created if missing)")->required();
    detail::addRenderOptions(app, render, fieldsDir, true);
    std::string method = "fields";
    cli::addChoice(app, "-m,--method", method, {"fields", "fields-sh"},
                   "the fields side: fields (each light's phase lobe over its proxy) or fields-sh (the paper's "
                   "plain SH product)");
    app.add_option("--max-rel-error", qa.maxRelativeError, "gate threshold on the relative RMSE (> 0)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    cli::addChoice(app, "--gate-layer", qa.gateLayer, {"airlight", "combined", "surface"},
                   "layer the gate reads: airlight, combined or surface");
    app.add_option("--epsilon", qa.epsilon, "eps of the mean relative error, absolute, image units")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    CLI::Option* exposure =
        app.add_option("--exposure,-e", exposureEv, "PNG exposure in stops (default: auto, reference p99 -> 0.8)");
    app.add_flag("--half", qa.halfExr, "write the EXRs as half floats (default: float)");
    app.add_flag("--json", json, "print report.json to stdout");
    app.add_flag("--quiet,-q", quiet, "errors only");
    app.footer("Examples:\n"
               "  haze-view qa scene.gltf --fields assets/ -o qa/\n"
               "  haze-view qa scene.gltf --fields assets/ -o qa/ --max-rel-error 0.05 --spp 256\n"
               "  haze-view qa scene.gltf --fields assets/ -o qa/ --gate-layer combined --json\n"
               "Exit codes: 0 gate passed, 1 gate failed or bad input (scene, assets, renders, report), 2 usage error "
               "(a bad flag value among them).");
    if (int code = 0; !cli::parse(app, argc, argv, code)) return code; // --help, --version or a usage error
    if (*exposure) qa.exposureEv = exposureEv;
    render.inScatter = method == "fields-sh" ? InScatterMethod::PlainSh : InScatterMethod::Proxy;

    try {
        scene::LoadOptions load;
        load.warn = quiet ? nullptr : printWarning;
        const scene::Scene scene = scene::loadScene(scenePath, load);
        RenderCallbacks callbacks;
        if (!quiet) {
            callbacks.log = [](const std::string& message) { printWarning(nullptr, message); };
            if (isatty(STDERR_FILENO))
                callbacks.progress = [](const std::string& stage, double fraction) {
                    std::fprintf(stderr, "\r%-24s %5.1f%%", stage.c_str(), 100.0 * fraction);
                    if (fraction >= 1) std::fputc('\n', stderr);
                };
        }
        const QaRun run = renderAndEvaluateQa(scene, fieldsDir, render, qa, callbacks);
        writeQaReport(reportDir, run.fields, run.reference, run.result, qa, run.provenance);
        if (json) {
            // Exactly the file written, automatic exposure included.
            std::ifstream report((std::filesystem::path(reportDir) / "report.json").string());
            std::cout << report.rdbuf();
        } else if (!quiet || !run.result.passed) {
            std::printf("%s: relative RMSE of \"%s\" = %s (threshold %s); report %s/report.html\n",
                        run.result.passed ? "PASS" : "FAIL", run.result.gateLayer.c_str(),
                        formatFigure(run.result.gateValue).c_str(), formatFigure(run.result.threshold).c_str(),
                        reportDir.c_str());
            for (const std::string& failure : run.result.failures) std::printf("  %s\n", failure.c_str());
        }
        return run.result.passed ? 0 : 1;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "haze-view qa: error: %s\n", e.what());
        return 1;
    }
}

} // namespace haze::view
