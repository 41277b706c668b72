#include "haze/view/render_options.h"

#include <cmath>

#include "haze/format/error.h"
#include "haze/format/text.h"

namespace haze::view {
namespace {

using T = RenderOption::Type;
using S = RenderSettings;

RenderOption integer(const char* flags, const char* name, const char* help, double lo, double hi, int S::*member) {
    RenderOption o{flags, name, help, T::Integer, lo, hi};
    o.integer = member;
    return o;
}
RenderOption number(const char* flags, const char* name, const char* help, double lo, double hi,
                    std::optional<double> S::*member, bool open = false) {
    RenderOption o{flags, name, help, T::Number, lo, hi, open};
    o.number = member;
    return o;
}

const std::vector<RenderOption> kOptions = [] {
    std::vector<RenderOption> o;
    RenderOption camera{"-c,--camera", "camera", "glTF perspective camera by name or index (default: the first)", T::Text};
    camera.text = &S::camera;
    o.push_back(camera);
    o.push_back(integer("-W,--width", "width", "image width in pixels", 1, 32768, &S::width));
    o.push_back(integer("-H,--height", "height", "image height in pixels", 1, 32768, &S::height));
    o.push_back(number("--sigma-t", "sigma_t", "extinction in 1/m (default: the scene's extras.haze.medium, else 0.1)",
                       0, 1e6, &S::sigmaT));
    o.push_back(number("--sigma-s", "sigma_s",
                       "scattering in 1/m, at most sigma_t (default: the scene's, else sigma_t)", 0, 1e6, &S::sigmaS));
    o.push_back(number("-g,--g", "g", "Henyey-Greenstein asymmetry (default: the scene's, else 0)", -1, 1, &S::g, true));
    o.push_back(integer("-p,--planes", "planes", "fields: number of sample planes", 1, 65536, &S::planes));
    o.push_back(integer("--lattice-width", "lattice width",
                        "fields: lattice width per plane, capped at the image width (also --lattice WxH)", 1, 32768,
                        &S::latticeWidth));
    o.push_back(integer("--lattice-height", "lattice height",
                        "fields: lattice height per plane, capped at the image height (also --lattice WxH)", 1, 32768,
                        &S::latticeHeight));
    o.push_back(integer("--surface-spacing", "surface spacing",
                        "fields: surface irradiance every N pixels, interpolated where the surface is smooth; 1: every "
                        "pixel, 0: the lattice spacing",
                        0, 32768, &S::surfaceSpacing));
    RenderOption mismatch{"--allow-sigma-mismatch", "allow sigma mismatch",
                          "fields: warn instead of failing when a light was baked with another sigma_t", T::Flag};
    mismatch.flag = &S::allowSigmaMismatch;
    o.push_back(mismatch);
    RenderOption memory{"--max-memory", "max memory",
                        "fields: refuse assets that need more memory than this many GiB (0: half the memory this "
                        "process may use, physical memory capped by the cgroup limit)",
                        T::Gibibytes, 0, 1e6};
    memory.unsignedInteger = &S::maxMemoryBytes;
    o.push_back(memory);
    o.push_back(integer("-s,--spp", "spp", "reference: samples per pixel", 1, 1 << 24, &S::spp));
    RenderOption seed{"--seed", "seed", "reference: random seed", T::Unsigned, 0, 18446744073709551615.0};
    seed.unsignedInteger = &S::seed;
    o.push_back(seed);
    o.push_back(integer("-j,--threads", "threads",
                        "worker threads (0: the CPUs this process may use); the image does not depend on it", 0, 4096,
                        &S::threads));
    return o;
}();

} // namespace

std::string RenderOption::longName() const {
    const std::string all = flags;
    const std::size_t at = all.find("--");
    return at == std::string::npos ? all : all.substr(at + 2);
}

std::string RenderOption::rangeText() const {
    // Appended piece by piece: GCC 12's -Wrestrict misreads "(" + … here.
    std::string text = open ? "(" : "";
    text += formatLimit(lo);
    text += open ? ", " : "..";
    text += formatLimit(hi);
    if (open) text += ')';
    return text;
}

std::string RenderOption::problem(double value) const {
    const bool inside = open ? value > lo && value < hi : value >= lo && value <= hi;
    if (!inside || !std::isfinite(value)) return "must be " + rangeText() + " (got " + formatLimit(value) + ")";
    if ((type == Type::Integer || type == Type::Unsigned) && value != std::floor(value))
        return "must be an integer (got " + formatLimit(value) + ")";
    return {};
}

const std::vector<RenderOption>& renderOptions() { return kOptions; }

void checkRenderSettings(const RenderSettings& s) {
    for (const RenderOption& o : kOptions) {
        std::string problem;
        if (o.type == RenderOption::Type::Integer) problem = o.problem(s.*(o.integer));
        if (!problem.empty())
            throw Error(std::string("render: ") + o.name + " = " + std::to_string(s.*(o.integer)) + " " + problem.substr(0, problem.find(" (got")));
    }
}

} // namespace haze::view
