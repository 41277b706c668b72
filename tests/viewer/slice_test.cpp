// Shell slices of a field asset (viewer/src/slice.cpp) and `haze-view slice`.

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "haze/format/error.h"
#include "haze/format/field.h"
#include "haze/format/field_io.h"
#include "haze/view/image.h"
#include "haze/view/slice.h"
#include "viewer_test_util.h"

namespace fs = std::filesystem;
using haze::Field;
using haze::view::Image;
using haze::view::SliceOptions;

namespace {

constexpr double kY0 = 0.28209479177387814; // 1/(2√π)
constexpr double kC1 = 0.4886025119029199;  // √(3/4π)

/// A known coefficient for (shell i, polar j, azimuth k, channel c, index n).
float knownCoefficient(int i, int j, int k, int c, int n) {
    return float(1 + i + 10 * j + 100 * k + 1000 * c) * (n == 0 ? 1.0f : 0.25f * float(n));
}

/// An order-2 (N = 4) field with 3 shells, 4 polar rows and 6 azimuths.
Field makeField(haze::FieldKind kind) {
    Field field;
    field.kind = kind;
    field.shOrder = 2;
    field.layout = haze::test::shellLayout(haze::Vec3(0.5, 1, -2), 0.4, 3, 4, 6, 0.5, 4);
    field.metadata.generator = "slice_test";
    field.metadata.nodeName = "Lamp";
    field.metadata.sourceMeshHash = "0123456789abcdef";
    field.metadata.sigmaT = kind == haze::FieldKind::SourceRadiance ? 0.1 : 0.0;
    field.allocate();
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 4; ++j)
            for (int k = 0; k < 6; ++k)
                for (int c = 0; c < field.channelCount(); ++c)
                    for (int n = 0; n < 4; ++n) field.sample(i, j, k)[c * 4 + n] = knownCoefficient(i, j, k, c, n);
    return field;
}

std::string exe() { return haze::test::shellQuote(HAZE_VIEW_EXE); }

} // namespace

TEST(SliceTest, DcTermIsCoefficientZeroTimesY0) {
    const fs::path dir = haze::test::freshTestDir("slice_dc");
    const std::string path = (dir / "Lamp.srf.vdb").string();
    haze::writeField(makeField(haze::FieldKind::SourceRadiance), path);
    const Field field = haze::readField(path);

    SliceOptions options;
    options.shell = 2;
    const Image image = haze::view::sliceShell(field, options, path);
    ASSERT_EQ(image.width, 6);  // nPhi
    ASSERT_EQ(image.height, 4); // nTheta
    ASSERT_EQ(image.layers.size(), 1u);
    EXPECT_EQ(image.layers[0].name, "dc");
    ASSERT_EQ(image.layers[0].channels, 3);
    for (int j = 0; j < 4; ++j)
        for (int k = 0; k < 6; ++k)
            for (int c = 0; c < 3; ++c) {
                const double expected = knownCoefficient(2, j, k, c, 0) * kY0;
                EXPECT_NEAR(image.layers[0].pixels[std::size_t((j * 6 + k) * 3 + c)], expected, 1e-6 * expected)
                    << "row " << j << " column " << k << " channel " << c;
            }
}

TEST(SliceTest, ReconstructionTowardADirection) {
    const Field field = makeField(haze::FieldKind::ObjectOcclusion);
    SliceOptions options;
    options.shell = 1;
    options.direction = haze::Vec3{0, 0, 2}; // normalised to +z
    const Image image = haze::view::sliceShell(field, options, "table.oof.vdb");
    ASSERT_EQ(image.layers.at(0).name, "reconstruction");
    ASSERT_EQ(image.layers.at(0).channels, 1);
    // At +z: y0 = 1/(2√π), y1 = −c1·y = 0, y2 = c1·z = c1, y3 = −c1·x = 0.
    for (int j = 0; j < 4; ++j)
        for (int k = 0; k < 6; ++k) {
            const double expected = knownCoefficient(1, j, k, 0, 0) * kY0 + knownCoefficient(1, j, k, 0, 2) * kC1;
            EXPECT_NEAR(image.layers[0].pixels[std::size_t(j * 6 + k)], expected, 1e-5 * expected);
        }

    options.direction = haze::Vec3{1, -1, 0}; // x = 1/√2, y = −1/√2
    const Image diagonal = haze::view::sliceShell(field, options, "table.oof.vdb");
    const double s = 1 / std::sqrt(2.0);
    const double expected = knownCoefficient(1, 3, 5, 0, 0) * kY0 + knownCoefficient(1, 3, 5, 0, 1) * (kC1 * s) +
                            knownCoefficient(1, 3, 5, 0, 3) * (-kC1 * s);
    EXPECT_NEAR(diagonal.layers[0].pixels[3 * 6 + 5], expected, 1e-5 * std::abs(expected));
}

