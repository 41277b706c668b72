// Per-layer error figures (viewer/src/compare.cpp) and `haze-view compare`.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "haze/format/error.h"
#include "haze/view/compare.h"
#include "haze/view/image.h"
#include "viewer_test_util.h"

namespace fs = std::filesystem;
using haze::view::CompareOptions;
using haze::view::CompareResult;
using haze::view::Image;
using haze::view::Layer;

namespace {

Image oneLayer(const std::string& name, int width, int height, int channels, std::vector<float> values) {
    Image image;
    image.width = width;
    image.height = height;
    image.addLayer(name, channels).pixels = std::move(values);
    return image;
}

std::string errorOf(const Image& a, const Image& b, const CompareOptions& options = {}) {
    try {
        haze::view::compareImages(a, b, options, "test.exr", "ref.exr", "mask.exr");
    } catch (const haze::Error& e) {
        return e.what();
    }
    return "(no error)";
}

} // namespace

TEST(CompareTest, FiguresMatchHandComputedValues) {
    // Two pixels, one channel: a = (1, 3), b = (2, 2); |a-b| = (1, 1).
    const Image a = oneLayer("depth", 2, 1, 1, {1, 3});
    const Image b = oneLayer("depth", 2, 1, 1, {2, 2});
    CompareOptions options;
    options.computeDiff = true;
    const CompareResult r = haze::view::compareImages(a, b, options);
    ASSERT_EQ(r.layers.size(), 1u);
    const auto& m = r.layers[0];
    EXPECT_EQ(m.pixels, 2);
    EXPECT_EQ(m.samples, 2);
    EXPECT_DOUBLE_EQ(m.rmse, 1.0);
    EXPECT_DOUBLE_EQ(m.referenceRms, 2.0);
    EXPECT_DOUBLE_EQ(m.relativeRmse, 0.5);
    EXPECT_DOUBLE_EQ(m.meanRelativeError, 0.5); // (1/2 + 1/2) / 2
    EXPECT_DOUBLE_EQ(m.referencePeak, 2.0);
    EXPECT_NEAR(m.psnrDb, 20 * std::log10(2.0), 1e-12); // 6.0206 dB
    EXPECT_DOUBLE_EQ(m.maxAbsError, 1.0);
    ASSERT_NE(r.diff.find("depth"), nullptr);
    EXPECT_EQ(r.diff.find("depth")->pixels, (std::vector<float>{1, 1}));
}

TEST(CompareTest, RgbFiguresAndEpsilon) {
    // One RGB pixel: a = (1, 0.5, 0.01), b = (1, 1, 0).
    // errors (0, 0.5, 0.01): RMSE = sqrt((0.25 + 0.0001) / 3), ref RMS = sqrt(2/3),
    // mean rel = (0 + 0.5/1 + 0.01/max(0, 1e-3)) / 3 = (0.5 + 10) / 3.
    const Image a = oneLayer("airlight", 1, 1, 3, {1, 0.5f, 0.01f});
    const Image b = oneLayer("airlight", 1, 1, 3, {1, 1, 0});
    const auto m = haze::view::compareImages(a, b, {}).layers.at(0);
    const double rmse = std::sqrt((0.25 + double(0.01f) * double(0.01f)) / 3);
    EXPECT_NEAR(m.rmse, rmse, 1e-9);
    EXPECT_NEAR(m.referenceRms, std::sqrt(2.0 / 3), 1e-12);
    EXPECT_NEAR(m.relativeRmse, rmse / std::sqrt(2.0 / 3), 1e-9);
    EXPECT_NEAR(m.meanRelativeError, (0.5 + double(0.01f) / 1e-3) / 3, 1e-6);
    EXPECT_NEAR(m.maxAbsError, 0.5, 1e-12);

    CompareOptions coarse;
    coarse.epsilon = 0.1; // 0.01 / 0.1 instead of 0.01 / 0.001
    EXPECT_NEAR(haze::view::compareImages(a, b, coarse).layers.at(0).meanRelativeError, (0.5 + 0.1) / 3, 1e-6);
}

TEST(CompareTest, IdenticalAndBlackImages) {
    const Image a = oneLayer("combined", 2, 2, 3, std::vector<float>(12, 0.25f));
    const auto same = haze::view::compareImages(a, a, {}).layers.at(0);
    EXPECT_EQ(same.rmse, 0);
    EXPECT_EQ(same.relativeRmse, 0);
    EXPECT_TRUE(std::isinf(same.psnrDb) && same.psnrDb > 0);

    const Image black = oneLayer("combined", 2, 2, 3, std::vector<float>(12, 0.0f));
    const auto vsBlack = haze::view::compareImages(a, black, {}).layers.at(0);
    EXPECT_TRUE(std::isinf(vsBlack.relativeRmse)); // reference RMS 0, RMSE not
    EXPECT_TRUE(std::isinf(vsBlack.psnrDb) && vsBlack.psnrDb < 0);
    EXPECT_EQ(haze::view::formatFigure(vsBlack.relativeRmse), "inf");
}

