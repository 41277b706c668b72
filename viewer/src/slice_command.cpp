// `haze-view slice FILE --shell K -o OUT.exr|png`: one shell of a field asset
// as a latitude-longitude image. Command-line layer only; the work is slice.h.

#include <cstdio>
#include <cstdlib>
#include <string>

#include <CLI/CLI.hpp>

#include "haze_cli.h"

#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/view/slice.h"

namespace haze::view {

namespace {

/// Parses "x,y,z" (C locale) into three finite numbers.
bool parseDirection(const std::string& text, Vec3& out) {
    const char* p = text.c_str();
    for (int i = 0; i < 3; ++i) {
        char* end = nullptr;
        const double v = std::strtod(p, &end);
        if (end == p) return false;
        out[i] = v;
        p = end;
        if (i < 2) {
            if (*p != ',') return false;
            ++p;
        }
    }
    return *p == '\0';
}

} // namespace

int runSlice(int argc, char** argv) {
    std::string path, outPath, directionText;
    int shell = 0;
    double exposureEv = 0;

    CLI::App app("Write one shell of a field asset (.srf.vdb / .oof.vdb) as an nPhi x nTheta latitude-longitude "
                 "image: row j = polar angle theta_j from +Y, column k = azimuth phi_k from +Z toward +X. Without "
                 "--dir: the DC term c0*y0, the mean over all directions (layer \"dc\"); with --dir: the SH "
                 "reconstruction sum c_i y_i(dir) toward that direction (layer \"reconstruction\").",
                 "haze-view slice");
    app.add_option("FILE", path, "field asset")->required();
    app.add_option("--shell,-k", shell, "shell index, 0 .. nShells-1")->capture_default_str();
    app.add_option("--output,-o", outPath, "output image, .exr (float) or .png (sRGB preview)")->required();
    app.add_option("--dir", directionText, "x,y,z: reconstruct toward this direction (field frame; default: DC term)");
    app.add_option("--exposure,-e", exposureEv, "PNG exposure in stops (value * 2^EV)")->capture_default_str();
    app.footer("Examples:\n"
               "  haze-view slice lamp.srf.vdb --shell 0 -o lamp_dc.exr\n"
               "  haze-view slice table.oof.vdb --shell 12 --dir 0,-1,0 -o table_down.png\n"
               "Exit codes: 0 written, 1 unreadable asset, bad shell or failed write, 2 usage error.");
    if (int code = 0; !cli::parse(app, argc, argv, code)) return code; // --help, --version or a usage error

    SliceOptions options;
    options.shell = shell;
    if (!directionText.empty()) {
        Vec3 direction;
        if (!parseDirection(directionText, direction)) {
            std::fprintf(stderr, "haze-view slice: --dir \"%s\": expected three numbers x,y,z\n", directionText.c_str());
            return 2;
        }
        options.direction = direction;
    }
    try {
        const Field field = readField(path);
        const Image image = sliceShell(field, options, path);
        writeSliceImage(image, outPath, exposureEv);
        std::printf("wrote %s: shell %d of %d (r = %.6g m), %dx%d, layer \"%s\", %d channel%s\n", outPath.c_str(),
                    shell, field.layout.nShells, field.layout.shellRadius(shell), image.width, image.height,
                    image.layers.front().name.c_str(), image.layers.front().channels,
                    image.layers.front().channels == 1 ? "" : "s");
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "haze-view slice: error: %s\n", e.what());
        return 1;
    }
}

} // namespace haze::view
