#include "haze/bake/parameters.h"

#include <cmath>

#include "haze/format/field.h"
#include "haze/format/sh.h"
#include "haze/format/text.h"

namespace haze::bake {
namespace {

using T = BakeParameterSpec::Type;
using P = BakeParameters;

const std::vector<BakeParameterSpec> kSpecs = {
    {"sigma_t", "--sigma-t", "Extinction σt in 1/m (default: the scene's extras.haze.medium.sigma_t; required with lights)",
     T::OptionalNumber, 0, 1e6, 0, nullptr, nullptr, nullptr, &P::sigmaT},
    {"n_shells", "--shells", "Number of shells", T::Integer, kMinShells, kMaxShells, 0, &P::nShells},
    {"n_theta", "--theta", "Polar samples per shell", T::Integer, 1, kMaxTheta, 0, &P::nTheta},
    {"n_phi", "--phi", "Azimuth samples per shell", T::Integer, 1, kMaxPhi, 0, &P::nPhi},
    {"sh_order", "--sh-order", "SH order L (N = L² coefficients)", T::Integer, sh::kMinOrder, sh::kMaxOrder, 0,
     &P::shOrder},
    {"rays_per_sample", "--rays", "Rays per sample (0: automatic, enough for the noise target)", T::Integer, 0,
     1 << 22, 16, &P::raysPerSample},
    {"r_min", "--r-min", "Innermost shell radius in m (default: 0.2 × bounding radius)", T::OptionalNumber, 1e-9, 1e9,
     0, nullptr, nullptr, nullptr, &P::rMin},
    {"r_max", "--r-max", "Outermost shell radius in m (default: 8 × R for OOFs, from the SRF cutoff for SRFs)",
     T::OptionalNumber, 1e-9, 1e9, 0, nullptr, nullptr, nullptr, &P::rMax},
    {"srf_cutoff", "--srf-cutoff", "SRF r_max: fraction of the peak left beyond it", T::Number, 1e-9, 0.5, 0, nullptr,
     &P::srfCutoff},
    {"noise_target", "--noise-target", "Automatic rays: RMS projection noise / RMS DC to reach", T::Number, 1e-6, 1, 0,
     nullptr, &P::noiseTarget},
    {"repair", "--no-repair", "CGAL mesh repair before baking (--no-repair: bake the meshes as they are)", T::Boolean, 0,
     1, 0, nullptr, nullptr, &P::repair},
    {"half", nullptr, "With storage_tolerance 0: plain float16 instead of lossless float32 (haze-bake --storage float16)",
     T::Boolean, 0, 1, 0, nullptr, nullptr, &P::halfStorage},
    {"storage_tolerance", "--tolerance",
     "Error-bounded quantisation: every coefficient within this fraction of its shell's mean |DC| (0: lossless or "
     "plain half)",
     T::Number, 0, 0.01, 0, nullptr, &P::storageTolerance},
    {"scalar_srf", nullptr,
     "Store the SRF of a light of one emission colour as colour × scalar field, format 2.0 (haze-bake --format)",
     T::Boolean, 0, 1, 0, nullptr, nullptr, &P::scalarSrf},
    {"proxies", nullptr,
     "Fit and store light and occluder proxies, format 1.1 / 2.1 (haze-bake --format x.1; false: x.0 files without them)",
     T::Boolean, 0, 1, 0, nullptr, nullptr, &P::proxies},
};

} // namespace

std::optional<double> BakeParameterSpec::defaultValue() const {
    static const BakeParameters defaults;
    switch (type) {
    case Type::Integer: return double(defaults.*integer);
    case Type::Number: return defaults.*number;
    case Type::Boolean: return defaults.*boolean ? 1.0 : 0.0;
    case Type::OptionalNumber: return defaults.*optional;
    }
    return std::nullopt;
}

std::string BakeParameterSpec::rangeText() const {
    const std::string range = formatLimit(minNonZero > 0 ? minNonZero : lo) + ".." + formatLimit(hi);
    return minNonZero > 0 ? formatLimit(lo) + " or " + range : range;
}

std::string BakeParameterSpec::problem(double value) const {
    const bool inRange = value >= lo && value <= hi && (minNonZero <= 0 || value == 0 || value >= minNonZero);
    if (!inRange) return "must be " + rangeText() + " (got " + formatLimit(value) + ")";
    if (type == Type::Integer && value != std::floor(value)) return "must be an integer (got " + formatLimit(value) + ")";
    return {};
}

const std::vector<BakeParameterSpec>& bakeParameterSpecs() { return kSpecs; }

const BakeParameterSpec* findBakeParameter(const std::string& key) {
    for (const BakeParameterSpec& spec : kSpecs)
        if (key == spec.key) return &spec;
    return nullptr;
}

} // namespace haze::bake
