// The ISA dispatcher (isa.h): which compiled kernel level this CPU runs.
#include "haze/format/isa.h"

#include <atomic>
#include <cstdlib>
#include <mutex>

#if defined(__x86_64__) || defined(_M_X64)
#include <cpuid.h>
#endif

#include "haze/format/error.h"
#include "kernels/lane_kernels.h"
#include "kernels/lobe_kernels.h"

namespace haze {
namespace {

constexpr IsaLevel kAllLevels[] = {IsaLevel::Baseline, IsaLevel::X86_64_V3, IsaLevel::X86_64_V4};

bool compiled(IsaLevel level) {
    switch (level) {
    case IsaLevel::Baseline: return true;
#if defined(HAZE_HAVE_ISA_X86_64_V3)
    case IsaLevel::X86_64_V3: return true;
#endif
#if defined(HAZE_HAVE_ISA_X86_64_V4)
    case IsaLevel::X86_64_V4: return true;
#endif
    default: return false;
    }
}

// The x86-64 micro-architecture levels of the psABI, from CPUID and the
// register state the OS saves (XCR0): a CPU flag without OS support is unusable.
bool cpuRuns(IsaLevel level) {
    if (level == IsaLevel::Baseline) return true;
#if defined(__x86_64__) || defined(_M_X64)
    unsigned a, b, c, d;
    if (!__get_cpuid(1, &a, &b, &c, &d)) return false;
    const bool fma = c >> 12 & 1, movbe = c >> 22 & 1, osxsave = c >> 27 & 1, avx = c >> 28 & 1, f16c = c >> 29 & 1;
    if (!osxsave || !avx) return false;
    unsigned xcr0Low, xcr0High;
    __asm__("xgetbv" : "=a"(xcr0Low), "=d"(xcr0High) : "c"(0));
    if ((xcr0Low & 0x6) != 0x6) return false; // XMM and YMM state
    if (__get_cpuid_max(0, nullptr) < 7) return false;
    __cpuid_count(7, 0, a, b, c, d);
    const bool bmi1 = b >> 3 & 1, avx2 = b >> 5 & 1, bmi2 = b >> 8 & 1;
    const bool avx512f = b >> 16 & 1, avx512dq = b >> 17 & 1, avx512cd = b >> 28 & 1, avx512bw = b >> 30 & 1,
               avx512vl = b >> 31 & 1;
    unsigned ea, eb, ec, ed;
    const bool lzcnt = __get_cpuid(0x80000001, &ea, &eb, &ec, &ed) && (ec >> 5 & 1);
    const bool v3 = avx2 && bmi1 && bmi2 && f16c && fma && lzcnt && movbe;
    if (level == IsaLevel::X86_64_V3) return v3;
    const bool zmmState = (xcr0Low & 0xe6) == 0xe6; // opmask, ZMM0-15 upper halves, ZMM16-31
    return v3 && zmmState && avx512f && avx512dq && avx512cd && avx512bw && avx512vl;
#else
    return false;
#endif
}

std::string levelList(const std::vector<IsaLevel>& levels) {
    std::string s;
    for (IsaLevel l : levels) s += (s.empty() ? "" : ", ") + std::string(toString(l));
    return s;
}

void checkRunnable(IsaLevel level, const std::string& context) {
    if (!compiled(level))
        throw Error(context + ": this build has no " + std::string(toString(level)) + " kernels (built: " +
                    levelList(compiledIsaLevels()) + ")");
    if (!cpuRuns(level))
        throw Error(context + ": this CPU cannot run " + std::string(toString(level)) + " (it runs: " +
                    levelList(supportedIsaLevels()) + ")");
}

const detail::LaneKernels& kernelsOf(IsaLevel level) {
    switch (level) {
#if defined(HAZE_HAVE_ISA_X86_64_V4)
    case IsaLevel::X86_64_V4: return detail::isa_x86_64_v4::kLaneKernels;
#endif
#if defined(HAZE_HAVE_ISA_X86_64_V3)
    case IsaLevel::X86_64_V3: return detail::isa_x86_64_v3::kLaneKernels;
#endif
    default: return detail::isa_baseline::kLaneKernels;
    }
}

std::atomic<const detail::LaneKernels*> gActive{nullptr};
std::once_flag gDefaultOnce;
std::string gEnvironmentError; // set once, under gDefaultOnce

const detail::LaneKernels& active() {
    if (const detail::LaneKernels* k = gActive.load(std::memory_order_acquire)) return *k;
    std::call_once(gDefaultOnce, [] {
        IsaLevel level = supportedIsaLevels().back();
        if (const char* forced = std::getenv("HAZE_ISA"); forced && *forced) {
            const std::string context = std::string("HAZE_ISA=") + forced;
            try {
                level = parseIsaLevel(forced, context);
                checkRunnable(level, context);
            } catch (const Error& e) {
                gEnvironmentError = e.what();
                return;
            }
        }
        const detail::LaneKernels* expected = nullptr;
        gActive.compare_exchange_strong(expected, &kernelsOf(level), std::memory_order_acq_rel);
    });
    if (const detail::LaneKernels* k = gActive.load(std::memory_order_acquire)) return *k;
    throw Error(gEnvironmentError);
}

} // namespace

std::string_view toString(IsaLevel level) {
    switch (level) {
    case IsaLevel::Baseline: return "baseline";
    case IsaLevel::X86_64_V3: return "x86-64-v3";
    case IsaLevel::X86_64_V4: return "x86-64-v4";
    }
    return "unknown";
}

IsaLevel parseIsaLevel(std::string_view text, const std::string& context) {
    for (IsaLevel l : kAllLevels)
        if (text == toString(l)) return l;
    throw Error(context + ": unknown ISA level \"" + std::string(text) + "\" (levels: baseline, x86-64-v3, x86-64-v4)");
}

std::vector<IsaLevel> compiledIsaLevels() {
    std::vector<IsaLevel> out;
    for (IsaLevel l : kAllLevels)
        if (compiled(l)) out.push_back(l);
    return out;
}

std::vector<IsaLevel> supportedIsaLevels() {
    std::vector<IsaLevel> out;
    for (IsaLevel l : kAllLevels)
        if (compiled(l) && cpuRuns(l)) out.push_back(l);
    return out;
}

IsaLevel activeIsaLevel() { return active().level; }

void setIsaLevel(IsaLevel level) {
    checkRunnable(level, "setIsaLevel");
    gActive.store(&kernelsOf(level), std::memory_order_release);
}

const detail::LaneKernels& detail::laneKernels() { return active(); }

const detail::LobeKernels& detail::lobeKernels() {
    switch (active().level) {
#if defined(HAZE_HAVE_ISA_X86_64_V4)
    case IsaLevel::X86_64_V4: return detail::isa_x86_64_v4::kLobeKernels;
#endif
#if defined(HAZE_HAVE_ISA_X86_64_V3)
    case IsaLevel::X86_64_V3: return detail::isa_x86_64_v3::kLobeKernels;
#endif
    default: return detail::isa_baseline::kLobeKernels;
    }
}

} // namespace haze