TEST(CompareTest, NonFiniteSamplesAreCountedAndLeftOut) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const Image a = oneLayer("depth", 3, 1, 1, {1, nan, 5});
    const Image b = oneLayer("depth", 3, 1, 1, {2, 2, std::numeric_limits<float>::infinity()});
    const auto m = haze::view::compareImages(a, b, {}).layers.at(0);
    EXPECT_EQ(m.pixels, 3);
    EXPECT_EQ(m.samples, 1);
    EXPECT_EQ(m.nonFinite, 2);
    EXPECT_DOUBLE_EQ(m.rmse, 1.0);
}

TEST(CompareTest, MaskSelectsPixels) {
    // 2x2, one channel; errors (1, 2, 3, 4); the mask keeps pixels 0 and 3.
    const Image a = oneLayer("depth", 2, 2, 1, {1, 2, 3, 4});
    const Image b = oneLayer("depth", 2, 2, 1, {0, 0, 0, 0});
    const Image mask = oneLayer("", 2, 2, 3, {1, 0, 0, /**/ 0.5f, 1, 1, /**/ 0.2f, 1, 1, /**/ 0.51f, 0, 0});
    CompareOptions options;
    options.mask = &mask;
    options.computeDiff = true;
    const CompareResult r = haze::view::compareImages(a, b, options);
    const auto& m = r.layers.at(0);
    EXPECT_EQ(m.pixels, 2);
    EXPECT_DOUBLE_EQ(m.rmse, std::sqrt((1.0 + 16.0) / 2));
    EXPECT_DOUBLE_EQ(m.maxAbsError, 4.0);
    EXPECT_EQ(r.diff.find("depth")->pixels, (std::vector<float>{1, 0, 0, 4})); // 0 outside the mask

    const Image empty = oneLayer("", 2, 2, 1, {0, 0.5f, 0.1f, 0});
    options.mask = &empty;
    EXPECT_NE(errorOf(a, b, options).find("mask.exr: mask selects no pixel"), std::string::npos) << errorOf(a, b, options);
    const Image small = oneLayer("", 1, 2, 1, {1, 1});
    options.mask = &small;
    EXPECT_NE(errorOf(a, b, options).find("mask.exr: mask is 1x2"), std::string::npos) << errorOf(a, b, options);
}

TEST(CompareTest, MismatchesNameBothFiles) {
    const Image a = oneLayer("airlight", 2, 2, 3, std::vector<float>(12, 1));
    const Image wide = oneLayer("airlight", 3, 2, 3, std::vector<float>(18, 1));
    EXPECT_EQ(errorOf(a, wide), "test.exr vs ref.exr: image sizes differ (test.exr is 2x2, ref.exr is 3x2)");

    const Image other = oneLayer("surface", 2, 2, 3, std::vector<float>(12, 1));
    const std::string layers = errorOf(a, other);
    EXPECT_NE(layers.find("test.exr vs ref.exr: layers differ"), std::string::npos) << layers;
    EXPECT_NE(layers.find("\"surface\""), std::string::npos) << layers;

    CompareOptions pick;
    pick.layers = {"depth"};
    const std::string missing = errorOf(a, a, pick);
    EXPECT_NE(missing.find("layer \"depth\" is missing from test.exr"), std::string::npos) << missing;

    const Image grey = oneLayer("airlight", 2, 2, 1, std::vector<float>(4, 1));
    EXPECT_EQ(errorOf(a, grey), "test.exr vs ref.exr: layer \"airlight\" has 3 channels in test.exr but 1 in ref.exr");
}

TEST(CompareTest, LayerSelectionAndJsonValidatesAgainstSchema) {
    Image a = oneLayer("airlight", 2, 1, 3, {1, 1, 1, 2, 2, 2});
    a.addLayer("depth", 1).pixels = {1, 2};
    Image b = oneLayer("airlight", 2, 1, 3, {1, 1, 1, 1, 1, 1});
    b.addLayer("depth", 1).pixels = {1, 2};
    CompareOptions options;
    options.layers = {"depth"};
    const CompareResult one = haze::view::compareImages(a, b, options);
    ASSERT_EQ(one.layers.size(), 1u);
    EXPECT_EQ(one.layers[0].name, "depth");

    const CompareResult all = haze::view::compareImages(a, b, {});
    ASSERT_EQ(all.layers.size(), 2u);
    const std::string json = haze::view::compareReportJson(all, {"a.exr", "b.exr", ""}, 1e-3);
    EXPECT_EQ(json.rfind("{\n  \"generator\": \"haze-view ", 0), 0u) << json;
    EXPECT_NE(json.find("\"schema_version\": 1"), std::string::npos);
    EXPECT_LT(json.find("\"generator\""), json.find("\"schema_version\""));

    const fs::path dir = haze::test::freshTestDir("compare_json");
    std::ofstream(dir / "compare.json") << json;
    EXPECT_EQ(haze::test::validateJsonSchema(dir / "compare.json", fs::path(HAZE_SOURCE_DIR) / "schemas/compare.schema.json", dir), "");

    // A document with an unknown key must not validate (additionalProperties: false).
    std::string extra = json;
    extra.insert(2, "\"unexpected\": 1,\n  ");
    std::ofstream(dir / "extra.json") << extra;
    EXPECT_NE(haze::test::validateJsonSchema(dir / "extra.json", fs::path(HAZE_SOURCE_DIR) / "schemas/compare.schema.json", dir), "");
}

