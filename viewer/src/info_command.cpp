// `haze-view info FILE [--json] [--metadata-only]`. Command-line layer only;
// the report is built by info.cpp.
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "haze_cli.h"

#include "haze/view/info.h"

namespace haze::view {

int runInfo(int argc, char** argv) {
    std::string path;
    InfoOptions options;
    CLI::App app("Print a field asset's metadata, grid shapes, per-band energy (mean over samples of sum_m c^2, per "
                 "channel), coefficient ranges and file size, and validate it.",
                 "haze-view info");
    app.add_option("FILE", path, "field asset (.srf.vdb / .oof.vdb)")->required();
    app.add_flag("--json", options.json,
                 "print JSON (schemas/field-metadata.schema.json) instead of text (default: text)");
    app.add_flag("--metadata-only", options.metadataOnly,
                 "read metadata and grid descriptors only: instant, no statistics, coefficients not checked "
                 "(default: read everything)");
    app.footer("Examples:\n"
               "  haze-view info lamp.srf.vdb\n"
               "  haze-view info --json table.oof.vdb > table.json\n"
               "Exit codes: 0 valid, 1 unreadable or invalid asset, 2 usage error.");
    if (int code = 0; !cli::parse(app, argc, argv, code)) return code; // --help, --version or a usage error
    const InfoReport report = describeFieldFile(path, options);
    std::fwrite(report.output.data(), 1, report.output.size(), stdout);
    std::fflush(stdout);
    if (!report.valid) {
        std::fprintf(stderr, "haze-view info: %s: invalid: %s\n", path.c_str(), report.problem.c_str());
        return 1;
    }
    return 0;
}

} // namespace haze::view
