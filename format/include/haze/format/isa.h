#pragma once
/// \file isa.h
/// The instruction-set levels the batched field evaluation (field_evaluator.h,
/// sh_plan.h's productLanes) is compiled for, and the one dispatcher that
/// picks them. Each level is a separate compilation of the same kernels:
///   baseline   x86-64 (SSE2) or the build's default target elsewhere
///   x86-64-v3  AVX2 + FMA (+ BMI1/2, F16C, LZCNT, MOVBE)
///   x86-64-v4  AVX-512 F/BW/CD/DQ/VL
/// By default the highest level the CPU (and its OS) supports runs. The
/// environment variable HAZE_ISA (a level name) or setIsaLevel() forces
/// another one the CPU supports, e.g. to test every path on one machine.
/// Results are deterministic per level; levels may differ in float rounding.

#include <string>
#include <string_view>
#include <vector>

namespace haze {

enum class IsaLevel { Baseline = 0, X86_64_V3 = 1, X86_64_V4 = 2 };

/// "baseline", "x86-64-v3", "x86-64-v4".
std::string_view toString(IsaLevel level);
/// Parses a level name; throws haze::Error naming `context` and the valid names.
IsaLevel parseIsaLevel(std::string_view text, const std::string& context);

/// Levels compiled into this build, lowest first.
std::vector<IsaLevel> compiledIsaLevels();
/// Levels compiled into this build that this CPU can run, lowest first
/// (always at least Baseline).
std::vector<IsaLevel> supportedIsaLevels();
/// The level the kernels run at: the one forced by setIsaLevel(), else by
/// HAZE_ISA, else the highest supported one. The first call reads HAZE_ISA
/// and throws haze::Error ("HAZE_ISA=...: ...") for an unknown name or a
/// level this CPU or build cannot run; thread-safe.
IsaLevel activeIsaLevel();
/// Forces `level` for every later evaluation in the process (not while
/// another thread evaluates). Throws haze::Error if the build or CPU cannot
/// run it.
void setIsaLevel(IsaLevel level);

} // namespace haze
