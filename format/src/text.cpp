#include "haze/format/text.h"

#include <cmath>
#include <cstdio>
#include <string>

namespace haze {

std::string formatNumber(double v, int significant) {
    char text[64];
    std::snprintf(text, sizeof text, "%.*g", significant, v);
    return text;
}

std::string formatLimit(double v) {
    if (v == std::floor(v) && std::abs(v) < 1e15) return std::to_string(static_cast<long long>(v));
    return formatNumber(v, 9);
}

} // namespace haze
