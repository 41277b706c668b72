#pragma once
// Helpers shared by the test programs of every module.

#include <filesystem>
#include <fstream>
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

} // namespace haze::test
