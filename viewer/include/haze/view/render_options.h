#pragma once
/// \file render_options.h
/// The render settings declared once: one table gives every RenderSettings
/// member's command-line spelling (the same for `haze-view render` and
/// `haze-view qa`, which share this option set), its help, its range and the
/// member it sets. checkSettings() bounds a RenderSettings by the same
/// ranges, so the library and the tools accept exactly the same values.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "haze/view/render.h"

namespace haze::view {

struct RenderOption {
    enum class Type { Integer, Unsigned, Number, Text, Flag, Gibibytes };
    const char* flags; ///< "-W,--width": short and long spellings
    const char* name;  ///< the setting in messages: "width"
    const char* help;
    Type type;
    double lo = 0, hi = 0;  ///< accepted range, inclusive
    bool open = false;      ///< (lo, hi) instead of [lo, hi] (g)
    int RenderSettings::*integer = nullptr;
    std::uint64_t RenderSettings::*unsignedInteger = nullptr; ///< Unsigned; Gibibytes: bytes
    std::optional<double> RenderSettings::*number = nullptr;
    std::string RenderSettings::*text = nullptr;
    bool RenderSettings::*flag = nullptr;

    /// The long flag without dashes ("width").
    std::string longName() const;
    /// "1..32768", "(-1, 1)".
    std::string rangeText() const;
    /// Empty when `value` is allowed, else "must be …".
    std::string problem(double value) const;
};

/// Every option of the set, in --help order.
const std::vector<RenderOption>& renderOptions();

/// Throws haze::Error ("render: width = 0 must be 1..32768") for a setting
/// outside its range.
void checkRenderSettings(const RenderSettings& settings);

} // namespace haze::view
