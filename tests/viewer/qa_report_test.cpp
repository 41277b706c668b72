// The QA report (viewer/src/qa.cpp) built from two synthetic images without
// rendering, and report.html opened in headless Chromium.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <regex>
#include <string>

#include "haze/format/error.h"
#include "haze/view/image.h"
#include "haze/view/qa.h"
#include "viewer_test_util.h"

namespace fs = std::filesystem;
using haze::view::Image;
using haze::view::Layer;
using haze::view::QaResult;
using haze::view::QaSettings;

namespace {

constexpr const char* kChromium = "/usr/bin/chromium";

/// 32x24 render-like image: airlight, surface, combined (their sum), depth.
/// `gain` scales the airlight and `wobble` adds a checker pattern to it, so
/// the "fields" image differs from the "reference" by a known amount.
Image syntheticRender(float gain, float wobble) {
    Image image;
    image.width = 32;
    image.height = 24;
    // addLayer may reallocate the layer vector: take the references after.
    image.addLayer("airlight", 3);
    image.addLayer("surface", 3);
    image.addLayer("combined", 3);
    image.addLayer("depth", 1);
    Layer& airlight = *image.find("airlight");
    Layer& surface = *image.find("surface");
    Layer& combined = *image.find("combined");
    Layer& depth = *image.find("depth");
    for (int y = 0; y < image.height; ++y)
        for (int x = 0; x < image.width; ++x) {
            const std::size_t p = std::size_t(y * image.width + x);
            const float shaft = std::exp(-0.02f * float((x - 16) * (x - 16) + (y - 8) * (y - 8)));
            const float checker = ((x / 4 + y / 4) % 2) ? wobble : -wobble;
            for (int c = 0; c < 3; ++c) {
                const float a = gain * (0.2f + shaft * (1.0f - 0.2f * float(c))) * (1 + checker);
                const float s = y > 16 ? 0.3f + 0.05f * float(c) : 0.0f;
                airlight.pixels[p * 3 + std::size_t(c)] = a;
                surface.pixels[p * 3 + std::size_t(c)] = s;
                combined.pixels[p * 3 + std::size_t(c)] = a + s;
            }
            depth.pixels[p] = y > 16 ? 2.0f + 0.1f * float(x) : std::numeric_limits<float>::infinity();
        }
    return image;
}

std::uint32_t bigEndian32(const std::string& bytes, std::size_t offset) {
    return std::uint32_t((unsigned char)bytes[offset]) << 24 | std::uint32_t((unsigned char)bytes[offset + 1]) << 16 |
           std::uint32_t((unsigned char)bytes[offset + 2]) << 8 | std::uint32_t((unsigned char)bytes[offset + 3]);
}

/// Headless Chromium on a local page, with a fresh profile and no network.
haze::test::CommandResult runChromium(const fs::path& page, const std::string& mode, const fs::path& dir) {
    const fs::path profile = dir / ("chromium-profile-" + std::to_string(std::rand()));
    fs::create_directories(profile);
    const std::string command = "timeout 180 " + std::string(kChromium) +
                                " --headless --no-sandbox --disable-gpu --disable-quic --no-first-run"
                                " --disable-background-networking --disable-component-update --disable-sync"
                                " --user-data-dir=" + haze::test::shellQuote(profile.string()) +
                                " --window-size=1280,900 --virtual-time-budget=5000 " + mode + " " +
                                haze::test::shellQuote("file://" + fs::absolute(page).string());
    return haze::test::runCommand(command, dir);
}

void requireChromium() {
    ASSERT_TRUE(fs::exists(kChromium)) << kChromium
                                       << " is missing: the report.html test needs headless Chromium "
                                          "(Debian: apt-get install -y chromium). Not skipped on purpose.";
}

struct Report {
    fs::path dir;
    QaResult result;
};

Report writeReport(const std::string& name, float gain, float wobble, double threshold) {
    Report report;
    report.dir = haze::test::freshTestDir("qa_" + name);
    const Image reference = syntheticRender(1.0f, 0.0f);
    const Image fields = syntheticRender(gain, wobble);
    QaSettings settings;
    settings.maxRelativeError = threshold;
    report.result = haze::view::evaluateQa(fields, reference, settings);
    haze::view::QaProvenance provenance;
    provenance.scenePath = "synthetic <scene> & \"quotes\".gltf"; // must be escaped in the page
    provenance.fieldsDir = "assets/";
    provenance.medium = haze::view::Medium{0.1, 0.08, 0.3};
    provenance.render = haze::view::RenderSettings{};
    provenance.fieldsSeconds = 0.25;
    haze::view::writeQaReport((report.dir / "report").string(), fields, reference, report.result, settings, provenance);
    return report;
}

} // namespace

