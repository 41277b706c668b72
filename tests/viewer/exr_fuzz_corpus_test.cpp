// Seeds of the exr_reader fuzz target (tests/fuzz/corpus/exr_reader/), made
// with haze::view::writeExr, and the replay of that corpus (seeds and saved
// crash inputs) through the fuzz target's checks. HAZE_REGENERATE_CORPUS=1
// rewrites the seeds.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <filesystem>

#include "bad_input_corpus.h"
#include "fuzz/exr_reader_target.h"
#include "haze/format/error.h"
#include "haze/view/image.h"

namespace {

namespace fs = std::filesystem;
using haze::view::Image;

fs::path seedDir() { return fs::path(HAZE_SOURCE_DIR) / "tests" / "fuzz" / "corpus" / "exr_reader"; }

Image smallImage(int width, int height, bool withDepth, const std::string& rgbName) {
    Image image;
    image.width = width;
    image.height = height;
    auto& rgb = image.addLayer(rgbName, 3);
    for (std::size_t i = 0; i < rgb.pixels.size(); ++i) rgb.pixels[i] = float(0.5 + 0.5 * std::sin(0.9 * double(i)));
    if (withDepth) {
        auto& depth = image.addLayer("depth", 1);
        for (std::size_t i = 0; i < depth.pixels.size(); ++i) depth.pixels[i] = float(1 + i);
    }
    return image;
}

TEST(ExrFuzzCorpus, Seeds) {
    if (!haze::test::corpus::regenerating()) GTEST_SKIP() << "set HAZE_REGENERATE_CORPUS=1 to rewrite the exr_reader seeds";
    fs::create_directories(seedDir());
    haze::view::writeExr(smallImage(3, 2, true, "combined"), (seedDir() / "seed-combined-depth-float.exr").string());
    haze::view::writeExr(smallImage(4, 3, true, "airlight"), (seedDir() / "seed-airlight-depth-half.exr").string(), true);
    haze::view::writeExr(smallImage(2, 2, false, ""), (seedDir() / "seed-bare-rgb.exr").string());
}

TEST(ExrFuzzCorpus, Replays) {
    ASSERT_TRUE(fs::is_directory(seedDir())) << seedDir();
    int n = 0;
    for (const auto& entry : fs::directory_iterator(seedDir())) {
        SCOPED_TRACE(entry.path().string());
        EXPECT_NO_THROW(haze::fuzz::checkExrFile(entry.path().string()));
        ++n;
    }
    EXPECT_GE(n, 3);
    const Image image = haze::view::readExr((seedDir() / "seed-combined-depth-float.exr").string());
    EXPECT_EQ(image.width, 3);
    EXPECT_EQ(image.height, 2);
    EXPECT_NE(image.find("depth"), nullptr);
}

/// Reads `bytes` (a whole EXR file) at `path` and returns readExr's error.
std::string readErrorOf(const std::string& path, const std::string& bytes) {
    std::ofstream(path, std::ios::binary | std::ios::trunc).write(bytes.data(), std::streamsize(bytes.size()));
    try {
        haze::view::readExr(path);
    } catch (const haze::Error& e) {
        return e.what();
    }
    return "(no error)";
}

/// A tiny EXR whose header claims a 2^20 × 64 data window (768 MiB of floats
/// for its three channels) is refused before anything is allocated for it.
/// (64 rows keep the claimed line-offset table inside the file, so OpenEXR
/// itself opens it.)
TEST(ExrReader, HugeDataWindowIsRefusedBeforeAllocating) {
    const fs::path dir = fs::path(HAZE_BINARY_DIR) / "test-tmp" / "exr-huge-window";
    fs::create_directories(dir);
    const std::string path = (dir / "huge.exr").string();
    haze::view::writeExr(smallImage(3, 2, false, "combined"), path);
    std::string bytes = haze::test::corpus::slurp(path);
    // dataWindow is a box2i: name, type, size 16, then xMin yMin xMax yMax (int32 LE).
    const std::string key = std::string("dataWindow") + '\0' + "box2i" + '\0';
    const std::size_t at = bytes.find(key);
    ASSERT_NE(at, std::string::npos);
    const std::int32_t box[4] = {0, 0, (1 << 20) - 1, 63};
    std::memcpy(&bytes[at + key.size() + 4], box, sizeof box);
    const std::string message = readErrorOf(path, bytes);
    const std::string expected = path + ": part 0: data window 1048576x64 with 3 channels needs 768 MiB, "
                                        "implausible for a file of " + std::to_string(bytes.size()) + " bytes";
    EXPECT_NE(message.find(expected), std::string::npos) << "expected: " << expected << "\n  actual:   " << message;
}

/// OpenEXR reads a known type's value by its own layout, not by the size the
/// header declares, and then carries on from where that left it; a value
/// that does not fill its declared size is refused by name, because past it
/// OpenEXR and the size checks above would read different attributes (the
/// fuzzer's 386-byte input, a channel list one byte longer than declared,
/// made OpenEXR allocate 1.9 GB for a "value" read out of the next
/// attribute's bytes).
TEST(ExrReader, ValueThatDoesNotFillItsDeclaredSizeIsRefused) {
    const fs::path dir = fs::path(HAZE_BINARY_DIR) / "test-tmp" / "exr-value-size";
    fs::create_directories(dir);
    const std::string path = (dir / "value.exr").string();
    haze::view::writeExr(smallImage(3, 2, false, "combined"), path);
    const std::string good = haze::test::corpus::slurp(path);
    ASSERT_NO_THROW(haze::view::readExr(path));

    // The channel list one byte shorter than its channels and terminator.
    {
        std::string bytes = good;
        const std::string key = std::string("channels") + '\0' + "chlist" + '\0';
        const std::size_t at = bytes.find(key);
        ASSERT_NE(at, std::string::npos);
        std::int32_t size = 0;
        std::memcpy(&size, &bytes[at + key.size()], sizeof size);
        const std::int32_t shorter = size - 1;
        std::memcpy(&bytes[at + key.size()], &shorter, sizeof shorter);
        EXPECT_EQ(readErrorOf(path, bytes), path + ": cannot read EXR: header attribute \"channels\" (chlist) holds a "
                                                   "channel list that does not end within its " +
                                                   std::to_string(shorter) + " bytes");
    }
    // A box2i (always 16 bytes to OpenEXR) declared as 12 bytes.
    {
        std::string bytes = good;
        const std::string key = std::string("dataWindow") + '\0' + "box2i" + '\0';
        const std::size_t at = bytes.find(key);
        ASSERT_NE(at, std::string::npos);
        const std::int32_t twelve = 12;
        std::memcpy(&bytes[at + key.size()], &twelve, sizeof twelve);
        EXPECT_EQ(readErrorOf(path, bytes), path + ": cannot read EXR: header attribute \"dataWindow\" (box2i) declares "
                                                   "12 bytes for a value of 16");
    }
}

/// An attribute whose declared size runs past the end of the file is refused
/// by name before OpenEXR reads it (OpenEXR 3.1 allocates the declared size
/// for attributes of unknown type: the fuzzer's 412-byte input asked for
/// 1.6 GB).
TEST(ExrReader, AttributeSizeBeyondTheFileIsRefused) {
    const fs::path dir = fs::path(HAZE_BINARY_DIR) / "test-tmp" / "exr-attribute-size";
    fs::create_directories(dir);
    const std::string path = (dir / "attribute.exr").string();
    haze::view::writeExr(smallImage(3, 2, false, "combined"), path);
    std::string bytes = haze::test::corpus::slurp(path);
    const std::string key = std::string("software") + '\0' + "string" + '\0';
    const std::size_t at = bytes.find(key);
    ASSERT_NE(at, std::string::npos);
    const std::int32_t size = 0x61687a65; // what the fuzzer's bit flip made of it, about 1.6 GB
    std::memcpy(&bytes[at + key.size()], &size, sizeof size);
    const std::string message = readErrorOf(path, bytes);
    const std::string expected = path + ": cannot read EXR: header attribute \"software\" (string) declares " +
                                 std::to_string(size) + " bytes, beyond the end of the file (" +
                                 std::to_string(bytes.size()) + " bytes)";
    EXPECT_EQ(message, expected);
}

} // namespace
