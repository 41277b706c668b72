#pragma once
/// \file text.h
/// Numbers in messages and reports, printed one way everywhere.

#include <string>

namespace haze {

/// `v` with `significant` significant digits, printf's %g rules in the C
/// locale ("0.001", "1e+06", "inf", "nan"): the shortest form a message
/// needs. 9 digits round-trip a float, 17 a double.
std::string formatNumber(double v, int significant = 6);

} // namespace haze
