#include "haze/bake/parameters.h"

#include <cmath>

#include "haze/format/field.h"
#include "haze/format/sh.h"
#include "haze/format/text.h"

namespace haze::bake {
namespace {

using T = BakeParameterSpec::Type;
using P = BakeParameters;

// The estimator's names, indexed by Estimator's values: the one list of them.
const std::vector<std::string> kEstimatorNames = {"auto", "quadrature", "monte-carlo"};

const std::vector<BakeParameterSpec> kSpecs = {
    {"sigma_t", "--sigma-t", "Extinction σt in 1/m (default: the scene's extras.haze.medium.sigma_t; required with lights)",
     T::OptionalNumber, 0, 1e6, 0, nullptr, nullptr, nullptr, &P::sigmaT},
    {"n_shells", "--shells", "Number of shells", T::Integer, kMinShells, kMaxShells, 0, &P::nShells},
    {"n_theta", "--theta", "Polar samples per shell", T::Integer, 1, kMaxTheta, 0, &P::nTheta},
    {"n_phi", "--phi", "Azimuth samples per shell", T::Integer, 1, kMaxPhi, 0, &P::nPhi},
    {"sh_order", "--sh-order", "SH order L (N = L² coefficients)", T::Integer, sh::kMinOrder, sh::kMaxOrder, 0,
     &P::shOrder},
    {"rays_per_sample", "--rays", "Monte Carlo rays per sample (0: automatic, enough for the noise target)",
     T::Integer, 0, 1 << 22, 16, &P::raysPerSample},
    {"r_min", "--r-min", "Innermost shell radius in m (default: 0.2 × bounding radius; 1.02 × for a closed object that fills its bounding sphere)", T::OptionalNumber, 1e-9, 1e9,
     0, nullptr, nullptr, nullptr, &P::rMin},
    {"r_max", "--r-max", "Outermost shell radius in m (default: 8 × R for OOFs, from the SRF cutoff for SRFs)",
     T::OptionalNumber, 1e-9, 1e9, 0, nullptr, nullptr, nullptr, &P::rMax},
    {"srf_cutoff", "--srf-cutoff", "SRF r_max: fraction of the peak left beyond it", T::Number, 1e-9, 0.5, 0, nullptr,
     &P::srfCutoff},
    {"noise_target", "--noise-target",
     "Automatic settings: estimated RMS projection error / RMS DC term to reach in every shell", T::Number, 1e-6, 1, 0,
     nullptr, &P::noiseTarget},
    {"estimator", "--estimator",
     "auto: with rays_per_sample 0, the estimator whose pilot meets the noise target at the least work (with "
     "rays_per_sample N: monte-carlo); quadrature: SRFs face by face over their spherical triangles, OOFs by "
     "silhouette cells (rays only where the silhouette is; rays_per_sample must be 0); monte-carlo: randomised "
     "quasi-Monte Carlo over the bounding cone",
     T::Choice, 0, 0, 0, nullptr, nullptr, nullptr, nullptr, kEstimatorNames,
     [](const P& p) { return int(p.estimator); }, [](P& p, int v) { p.estimator = Estimator(v); }},
    {"seed", "--seed",
     "Randomisation of the Monte Carlo rays and the silhouette cells' random leaves, pilots included (another seed: "
     "an independent estimate; 0 as earlier bakes)",
     T::Integer, 0, 2147483647, 0, &P::seed},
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
    case Type::Choice: return std::nullopt;
    }
    return std::nullopt;
}

std::string BakeParameterSpec::defaultChoice() const {
    static const BakeParameters defaults;
    return type == Type::Choice ? choices.at(std::size_t(getChoice(defaults))) : std::string();
}

std::string BakeParameterSpec::choicesText() const {
    std::string text;
    for (std::size_t i = 0; i < choices.size(); ++i)
        text += (i == 0 ? "" : i + 1 == choices.size() ? " or " : ", ") + ("\"" + choices[i] + "\"");
    return text;
}

bool BakeParameterSpec::assignChoice(BakeParameters& p, const std::string& name) const {
    for (std::size_t i = 0; i < choices.size(); ++i)
        if (choices[i] == name) {
            setChoice(p, int(i));
            return true;
        }
    return false;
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

std::optional<ParameterConflict> parameterConflict(const BakeParameters& p,
                                                   const std::function<std::string(const BakeParameterSpec&)>& name) {
    auto spec = [](const char* key) { return findBakeParameter(key); };
    if (p.estimator == Estimator::Quadrature && p.raysPerSample != 0)
        return ParameterConflict{spec("rays_per_sample"), "must be 0 with " + name(*spec("estimator")) +
                                                              " quadrature (its settings follow " +
                                                              name(*spec("noise_target")) + "; got " +
                                                              std::to_string(p.raysPerSample) + ")"};
    if (p.rMin && p.rMax && !(*p.rMin < *p.rMax))
        return ParameterConflict{spec("r_min"), "must be smaller than " + name(*spec("r_max")) + " (got " +
                                                    formatNumber(*p.rMin) + " and " + formatNumber(*p.rMax) + ")"};
    return std::nullopt;
}

const char* toString(Estimator estimator) { return kEstimatorNames.at(std::size_t(estimator)).c_str(); }

bool parseEstimator(const std::string& name, Estimator& estimator) {
    BakeParameters p;
    if (!findBakeParameter("estimator")->assignChoice(p, name)) return false;
    estimator = p.estimator;
    return true;
}

} // namespace haze::bake
