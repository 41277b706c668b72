// `haze-view compare A.exr B.exr`: error figures of a test image against a
// reference, per layer. Command-line layer only; the figures are compare.h.

#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "haze_cli.h"

#include "haze/format/error.h"
#include "haze/view/compare.h"
#include "haze/view/image.h"

namespace haze::view {

int runCompare(int argc, char** argv) {
    std::string pathA, pathB, maskPath, diffPath;
    std::vector<std::string> layers;
    bool json = false, half = false;
    double epsilon = kDefaultRelativeEpsilon;

    CLI::App app("Compare a test image A against a reference B, per layer: RMSE, relative RMSE "
                 "(RMSE / RMS of B), mean relative error (mean |a-b| / max(|b|, eps)), PSNR "
                 "(against B's peak) and max abs error.",
                 "haze-view compare");
    app.add_option("A", pathA, "test image (EXR)")->required();
    app.add_option("B", pathB, "reference image (EXR)")->required();
    app.add_option("--layer,-l", layers, "layer to compare (repeatable; default: every layer, which must match)");
    app.add_option("--mask", maskPath, "EXR mask: compare pixels whose first channel > 0.5 (default: all pixels)");
    app.add_option("--diff,-d", diffPath, "write |A-B| per layer to this EXR");
    app.add_flag("--half", half, "write the --diff EXR as half floats (default: float)");
    app.add_option("--epsilon", epsilon, "eps of the mean relative error, absolute, in image units")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    app.add_flag("--json", json, "print the figures as JSON (schemas/compare.schema.json)");
    app.footer("Examples:\n"
               "  haze-view compare fields.exr reference.exr\n"
               "  haze-view compare fields.exr reference.exr --layer airlight --json\n"
               "  haze-view compare a.exr b.exr --mask inside.exr --diff diff.exr\n"
               "Exit codes: 0 compared, 1 unreadable or mismatched images, 2 usage error.");
    if (int code = 0; !cli::parse(app, argc, argv, code)) return code; // --help, --version or a usage error

    try {
        const Image a = readExr(pathA);
        const Image b = readExr(pathB);
        Image mask;
        CompareOptions options;
        options.layers = layers;
        options.epsilon = epsilon;
        options.computeDiff = !diffPath.empty();
        if (!maskPath.empty()) {
            mask = readExr(maskPath);
            options.mask = &mask;
        }
        const CompareResult result = compareImages(a, b, options, pathA, pathB, maskPath);
        if (!diffPath.empty()) writeExr(result.diff, diffPath, half);

        if (json) {
            std::cout << compareReportJson(result, {pathA, pathB, maskPath}, epsilon);
        } else {
            std::printf("%s vs reference %s, %dx%d%s\n", pathA.c_str(), pathB.c_str(), result.width, result.height,
                        maskPath.empty() ? "" : (", mask " + maskPath).c_str());
            std::printf("%-12s %12s %12s %12s %10s %12s %9s\n", "layer", "RMSE", "rel. RMSE", "mean rel.", "PSNR dB",
                        "max abs", "pixels");
            for (const LayerMetrics& m : result.layers) {
                std::printf("%-12s %12s %12s %12s %10s %12s %9lld\n", m.name.empty() ? "(default)" : m.name.c_str(),
                            formatFigure(m.rmse).c_str(), formatFigure(m.relativeRmse).c_str(),
                            formatFigure(m.meanRelativeError).c_str(), formatFigure(m.psnrDb).c_str(),
                            formatFigure(m.maxAbsError).c_str(), (long long)m.pixels);
                if (m.nonFinite > 0)
                    std::fprintf(stderr, "haze-view compare: warning: layer \"%s\": %lld non-finite samples left out\n",
                                 m.name.c_str(), (long long)m.nonFinite);
            }
            if (!diffPath.empty()) std::printf("wrote %s\n", diffPath.c_str());
        }
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "haze-view compare: error: %s\n", e.what());
        return 1;
    }
}

} // namespace haze::view
