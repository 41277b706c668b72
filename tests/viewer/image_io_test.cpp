// Image layers, EXR and PNG files (viewer/src/image_io.cpp).

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include <unistd.h>

#include "haze/format/error.h"
#include "haze/view/image.h"

namespace fs = std::filesystem;
using haze::view::Image;
using haze::view::Layer;

namespace {

fs::path freshDir(const std::string& name) {
    const fs::path dir = fs::temp_directory_path() / ("haze_image_io_test_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
}

/// 5x3 image: RGB "airlight" and "combined", one-channel "depth" (with +inf).
Image makeImage() {
    Image image;
    image.width = 5;
    image.height = 3;
    Layer& airlight = image.addLayer("airlight", 3);
    for (std::size_t i = 0; i < airlight.pixels.size(); ++i) airlight.pixels[i] = 0.001f * float(i * i) + 1e-7f;
    Layer& combined = image.addLayer("combined", 3);
    for (std::size_t i = 0; i < combined.pixels.size(); ++i) combined.pixels[i] = 100.0f / float(i + 1);
    Layer& depth = image.addLayer("depth", 1);
    for (std::size_t i = 0; i < depth.pixels.size(); ++i) depth.pixels[i] = 1.5f + float(i);
    depth.pixels[7] = std::numeric_limits<float>::infinity(); // ray left the scene
    return image;
}

std::string readBytes(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

std::uint32_t bigEndian32(const std::string& bytes, std::size_t offset) {
    return std::uint32_t((unsigned char)bytes[offset]) << 24 | std::uint32_t((unsigned char)bytes[offset + 1]) << 16 |
           std::uint32_t((unsigned char)bytes[offset + 2]) << 8 | std::uint32_t((unsigned char)bytes[offset + 3]);
}

} // namespace

TEST(ImageTest, FindAndAddLayer) {
    Image image;
    image.width = 4;
    image.height = 2;
    Layer& layer = image.addLayer("depth", 1);
    EXPECT_EQ(layer.pixels.size(), 8u);
    EXPECT_EQ(image.find("depth"), &image.layers[0]);
    EXPECT_EQ(image.find("nope"), nullptr);
    const Image& constImage = image;
    EXPECT_EQ(constImage.find("depth")->channels, 1);
}

TEST(ImageIoTest, FloatRoundTripIsExactForEveryLayer) {
    const fs::path dir = freshDir("float");
    const Image image = makeImage();
    const std::string path = (dir / "multi.exr").string();
    haze::view::writeExr(image, path, false);
    const Image back = haze::view::readExr(path);
    ASSERT_EQ(back.width, 5);
    ASSERT_EQ(back.height, 3);
    ASSERT_EQ(back.layers.size(), 3u);
    for (const Layer& layer : image.layers) {
        const Layer* read = back.find(layer.name);
        ASSERT_NE(read, nullptr) << layer.name;
        EXPECT_EQ(read->channels, layer.channels) << layer.name;
        ASSERT_EQ(read->pixels.size(), layer.pixels.size());
        for (std::size_t i = 0; i < layer.pixels.size(); ++i)
            EXPECT_EQ(read->pixels[i], layer.pixels[i]) << layer.name << " float " << i;
    }
    // No temporary left beside the file.
    int files = 0;
    for (const auto& entry : fs::directory_iterator(dir)) files += entry.is_regular_file();
    EXPECT_EQ(files, 1);
}

TEST(ImageIoTest, HalfRoundTripWithinHalfPrecision) {
    const fs::path dir = freshDir("half");
    const Image image = makeImage();
    const std::string path = (dir / "half.exr").string();
    haze::view::writeExr(image, path, true);
    const Image back = haze::view::readExr(path);
    ASSERT_EQ(back.layers.size(), 3u);
    for (const Layer& layer : image.layers) {
        const Layer* read = back.find(layer.name);
        ASSERT_NE(read, nullptr);
        for (std::size_t i = 0; i < layer.pixels.size(); ++i) {
            const float expected = layer.pixels[i], actual = read->pixels[i];
            if (std::isinf(expected)) {
                EXPECT_EQ(actual, expected);
                continue;
            }
            // half: 11-bit significand (relative error ≤ 2^-11) in the normal
            // range, absolute 2^-24 steps below 2^-14.
            const float tolerance = std::max(std::abs(expected) * 4.9e-4f, 6e-8f);
            EXPECT_NEAR(actual, expected, tolerance) << layer.name << " float " << i;
        }
    }
}

TEST(ImageIoTest, BareRgbBecomesTheUnnamedLayer) {
    const fs::path dir = freshDir("bare");
    Image image;
    image.width = 2;
    image.height = 2;
    Layer& rgb = image.addLayer("", 3);
    for (std::size_t i = 0; i < rgb.pixels.size(); ++i) rgb.pixels[i] = float(i);
    const std::string path = (dir / "bare.exr").string();
    haze::view::writeExr(image, path);
    const Image back = haze::view::readExr(path);
    ASSERT_EQ(back.layers.size(), 1u);
    EXPECT_EQ(back.layers[0].name, "");
    EXPECT_EQ(back.layers[0].channels, 3);
    EXPECT_EQ(back.layers[0].pixels, rgb.pixels); // R, G, B order kept
}

TEST(ImageIoTest, GarbageFileIsAnErrorNamingThePath) {
    const fs::path dir = freshDir("garbage");
    const std::string path = (dir / "garbage.exr").string();
    std::ofstream(path) << "this is not an OpenEXR file, just some text\n";
    try {
        haze::view::readExr(path);
        FAIL() << "expected haze::Error";
    } catch (const haze::Error& e) {
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
}

TEST(ImageIoTest, TruncatedFileIsAnError) {
    const fs::path dir = freshDir("truncated");
    Image image;
    image.width = 64;
    image.height = 64;
    Layer& rgb = image.addLayer("combined", 3);
    // Noise-like content so the pixel data does not compress to nothing.
    std::uint32_t state = 12345;
    for (float& v : rgb.pixels) {
        state = state * 1664525u + 1013904223u;
        v = float(state >> 8) / float(1 << 24);
    }
    const std::string full = (dir / "full.exr").string();
    haze::view::writeExr(image, full);
    const std::string bytes = readBytes(full);
    ASSERT_GT(bytes.size(), 2000u);
    const std::string path = (dir / "truncated.exr").string();
    std::ofstream(path, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size() * 2 / 3));
    try {
        haze::view::readExr(path);
        FAIL() << "expected haze::Error for a truncated file";
    } catch (const haze::Error& e) {
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
}

TEST(ImageIoTest, MissingFileIsAnError) {
    try {
        haze::view::readExr("/nonexistent/haze/image.exr");
        FAIL() << "expected haze::Error";
    } catch (const haze::Error& e) {
        EXPECT_NE(std::string(e.what()).find("/nonexistent/haze/image.exr: cannot read EXR: no such file"),
                  std::string::npos)
            << e.what();
    }
}

TEST(ImageIoTest, WriteRejectsInconsistentLayers) {
    const fs::path dir = freshDir("reject");
    Image image;
    image.width = 3;
    image.height = 3;
    image.addLayer("airlight", 3).pixels.pop_back(); // one float short
    EXPECT_THROW(haze::view::writeExr(image, (dir / "bad.exr").string()), haze::Error);
    EXPECT_FALSE(fs::exists(dir / "bad.exr"));
    EXPECT_THROW(haze::view::writeExr(makeImage(), "/nonexistent/haze/out.exr"), haze::Error);
}

TEST(ImageIoTest, PngHasSignatureAndDimensions) {
    const fs::path dir = freshDir("png");
    Image image = makeImage();
    const std::string path = (dir / "preview.png").string();
    haze::view::writePng(*image.find("combined"), image.width, image.height, -3.0, path);
    const std::string bytes = readBytes(path);
    ASSERT_GE(bytes.size(), 33u);
    EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
    EXPECT_EQ(bigEndian32(bytes, 8), 13u); // IHDR length
    EXPECT_EQ(bytes.substr(12, 4), "IHDR");
    EXPECT_EQ(bigEndian32(bytes, 16), 5u); // width
    EXPECT_EQ(bigEndian32(bytes, 20), 3u); // height
    EXPECT_EQ((unsigned char)bytes[24], 8);  // bit depth
    EXPECT_EQ((unsigned char)bytes[25], 2);  // colour type RGB
    EXPECT_EQ(bytes.substr(bytes.size() - 8, 4), "IEND");

    // A one-channel layer (depth) becomes grey.
    const std::string grey = (dir / "depth.png").string();
    haze::view::writePng(*image.find("depth"), image.width, image.height, -4.0, grey);
    EXPECT_EQ(bigEndian32(readBytes(grey), 16), 5u);

    // Wrong size: error naming the file, nothing written.
    const std::string bad = (dir / "bad.png").string();
    EXPECT_THROW(haze::view::writePng(*image.find("combined"), 4, 3, 0.0, bad), haze::Error);
    EXPECT_FALSE(fs::exists(bad));
}
