// Resource limits (issue 7): a render whose assets would not fit the memory
// budget is refused from the files' metadata, before any coefficient is
// read, and writes nothing.
#include <gtest/gtest.h>

#include <filesystem>

#include "viewer_test_util.h"

namespace {

using haze::test::freshTestDir;
using haze::test::runCommand;
using haze::test::shellQuote;

TEST(MemoryBudget, RenderRefusesAssetsAboveTheBudgetBeforeLoading) {
    const auto dir = freshTestDir("memory_budget");
    const std::string scene = std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf";
    const auto bake = runCommand(std::string(HAZE_BAKE_EXE) + " " + shellQuote(scene) + " -o " +
                                     shellQuote((dir / "fields").string()) +
                                     " --shells 4 --theta 8 --phi 8 --rays 64 --noise-target 0.1 -q",
                                 dir);
    ASSERT_EQ(bake.exitCode, 0) << bake.err;
    const std::string render = std::string(HAZE_VIEW_EXE) + " render " + shellQuote(scene) + " --fields " +
                               shellQuote((dir / "fields").string()) + " -o " + shellQuote((dir / "out.exr").string()) +
                               " --width 32 --height 24 -q";
    // 4 assets × 256 samples × (16 or 48) floats × 4 bytes ≈ 80 KiB: refuse at 1 KiB, accept at 1 GiB.
    const auto refused = runCommand(render + " --max-memory 0.000001", dir);
    EXPECT_EQ(refused.exitCode, 1) << refused.err;
    EXPECT_NE(refused.err.find("GiB of coefficients in memory, above the memory budget of 0.00 GiB (--max-memory)"),
              std::string::npos)
        << refused.err;
    EXPECT_NE(refused.err.find((dir / "fields").string()), std::string::npos) << refused.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "out.exr"));
    const auto accepted = runCommand(render + " --max-memory 1", dir);
    EXPECT_EQ(accepted.exitCode, 0) << accepted.err;
    EXPECT_TRUE(std::filesystem::exists(dir / "out.exr"));
}

} // namespace
