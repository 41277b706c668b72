#include <gtest/gtest.h>

#include "test_util.h"

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <mutex>
#include <thread>

#include "haze/format/atomic_file.h"
#include "haze/format/error.h"

namespace haze {
namespace {

namespace fs = std::filesystem;

fs::path freshDir(const std::string& name) { return haze::test::freshDir("atomic_file", name); }

std::string slurp(const fs::path& p) { return haze::test::slurp(p); }

std::size_t entries(const fs::path& dir) {
    return std::size_t(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
}

TEST(AtomicFile, TemporaryPathsAreUniqueAndBesideTheTarget) {
    std::set<std::string> seen;
    std::vector<std::thread> threads;
    std::mutex mutex;
    for (int t = 0; t < 4; ++t)
        threads.emplace_back([&] {
            for (int n = 0; n < 500; ++n) {
                const std::string p = temporaryPathFor("/some/dir/asset.oof.vdb");
                std::lock_guard lock(mutex);
                seen.insert(p);
            }
        });
    for (auto& t : threads) t.join();
    EXPECT_EQ(seen.size(), 2000u);
    const std::string one = *seen.begin();
    EXPECT_EQ(one.rfind("/some/dir/asset.oof.vdb.tmp-", 0), 0u) << one;
}

TEST(AtomicFile, WritesAndReplaces) {
    const fs::path dir = freshDir("replace");
    const std::string path = (dir / "a.txt").string();
    writeTextFileAtomically(path, "first");
    EXPECT_EQ(slurp(path), "first");
    writeTextFileAtomically(path, "second");
    EXPECT_EQ(slurp(path), "second");
    EXPECT_EQ(entries(dir), 1u) << "a temporary file was left behind";
}

TEST(AtomicFile, FailedWriteLeavesTargetAndNoTemporary) {
    const fs::path dir = freshDir("failure");
    const std::string path = (dir / "a.txt").string();
    writeTextFileAtomically(path, "keep me");
    EXPECT_THROW(writeFileAtomically(path,
                                     [](const std::string& temporary) {
                                         std::ofstream(temporary) << "half written";
                                         throw Error("simulated failure");
                                     }),
                 Error);
    EXPECT_EQ(slurp(path), "keep me");
    EXPECT_EQ(entries(dir), 1u);
}

TEST(AtomicFile, MissingFolderNamesThePath) {
    const std::string path = (freshDir("missing") / "no" / "such" / "a.txt").string();
    try {
        writeTextFileAtomically(path, "x");
        FAIL() << "expected haze::Error";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
}

TEST(AtomicFile, RenameFailureRemovesTemporary) {
    const fs::path dir = freshDir("rename");
    // A non-empty directory at the target makes rename() fail.
    const fs::path target = dir / "target";
    fs::create_directories(target / "child");
    try {
        writeTextFileAtomically(target.string(), "x");
        FAIL() << "expected haze::Error";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("cannot rename"), std::string::npos) << e.what();
    }
    EXPECT_EQ(entries(dir), 1u);
}

} // namespace
} // namespace haze
