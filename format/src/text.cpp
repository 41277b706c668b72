#include "haze/format/text.h"

#include <cstdio>

namespace haze {

std::string formatNumber(double v, int significant) {
    char text[64];
    std::snprintf(text, sizeof text, "%.*g", significant, v);
    return text;
}

} // namespace haze