TEST(QaReportTest, GateUsesTheRelativeRmseOfTheAirlightLayer) {
    const Image reference = syntheticRender(1.0f, 0.0f);
    const Image fields = syntheticRender(1.05f, 0.0f); // 5% more airlight everywhere
    QaSettings settings;
    EXPECT_EQ(settings.gateLayer, "airlight");
    EXPECT_DOUBLE_EQ(settings.maxRelativeError, 0.15);
    const QaResult pass = haze::view::evaluateQa(fields, reference, settings);
    ASSERT_EQ(pass.comparison.layers.size(), 4u);
    const auto* airlight = pass.comparison.find("airlight");
    ASSERT_NE(airlight, nullptr);
    EXPECT_EQ(pass.gateValue, airlight->relativeRmse);
    EXPECT_NEAR(pass.gateValue, 0.05, 1e-6);
    EXPECT_TRUE(pass.passed);
    EXPECT_TRUE(pass.failures.empty());
    // In combined the same error is diluted by the surfaces.
    EXPECT_LT(pass.comparison.find("combined")->relativeRmse, 0.05);

    settings.maxRelativeError = 0.04;
    const QaResult fail = haze::view::evaluateQa(fields, reference, settings);
    EXPECT_FALSE(fail.passed);
    ASSERT_EQ(fail.failures.size(), 1u);
    EXPECT_NE(fail.failures[0].find("relative RMSE of layer \"airlight\" is 0.05"), std::string::npos) << fail.failures[0];

    settings.gateLayer = "combined"; // the diluted error (4.1%) passes a 4.5% threshold
    settings.maxRelativeError = 0.045;
    EXPECT_TRUE(haze::view::evaluateQa(fields, reference, settings).passed)
        << haze::view::evaluateQa(fields, reference, settings).gateValue;

    Image broken = fields;
    broken.find("airlight")->pixels[5] = std::numeric_limits<float>::quiet_NaN();
    settings.gateLayer = "airlight";
    settings.maxRelativeError = 0.15;
    const QaResult nan = haze::view::evaluateQa(broken, reference, settings);
    EXPECT_FALSE(nan.passed);
    ASSERT_EQ(nan.failures.size(), 1u);
    EXPECT_NE(nan.failures[0].find("1 non-finite samples"), std::string::npos) << nan.failures[0];

    settings.gateLayer = "missing";
    EXPECT_THROW(haze::view::evaluateQa(fields, reference, settings), haze::Error);
    settings.gateLayer = "airlight";
    settings.maxRelativeError = 0;
    EXPECT_THROW(haze::view::evaluateQa(fields, reference, settings), haze::Error);
}

