#pragma once
// Helpers shared by the test programs of every module.

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>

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