// ---- the `haze-view compare` command, run as a process ----

namespace {

std::string exe() { return haze::test::shellQuote(HAZE_VIEW_EXE); }

} // namespace

TEST(CompareCommandTest, UnreadableExrIsExitOneWithAClearMessage) {
    const fs::path dir = haze::test::freshTestDir("compare_cmd_bad");
    const fs::path good = dir / "good.exr", bad = dir / "broken.exr";
    haze::view::writeExr(oneLayer("combined", 2, 2, 3, std::vector<float>(12, 1)), good.string());
    std::ofstream(bad) << "not an exr";
    const auto r = haze::test::runCommand(exe() + " compare " + haze::test::shellQuote(bad.string()) + " " +
                                              haze::test::shellQuote(good.string()),
                                          dir);
    EXPECT_EQ(r.exitCode, 1) << r.out << r.err;
    EXPECT_NE(r.err.find("haze-view compare: error: " + bad.string() + ": cannot read EXR"), std::string::npos) << r.err;

    const auto missing = haze::test::runCommand(exe() + " compare /nonexistent/a.exr " +
                                                    haze::test::shellQuote(good.string()),
                                                dir);
    EXPECT_EQ(missing.exitCode, 1);
    EXPECT_NE(missing.err.find("/nonexistent/a.exr: cannot read EXR: no such file"), std::string::npos) << missing.err;
}

TEST(CompareCommandTest, JsonOutputDiffAndUsage) {
    const fs::path dir = haze::test::freshTestDir("compare_cmd_json");
    Image a = oneLayer("combined", 2, 1, 3, {1, 1, 1, 2, 2, 2});
    a.addLayer("depth", 1).pixels = {1, 2};
    Image b = oneLayer("combined", 2, 1, 3, {1, 1, 1, 1, 1, 1});
    b.addLayer("depth", 1).pixels = {1, 2};
    haze::view::writeExr(a, (dir / "a.exr").string());
    haze::view::writeExr(b, (dir / "b.exr").string());
    const std::string args = " compare " + haze::test::shellQuote((dir / "a.exr").string()) + " " +
                             haze::test::shellQuote((dir / "b.exr").string());

    const auto json = haze::test::runCommand(exe() + args + " --json --diff " + haze::test::shellQuote((dir / "d.exr").string()), dir);
    ASSERT_EQ(json.exitCode, 0) << json.err;
    std::ofstream(dir / "out.json") << json.out;
    EXPECT_EQ(haze::test::validateJsonSchema(dir / "out.json", fs::path(HAZE_SOURCE_DIR) / "schemas/compare.schema.json", dir), "")
        << json.out;
    // combined: errors (0,0,0,1,1,1) against a reference of 1: RMSE = sqrt(3/6), RMS = 1.
    EXPECT_NE(json.out.find("\"relative_rmse\": 0.70710678"), std::string::npos) << json.out;
    const Image diff = haze::view::readExr((dir / "d.exr").string());
    EXPECT_EQ(diff.find("combined")->pixels, (std::vector<float>{0, 0, 0, 1, 1, 1}));

    const auto table = haze::test::runCommand(exe() + args + " --layer depth", dir);
    EXPECT_EQ(table.exitCode, 0) << table.err;
    EXPECT_NE(table.out.find("depth"), std::string::npos) << table.out;
    EXPECT_EQ(table.out.find("combined  "), std::string::npos) << table.out;

    const auto help = haze::test::runCommand(exe() + " compare --help", dir);
    EXPECT_EQ(help.exitCode, 0);
    EXPECT_NE(help.out.find("--mask"), std::string::npos) << help.out;
    EXPECT_NE(help.out.find("Exit codes"), std::string::npos) << help.out;

    EXPECT_EQ(haze::test::runCommand(exe() + " compare", dir).exitCode, 2);
    EXPECT_EQ(haze::test::runCommand(exe() + args + " --no-such-option", dir).exitCode, 2);
}
