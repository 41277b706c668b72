// The module rules (README.md "Library"), checked on the source tree: which module may
// include which third-party library, and that public headers carry none.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;

struct Include {
    std::string file;   // relative to the source root
    std::string header; // as written between <> or ""
};

std::vector<Include> includesUnder(const std::string& folder) {
    std::vector<Include> found;
    const fs::path root(HAZE_SOURCE_DIR);

    for (const auto& entry : fs::recursive_directory_iterator(root / folder)) {
        const std::string ext = entry.path().extension().string();
        if (ext != ".h" && ext != ".cpp" && ext != ".hpp") continue;
        std::ifstream in(entry.path());
        std::string line;
        while (std::getline(in, line)) {
            // `#include <x>` or `#include "x"`, spaces allowed around '#'
            // (std::regex trips GCC 12's -Wmaybe-uninitialized under ASan).
            std::size_t at = line.find_first_not_of(" \t");
            if (at == std::string::npos || line[at] != '#') continue;
            at = line.find_first_not_of(" \t", at + 1);
            if (at == std::string::npos || line.compare(at, 7, "include") != 0) continue;
            const std::size_t open = line.find_first_of("<\"", at + 7);
            if (open == std::string::npos) continue;
            const std::size_t close = line.find_first_of(">\"", open + 1);
            if (close == std::string::npos) continue;
            found.push_back({fs::relative(entry.path(), root).string(), line.substr(open + 1, close - open - 1)});
        }
    }
    return found;
}

bool startsWith(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }

/// Third-party header prefixes and the source folders allowed to include them.
struct Rule {
    std::string header;
    std::vector<std::string> allowed;
};

const std::vector<Rule> kRules = {
    {"openvdb/", {"format/src/"}},
    {"embree3/", {"baker/src/scene/"}},
    {"CGAL/", {"baker/src/scene/"}},
    {"tiny_gltf", {"baker/src/scene/"}},
    {"OpenEXR/", {"viewer/src/"}},
    {"Imath/", {"viewer/src/"}},
    {"Imf", {"viewer/src/"}},
    {"png.h", {"viewer/src/"}},
    {"openssl/", {"format/src/hash.cpp"}},
    {"sleef.h", {"format/src/kernels/"}},
    {"immintrin.h", {"format/src/kernels/"}},
    // One parallel loop (haze/format/parallel.h): oneTBB and threads of our
    // own only there.
    {"tbb/", {"format/src/parallel.cpp"}},
    {"oneapi/", {"format/src/parallel.cpp"}},
    {"thread", {"format/src/parallel.cpp"}},
};

TEST(Layering, ThirdPartyHeadersStayInTheirModule) {
    for (const char* module : {"format", "baker", "viewer"})
        for (const Include& inc : includesUnder(module))
            for (const Rule& rule : kRules) {
                if (!startsWith(inc.header, rule.header)) continue;
                bool ok = false;
                for (const std::string& folder : rule.allowed) ok = ok || startsWith(inc.file, folder);
                EXPECT_TRUE(ok) << inc.file << " includes " << inc.header;
            }
}

TEST(Layering, PublicHeadersIncludeOnlyTheStandardLibraryAndHaze) {
    for (const char* folder : {"format/include", "baker/include", "viewer/include"})
        for (const Include& inc : includesUnder(folder)) {
            const bool haze = startsWith(inc.header, "haze/");
            const bool standard = inc.header.find('/') == std::string::npos && inc.header.find('.') == std::string::npos;
            EXPECT_TRUE(haze || standard) << inc.file << " includes " << inc.header
                                          << " (no third-party type in a public header)";
        }
}

// The throughput ceiling includes Embree for haze-bench only: no public
// header of haze::scene declares it.
TEST(Layering, EmbreeCeilingIsNotPublic) {
    for (const char* folder : {"format/include", "baker/include", "viewer/include"})
        for (const auto& entry : fs::recursive_directory_iterator(fs::path(HAZE_SOURCE_DIR) / folder))
            EXPECT_NE(entry.path().filename(), "embree_ceiling.h") << entry.path();
}

TEST(Layering, ModulesDependOnlyDownward) {
    for (const Include& inc : includesUnder("format"))
        EXPECT_TRUE(!startsWith(inc.header, "haze/") || startsWith(inc.header, "haze/format/"))
            << inc.file << " includes " << inc.header << " (format depends on no other module)";
    for (const Include& inc : includesUnder("viewer"))
        EXPECT_FALSE(startsWith(inc.header, "haze/bake/")) << inc.file << " includes " << inc.header
                                                          << " (the viewer uses the scene library, never the bake)";
    for (const Include& inc : includesUnder("baker/src/scene"))
        EXPECT_FALSE(startsWith(inc.header, "haze/bake/")) << inc.file << " includes " << inc.header;
}

} // namespace
