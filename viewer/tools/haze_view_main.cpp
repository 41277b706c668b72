// haze-view: inspect field assets, render scenes from them, compare with a
// reference. This main only dispatches to the subcommands of commands.h.
#include <clocale>
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include "haze/format/error.h"
#include "haze/format/version.h"
#include "haze/view/commands.h"
#include "haze/view/compare.h"
#include "haze/view/info.h"
#include "haze/view/qa.h"
#include "haze/view/render.h"
#include "haze/view/slice.h"

namespace {

using haze::view::Command;

constexpr Command kCommands[] = {
    {"info", "metadata, grid shapes, band energy and validation of an asset", haze::view::runInfo},
    {"slice", "one shell of an asset as a latitude-longitude image", haze::view::runSlice},
    {"render", "render a scene from its assets (or the reference)", haze::view::runRender},
    {"compare", "compare two images per layer", haze::view::runCompare},
    {"qa", "render both ways, compare, gate, write a report", haze::view::runQa},
};

void printUsage(std::FILE* out) {
    std::fprintf(out, "haze-view %s: inspect haze field assets and render from them\n\n", haze::kHazeVersion);
    std::fprintf(out, "Usage: haze-view COMMAND [OPTIONS]    (haze-view COMMAND --help for its options)\n\n");
    std::fprintf(out, "Commands:\n");
    for (const Command& c : kCommands) std::fprintf(out, "  %-9s %s\n", c.name, c.summary);
    std::fprintf(out, "\nOptions:\n"
                      "  -h, --help     print this help and exit\n"
                      "  -V, --version  print the tool version and the asset format versions\n\n"
                      "Examples:\n"
                      "  haze-view info lamp.srf.vdb\n"
                      "  haze-view info --json table.oof.vdb\n\n"
                      "Exit codes: 0 success, 1 failure (unreadable or invalid input, failed check), "
                      "2 usage error.\n");
}

} // namespace

int main(int argc, char** argv) {
    std::setlocale(LC_ALL, "C");
    if (argc < 2) {
        printUsage(stderr);
        return 2;
    }
    const std::string first = argv[1];
    if (first == "-h" || first == "--help" || first == "help") {
        printUsage(stdout);
        return 0;
    }
    if (first == "-V" || first == "--version") {
        std::printf("%s\n", haze::versionText("haze-view").c_str());
        return 0;
    }
    for (const Command& c : kCommands) {
        if (first != c.name) continue;
        try {
            return c.run(argc - 1, argv + 1);
        } catch (const haze::Error& e) {
            std::fprintf(stderr, "haze-view: %s\n", e.what());
            return 1;
        } catch (const std::exception& e) {
            std::fprintf(stderr, "haze-view: internal error: %s\n", e.what());
            return 1;
        }
    }
    std::fprintf(stderr, "haze-view: unknown command \"%s\" (run haze-view --help)\n", first.c_str());
    return 2;
}