TEST(QaReportTest, WritesEveryFileAndJsonValidates) {
    const Report report = writeReport("files", 1.02f, 0.03f, 0.15);
    const fs::path dir = report.dir / "report";
    for (const char* file : {"fields.exr", "reference.exr", "fields.png", "reference.png", "diff.png", "report.json",
                             "report.html"})
        EXPECT_TRUE(fs::is_regular_file(dir / file)) << file;
    const Image back = haze::view::readExr((dir / "fields.exr").string());
    EXPECT_EQ(back.layers.size(), 4u);
    const std::string diffPng = haze::test::readTextFile(dir / "diff.png");
    EXPECT_EQ(bigEndian32(diffPng, 16), 32u);
    EXPECT_EQ(bigEndian32(diffPng, 20), 24u);

    const std::string json = haze::test::readTextFile(dir / "report.json");
    EXPECT_EQ(json.rfind("{\n  \"generator\": \"haze-view ", 0), 0u) << json.substr(0, 80);
    EXPECT_NE(json.find("\"verdict\": \"pass\""), std::string::npos);
    EXPECT_EQ(haze::test::validateJsonSchema(dir / "report.json", fs::path(HAZE_SOURCE_DIR) / "schemas/qa-report.schema.json",
                                             report.dir),
              "");

    // Self-contained: no external resource, every image a data URI.
    const std::string html = haze::test::readTextFile(dir / "report.html");
    EXPECT_EQ(html.find("src=\"http"), std::string::npos);
    EXPECT_EQ(html.find("<link"), std::string::npos);
    std::size_t images = 0;
    for (std::size_t at = html.find("<img"); at != std::string::npos; at = html.find("<img", at + 1)) {
        ++images;
        EXPECT_EQ(html.compare(html.find("src=\"", at), 27, "src=\"data:image/png;base64,"), 0);
    }
    EXPECT_EQ(images, 3u);
    EXPECT_NE(html.find("synthetic &lt;scene&gt; &amp; &quot;quotes&quot;.gltf"), std::string::npos);
}