TEST(SliceTest, ErrorsNameTheFileAndTheValidRange) {
    const Field field = makeField(haze::FieldKind::SourceRadiance);
    SliceOptions options;
    options.shell = 3;
    try {
        haze::view::sliceShell(field, options, "Lamp.srf.vdb");
        FAIL() << "expected haze::Error";
    } catch (const haze::Error& e) {
        EXPECT_STREQ(e.what(), "Lamp.srf.vdb: shell 3 out of range (the field has 3 shells: 0 to 2)");
    }
    options.shell = -1;
    EXPECT_THROW(haze::view::sliceShell(field, options, "Lamp.srf.vdb"), haze::Error);
    options.shell = 0;
    options.direction = haze::Vec3{0, 0, 0};
    EXPECT_THROW(haze::view::sliceShell(field, options, "Lamp.srf.vdb"), haze::Error);

    Image image;
    image.width = image.height = 1;
    image.addLayer("dc", 3);
    EXPECT_THROW(haze::view::writeSliceImage(image, "/tmp/slice.tiff"), haze::Error);
}

TEST(SliceCommandTest, WritesExrAndPngAndRejectsABadShell) {
    const fs::path dir = haze::test::freshTestDir("slice_cmd");
    const std::string asset = (dir / "Lamp.srf.vdb").string();
    haze::writeField(makeField(haze::FieldKind::SourceRadiance), asset);

    const fs::path exr = dir / "shell1.exr";
    const auto r = haze::test::runCommand(exe() + " slice " + haze::test::shellQuote(asset) + " --shell 1 --dir 0,1,0 -o " +
                                              haze::test::shellQuote(exr.string()),
                                          dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const Image image = haze::view::readExr(exr.string());
    EXPECT_EQ(image.width, 6);
    EXPECT_EQ(image.height, 4);
    ASSERT_NE(image.find("reconstruction"), nullptr);
    // At +y: y1 = −c1, the rest of band 1 vanishes.
    const double expected = knownCoefficient(1, 0, 0, 0, 0) * kY0 - knownCoefficient(1, 0, 0, 0, 1) * kC1;
    EXPECT_NEAR(image.find("reconstruction")->pixels[0], expected, 1e-5 * std::abs(expected));

    const fs::path png = dir / "shell0.png";
    const auto p = haze::test::runCommand(exe() + " slice " + haze::test::shellQuote(asset) + " -k 0 -e -12 -o " +
                                              haze::test::shellQuote(png.string()),
                                          dir);
    ASSERT_EQ(p.exitCode, 0) << p.err;
    EXPECT_EQ(haze::test::readTextFile(png).substr(1, 3), "PNG");

    const auto bad = haze::test::runCommand(exe() + " slice " + haze::test::shellQuote(asset) + " --shell 7 -o " +
                                                haze::test::shellQuote((dir / "x.exr").string()),
                                            dir);
    EXPECT_EQ(bad.exitCode, 1);
    EXPECT_NE(bad.err.find(asset + ": shell 7 out of range (the field has 3 shells: 0 to 2)"), std::string::npos) << bad.err;

    const auto usage = haze::test::runCommand(exe() + " slice " + haze::test::shellQuote(asset) + " --dir 1,2 -o x.exr", dir);
    EXPECT_EQ(usage.exitCode, 2) << usage.err;
}
