#pragma once
/// \file parameters.h
/// The bake parameters declared once: one table gives every parameter's
/// manifest key, its haze-bake flag, its type, its range and the member of
/// BakeParameters it sets. The job manifest parser, haze-bake's options,
/// checkParameters() and schemas/bake-jobs.schema.json (checked against the
/// table by tests/baker/parameters_test.cpp) all follow it. Layout limits
/// come from format/ (field.h, sh.h), so the baker accepts exactly what
/// the format can hold.

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "haze/bake/bake.h"

namespace haze::bake {

struct BakeParameterSpec {
    /// Choice: one of the names in `choices` (estimator).
    enum class Type { Integer, Number, Boolean, OptionalNumber, Choice };
    const char* key;  ///< manifest and schema key, and the name in messages: "n_shells"
    /// haze-bake option ("--shells"); nullptr: set through another flag
    /// (half: --storage / --half, scalar_srf: --format). A Boolean's flag
    /// sets the opposite of the default (repair: --no-repair).
    const char* flag;
    const char* help; ///< one line, for --help and the schema's description
    Type type;
    double lo, hi;         ///< accepted range, inclusive (numbers)
    double minNonZero = 0; ///< > 0: a value other than 0 must be at least this (rays_per_sample)
    int BakeParameters::*integer = nullptr;
    double BakeParameters::*number = nullptr;
    bool BakeParameters::*boolean = nullptr;
    std::optional<double> BakeParameters::*optional = nullptr;
    /// Choice: the names, indexed by the value (an enum's underlying value),
    /// and the member read and set as that index.
    std::vector<std::string> choices = {};
    int (*getChoice)(const BakeParameters&) = nullptr;
    void (*setChoice)(BakeParameters&, int) = nullptr;

    /// The default (BakeParameters{}'s value); empty for an unset optional
    /// and for a Choice (defaultChoice()).
    std::optional<double> defaultValue() const;
    /// Choice: the name of the default ("auto").
    std::string defaultChoice() const;
    /// Choice: "\"auto\", \"quadrature\" or \"monte-carlo\"".
    std::string choicesText() const;
    /// Choice: sets `p` to the value named `name`; false (p unchanged) when
    /// there is none.
    bool assignChoice(BakeParameters& p, const std::string& name) const;
    /// "2..1024", or "0 or 16..4194304" with minNonZero.
    std::string rangeText() const;
    /// Empty when `value` is allowed, else "must be …" (the one wording of
    /// the manifest, the flags and checkParameters()).
    std::string problem(double value) const;
};

/// Every bake parameter, in manifest order.
const std::vector<BakeParameterSpec>& bakeParameterSpecs();
/// The spec of `key`, or nullptr.
const BakeParameterSpec* findBakeParameter(const std::string& key);

/// A rule between parameters (beyond each one's range) that a parameter set
/// breaks: the parameter at fault and "must be …", naming the others.
struct ParameterConflict {
    const BakeParameterSpec* spec = nullptr;
    std::string problem;
};
/// The first rule between parameters that `p` breaks, if any: rays_per_sample
/// must be 0 with estimator quadrature; r_min must be smaller than r_max.
/// `name` gives how a parameter is called in the message (its manifest key,
/// or its haze-bake flag), so the manifest and the flags share one wording.
std::optional<ParameterConflict> parameterConflict(const BakeParameters& p,
                                                   const std::function<std::string(const BakeParameterSpec&)>& name);

} // namespace haze::bake