TEST(QaReportTest, ChromiumScreenshotHasTheWindowSize) {
    requireChromium();
    const Report report = writeReport("screenshot", 1.02f, 0.03f, 0.15);
    const fs::path shot = report.dir / "screenshot.png";
    const auto r = runChromium(report.dir / "report" / "report.html", "--screenshot=" + haze::test::shellQuote(shot.string()),
                               report.dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    ASSERT_TRUE(fs::is_regular_file(shot)) << "no screenshot; chromium said:\n" << r.err;
    const std::string png = haze::test::readTextFile(shot);
    ASSERT_GE(png.size(), 24u);
    EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
    EXPECT_EQ(bigEndian32(png, 16), 1280u);
    EXPECT_EQ(bigEndian32(png, 20), 900u);
}

TEST(QaReportTest, ChromiumLoadsEveryImageAndShowsTheFigures) {
    requireChromium();
    for (const bool pass : {true, false}) {
        const Report report = writeReport(pass ? "dom_pass" : "dom_fail", 1.02f, 0.03f, pass ? 0.15 : 0.001);
        const auto r = runChromium(report.dir / "report" / "report.html", "--dump-dom", report.dir);
        ASSERT_EQ(r.exitCode, 0) << r.err;
        const std::string& dom = r.out;

        // The page's onload script counted the decoded images (naturalWidth > 0).
        std::smatch m;
        ASSERT_TRUE(std::regex_search(dom, m, std::regex("id=\"qa-images-loaded\"[^>]*data-loaded=\"(\\d+)\"[^>]*data-total=\"(\\d+)\"")))
            << "status element missing or onload did not run:\n"
            << dom.substr(0, 2000);
        EXPECT_EQ(m[1].str(), "3");
        EXPECT_EQ(m[2].str(), "3");
        EXPECT_NE(dom.find("3 of 3 images loaded"), std::string::npos);

        // Verdict, threshold and every figure of every layer are in the page.
        EXPECT_NE(dom.find(pass ? ">PASS<" : ">FAIL<"), std::string::npos);
        EXPECT_NE(dom.find("id=\"qa-threshold\">" + haze::view::formatFigure(report.result.threshold) + "<"), std::string::npos);
        EXPECT_NE(dom.find("id=\"qa-gate-value\">" + haze::view::formatFigure(report.result.gateValue) + "<"), std::string::npos);
        ASSERT_EQ(report.result.comparison.layers.size(), 4u);
        for (const auto& layer : report.result.comparison.layers) {
            const std::pair<const char*, double> figures[] = {
                {"rmse", layer.rmse},
                {"relative_rmse", layer.relativeRmse},
                {"mean_relative_error", layer.meanRelativeError},
                {"psnr_db", layer.psnrDb},
                {"max_abs_error", layer.maxAbsError},
            };
            for (const auto& [metric, value] : figures) {
                const std::string cell = "data-layer=\"" + layer.name + "\" data-metric=\"" + metric + "\">" +
                                         haze::view::formatFigure(value) + "</td>";
                EXPECT_NE(dom.find(cell), std::string::npos) << "missing figure " << cell;
            }
        }
    }
}

// ---- the `haze-view qa` command's argument handling (no rendering) ----

TEST(QaCommandTest, UsageAndMissingSceneExitCodes) {
    const fs::path dir = haze::test::freshTestDir("qa_cmd");
    const std::string exe = haze::test::shellQuote(HAZE_VIEW_EXE);
    const auto help = haze::test::runCommand(exe + " qa --help", dir);
    EXPECT_EQ(help.exitCode, 0);
    EXPECT_NE(help.out.find("--max-rel-error"), std::string::npos) << help.out;
    EXPECT_NE(help.out.find("0.15"), std::string::npos) << help.out; // the default is printed
    EXPECT_EQ(haze::test::runCommand(exe + " qa", dir).exitCode, 2);
    const auto missing = haze::test::runCommand(exe + " qa /nonexistent/scene.gltf --fields /nonexistent -o " +
                                                    haze::test::shellQuote((dir / "out").string()),
                                                dir);
    EXPECT_EQ(missing.exitCode, 1) << missing.err;
    EXPECT_NE(missing.err.find("/nonexistent/scene.gltf"), std::string::npos) << missing.err;
}

#ifdef HAZE_BAKE_EXE
// End to end through both tools on the example scene with a coarse bake:
// the gate's exit code follows --max-rel-error, and report.json validates.
TEST(QaCommandTest, GatesTheExampleSceneEndToEnd) {
    const fs::path dir = haze::test::freshTestDir("qa_e2e");
    const std::string scene = haze::test::shellQuote(std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf");
    const std::string fields = haze::test::shellQuote((dir / "fields").string());
    const auto bake = haze::test::runCommand(haze::test::shellQuote(HAZE_BAKE_EXE) + " " + scene + " -o " + fields +
                                                 " --shells 8 --theta 12 --phi 16 --rays 128 --threads 2 -q",
                                             dir);
    ASSERT_EQ(bake.exitCode, 0) << bake.err;
    const std::string qa = haze::test::shellQuote(HAZE_VIEW_EXE) + " qa " + scene + " --fields " + fields +
                           " -W 40 -H 30 --spp 4 --planes 16 -j 2 -q -o ";
    const auto pass = haze::test::runCommand(qa + haze::test::shellQuote((dir / "pass").string()) + " --max-rel-error 100", dir);
    EXPECT_EQ(pass.exitCode, 0) << pass.out << pass.err;
    EXPECT_EQ(haze::test::validateJsonSchema(dir / "pass" / "report.json",
                                             fs::path(HAZE_SOURCE_DIR) / "schemas/qa-report.schema.json", dir),
              "");
    const auto fail = haze::test::runCommand(qa + haze::test::shellQuote((dir / "fail").string()) + " --max-rel-error 1e-9", dir);
    EXPECT_EQ(fail.exitCode, 1) << fail.out << fail.err;
    EXPECT_NE(fail.out.find("FAIL: relative RMSE of \"airlight\""), std::string::npos) << fail.out;
    EXPECT_NE(haze::test::readTextFile(dir / "fail" / "report.json").find("\"verdict\": \"fail\""), std::string::npos);
}
#endif
