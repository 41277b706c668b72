#pragma once
/// \file fuzz_support.h
/// What every fuzz target shares: the loaders take paths, not bytes, so each
/// input goes through one temporary file per process; and the contract every
/// target checks: a loader either succeeds or throws haze::Error whose message
/// names the file (haze/format/error.h). Any other exception, a crash or a
/// sanitizer report is a finding.
///
/// The same one-input functions run in two places: the libFuzzer targets
/// (tests/fuzz/fuzz_*.cpp) and the corpus replay tests of the ordinary suite
/// (so every seed and every fixed crash input is re-checked under ASan in CI).

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "haze/format/error.h"

namespace haze::fuzz {

/// A violated contract. Deliberately not a haze::Error, so nothing swallows it.
class ContractViolation : public std::logic_error {
public:
    using std::logic_error::logic_error;
};

/// `<tmp>/haze-fuzz-<pid>-<tag><suffix>`, stable for the process (one input at a time).
inline std::string scratchPath(const std::string& tag, const std::string& suffix) {
    return (std::filesystem::temp_directory_path() /
            ("haze-fuzz-" + std::to_string(::getpid()) + "-" + tag + suffix))
        .string();
}

/// Writes `size` bytes to `path` (truncating); throws ContractViolation when it cannot.
inline void writeBytes(const std::string& path, const std::uint8_t* data, std::size_t size) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), std::streamsize(size));
    out.close();
    if (!out) throw ContractViolation("fuzz harness: cannot write scratch file " + path);
}

inline std::vector<std::uint8_t> readBytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::vector<std::uint8_t>(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

/// Checks that a haze::Error names the file it is about. With
/// HAZE_FUZZ_PRINT_ERRORS=1 the message is printed (to see what an input
/// does: `HAZE_FUZZ_PRINT_ERRORS=1 fuzz_gltf_loader FILE`).
inline void requireNamesFile(const haze::Error& e, const std::string& path) {
    static const bool print = std::getenv("HAZE_FUZZ_PRINT_ERRORS") != nullptr;
    if (print) std::fprintf(stderr, "haze::Error: %s\n", e.what());
    if (std::string(e.what()).find(path) == std::string::npos)
        throw ContractViolation(std::string("error message does not name the file ") + path + ": " + e.what());
}

inline void require(bool condition, const std::string& what) {
    if (!condition) throw ContractViolation(what);
}

/// For libFuzzer: a contract violation becomes a crash with the reason on stderr.
template <class Body> int runOrAbort(Body&& body) {
    try {
        body();
    } catch (const ContractViolation& e) {
        std::fprintf(stderr, "haze fuzz contract violation: %s\n", e.what());
        std::abort();
    }
    return 0;
}

} // namespace haze::fuzz
