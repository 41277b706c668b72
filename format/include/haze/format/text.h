#pragma once
/// \file text.h
/// Numbers in messages and reports, printed one way everywhere.

#include <string>

namespace haze {

/// `v` with `significant` significant digits, printf's %g rules in the C
/// locale ("0.001", "1e+06", "inf", "nan"): the shortest form a message
/// needs. 9 digits round-trip a float, 17 a double.
std::string formatNumber(double v, int significant = 6);

/// A limit or a value in a range message: an integer in full ("1000000000",
/// "4194304"), anything else with 9 significant digits ("1e-09", "0.5").
std::string formatLimit(double v);

} // namespace haze
