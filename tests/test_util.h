#pragma once
// Helpers shared by the test programs of every module.

#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>

#include "haze/format/error.h"
#include "haze/format/field.h"

namespace haze::test {

/// An empty folder <build>/test-tmp/<suite>/<name> (removed and recreated).
inline std::filesystem::path freshDir(const std::string& suite, const std::string& name) {
    const std::filesystem::path dir = std::filesystem::path(HAZE_BINARY_DIR) / "test-tmp" / suite / name;
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    return dir;
}

/// The whole file as bytes ("" when it cannot be read).
inline std::string slurp(const std::filesystem::path& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

inline std::string readTextFile(const std::filesystem::path& path) { return slurp(path); }

/// A shell layout in one line (format/SPEC.md §4).
inline ShellLayout shellLayout(Vec3 centre, double boundingRadius, int nShells, int nTheta, int nPhi, double rMin,
                               double rMax) {
    ShellLayout g;
    g.centre = centre;
    g.boundingRadius = boundingRadius;
    g.nShells = nShells;
    g.nTheta = nTheta;
    g.nPhi = nPhi;
    g.rMin = rMin;
    g.rMax = rMax;
    return g;
}

/// The message of the haze::Error that `f` throws, "(no error)" if none.
inline std::string errorOf(const std::function<void()>& f) {
    try {
        f();
    } catch (const Error& e) {
        return e.what();
    }
    return "(no error)";
}

/// `v` printed so that it reads back to the same double ("%.17g").
inline std::string formatExact(double v) {
    char text[64];
    std::snprintf(text, sizeof text, "%.17g", v);
    return text;
}

/// Single-quotes `text` for /bin/sh.
inline std::string shellQuote(const std::string& text) {
    std::string out = "'";
    for (const char c : text) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return out + "'";
}

struct CommandResult {
    int exitCode = -1; ///< -1 when the command did not exit normally
    std::string out, err;
};

/// Runs `command` through /bin/sh with stdout and stderr captured in `dir`.
inline CommandResult runCommand(const std::string& command, const std::filesystem::path& dir) {
    const std::filesystem::path out = dir / "cmd.stdout", err = dir / "cmd.stderr";
    const int status = std::system((command + " >" + shellQuote(out.string()) + " 2>" + shellQuote(err.string())).c_str());
    CommandResult result;
    if (status != -1 && WIFEXITED(status)) result.exitCode = WEXITSTATUS(status);
    result.out = readTextFile(out);
    result.err = readTextFile(err);
    return result;
}

} // namespace haze::test
