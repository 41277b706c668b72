// Image layers and their files: the one translation unit that includes
// OpenEXR (and libpng). Every third-party error is caught here and rethrown
// as haze::Error naming the path.

#include "haze/view/image.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csetjmp>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <png.h>

#include <Imath/half.h>

#include <OpenEXR/IexBaseExc.h>
#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputPart.h>
#include <OpenEXR/ImfMultiPartInputFile.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfPartType.h>
#include <OpenEXR/ImfStringAttribute.h>

#include "haze/format/atomic_file.h"
#include "haze/format/error.h"
#include "haze/format/version.h"

namespace haze::view {

const Layer* Image::find(const std::string& name) const {
    for (const Layer& layer : layers)
        if (layer.name == name) return &layer;
    return nullptr;
}

Layer* Image::find(const std::string& name) {
    for (Layer& layer : layers)
        if (layer.name == name) return &layer;
    return nullptr;
}

Layer& Image::addLayer(const std::string& name, int channels) {
    Layer& layer = layers.emplace_back();
    layer.name = name;
    layer.channels = channels;
    layer.pixels.assign(std::size_t(std::max(width, 0)) * std::size_t(std::max(height, 0)) * std::size_t(channels), 0.0f);
    return layer;
}

namespace {

/// EXR channel suffixes of a layer with `channels` components, in storage order.
std::vector<std::string> channelSuffixes(const Layer& layer, const std::string& path) {
    switch (layer.channels) {
    case 1: return {"Z"};
    case 3: return {"R", "G", "B"};
    case 4: return {"R", "G", "B", "A"};
    default:
        throw Error(path + ": layer \"" + layer.name + "\" has " + std::to_string(layer.channels) +
                    " channels; EXR output supports 1 (Z), 3 (RGB) or 4 (RGBA)");
    }
}

std::string channelName(const std::string& layer, const std::string& suffix) {
    return layer.empty() ? suffix : layer + "." + suffix;
}

void checkImage(const Image& image, const std::string& path) {
    if (image.width <= 0 || image.height <= 0)
        throw Error(path + ": cannot write an empty image (" + std::to_string(image.width) + "x" +
                    std::to_string(image.height) + ")");
    if (image.layers.empty()) throw Error(path + ": cannot write an image without layers");
    std::map<std::string, int> seen;
    for (const Layer& layer : image.layers) {
        if (seen[layer.name]++)
            throw Error(path + ": duplicate layer name \"" + layer.name + "\"");
        const std::size_t expected = std::size_t(image.width) * std::size_t(image.height) * std::size_t(std::max(layer.channels, 0));
        if (layer.channels <= 0 || layer.pixels.size() != expected)
            throw Error(path + ": layer \"" + layer.name + "\" holds " + std::to_string(layer.pixels.size()) +
                        " floats, expected " + std::to_string(expected) + " (" + std::to_string(image.width) + "x" +
                        std::to_string(image.height) + "x" + std::to_string(layer.channels) + ")");
    }
}

/// One EXR channel that will be copied into component `component` of a layer.
struct ChannelSlot {
    std::string exrName;
    int component = 0;
};

/// Orders the components of one layer: R, G, B, A first (in that order), then
/// the rest alphabetically, as EXR stores them. "Y" alone and "Z" alone are
/// one-channel layers.
int componentRank(const std::string& suffix) {
    static const char* const kOrder[] = {"R", "G", "B", "A"};
    for (int i = 0; i < 4; ++i)
        if (suffix == kOrder[i]) return i;
    return 4;
}

/// Largest ratio of decoded float bytes to file bytes a real EXR reaches:
/// zlib tops out near 1032:1 on constant data, and half channels double on
/// decoding. A header claiming more is corrupted or hostile, and is refused
/// before anything is allocated for it.
constexpr std::uintmax_t kMaxDecodedBytesPerFileByte = 4096;
constexpr std::uintmax_t kDecodedBytesAlwaysAllowed = std::uintmax_t(64) << 20;

void readPart(Imf::MultiPartInputFile& file, int partIndex, Image& image, const std::string& path,
              std::uintmax_t fileBytes) {
    const Imf::Header& header = file.header(partIndex);
    if (header.hasType() && Imf::isDeepData(header.type()))
        throw Error(path + ": part " + std::to_string(partIndex) + " holds deep data, which is not supported");
    const Imath::Box2i window = header.dataWindow();
    const long long width = (long long)window.max.x - window.min.x + 1;
    const long long height = (long long)window.max.y - window.min.y + 1;
    if (width <= 0 || height <= 0 || width > (1 << 20) || height > (1 << 20) || width * height > (1ll << 31))
        throw Error(path + ": unsupported data window " + std::to_string(width) + "x" + std::to_string(height));
    if (image.layers.empty()) {
        image.width = int(width);
        image.height = int(height);
    } else if (image.width != width || image.height != height) {
        throw Error(path + ": part " + std::to_string(partIndex) + " is " + std::to_string(width) + "x" +
                    std::to_string(height) + ", part 0 is " + std::to_string(image.width) + "x" +
                    std::to_string(image.height));
    }
    const std::string partName = header.hasName() ? header.name() : std::string();

    // Group channels into layers by the prefix before the last '.'. The
    // ChannelList iterators are not random access (std::distance misbehaves),
    // so walk them with a plain loop.
    std::map<std::string, std::vector<std::string>> groups; // layer -> suffixes
    std::map<std::string, std::string> exrNames;            // layer + '\0' + suffix -> channel
    std::vector<std::string> layerOrder;
    const Imf::ChannelList& channels = header.channels();
    for (Imf::ChannelList::ConstIterator it = channels.begin(); it != channels.end(); ++it) {
        const std::string name = it.name();
        if (it.channel().xSampling != 1 || it.channel().ySampling != 1)
            throw Error(path + ": channel \"" + name + "\" is subsampled, which is not supported");
        const std::size_t dot = name.rfind('.');
        std::string layer = dot == std::string::npos ? std::string() : name.substr(0, dot);
        const std::string suffix = dot == std::string::npos ? name : name.substr(dot + 1);
        // In a multi-part file a part's bare channels belong to the part's name.
        if (layer.empty() && file.parts() > 1) layer = partName;
        if (!groups.count(layer)) layerOrder.push_back(layer);
        groups[layer].push_back(suffix);
        exrNames[layer + '\0' + suffix] = name;
    }
    if (groups.empty()) throw Error(path + ": part " + std::to_string(partIndex) + " has no channels");
    std::uintmax_t channelCount = 0;
    for (const auto& group : groups) channelCount += group.second.size();
    const std::uintmax_t decodedBytes = std::uintmax_t(width) * std::uintmax_t(height) * channelCount * sizeof(float);
    if (decodedBytes > kDecodedBytesAlwaysAllowed && decodedBytes / kMaxDecodedBytesPerFileByte > fileBytes)
        throw Error(path + ": part " + std::to_string(partIndex) + ": data window " + std::to_string(width) + "x" +
                    std::to_string(height) + " with " + std::to_string(channelCount) + " channels needs " +
                    std::to_string(decodedBytes >> 20) + " MiB, implausible for a file of " + std::to_string(fileBytes) +
                    " bytes (corrupted header?)");

    // Layers are listed in their order of first appearance (EXR sorts
    // channels, so that is alphabetical).
    // Add every layer first: addLayer() may reallocate image.layers, and the
    // slices point into the layers' pixels.
    std::vector<std::vector<std::string>> sortedSuffixes;
    const std::size_t firstNewLayer = image.layers.size();
    for (const std::string& layerName : layerOrder) {
        if (image.find(layerName))
            throw Error(path + ": layer \"" + layerName + "\" appears in more than one part");
        std::vector<std::string> suffixes = groups[layerName];
        std::stable_sort(suffixes.begin(), suffixes.end(), [](const std::string& a, const std::string& b) {
            return componentRank(a) < componentRank(b);
        });
        image.addLayer(layerName, int(suffixes.size()));
        sortedSuffixes.push_back(std::move(suffixes));
    }
    Imf::FrameBuffer frameBuffer;
    for (std::size_t l = firstNewLayer; l < image.layers.size(); ++l) {
        Layer& layer = image.layers[l];
        const std::vector<std::string>& suffixes = sortedSuffixes[l - firstNewLayer];
        const std::size_t xStride = sizeof(float) * std::size_t(layer.channels);
        const std::size_t yStride = xStride * std::size_t(image.width);
        for (int c = 0; c < layer.channels; ++c) {
            const std::string& exrName = exrNames[layer.name + '\0' + suffixes[std::size_t(c)]];
            frameBuffer.insert(exrName, Imf::Slice::Make(Imf::FLOAT, layer.pixels.data() + c, window, xStride, yStride));
        }
    }
    Imf::InputPart part(file, partIndex);
    if (!part.isComplete())
        throw Error(path + ": part " + std::to_string(partIndex) + " is incomplete (truncated file?)");
    part.setFrameBuffer(frameBuffer);
    part.readPixels(window.min.y, window.max.y);
}

} // namespace

void writeExr(const Image& image, const std::string& path, bool half) {
    checkImage(image, path);
    try {
        writeFileAtomically(path, [&](const std::string& temporaryPath) {
            Imf::Header header(image.width, image.height);
            header.compression() = Imf::ZIP_COMPRESSION; // lossless, and half/float data compresses well
            header.insert("software", Imf::StringAttribute(std::string("haze-view ") + kHazeVersion));
            // OpenEXR does not convert on write: half channels need half slices.
            std::vector<std::vector<Imath::half>> halfPixels(half ? image.layers.size() : 0);
            Imf::FrameBuffer frameBuffer;
            for (std::size_t l = 0; l < image.layers.size(); ++l) {
                const Layer& layer = image.layers[l];
                const std::vector<std::string> suffixes = channelSuffixes(layer, path);
                const char* base = reinterpret_cast<const char*>(layer.pixels.data());
                std::size_t valueSize = sizeof(float);
                if (half) {
                    halfPixels[l].assign(layer.pixels.begin(), layer.pixels.end());
                    base = reinterpret_cast<const char*>(halfPixels[l].data());
                    valueSize = sizeof(Imath::half);
                }
                const std::size_t xStride = valueSize * std::size_t(layer.channels);
                const std::size_t yStride = xStride * std::size_t(image.width);
                for (int c = 0; c < layer.channels; ++c) {
                    const std::string name = channelName(layer.name, suffixes[std::size_t(c)]);
                    header.channels().insert(name, Imf::Channel(half ? Imf::HALF : Imf::FLOAT));
                    frameBuffer.insert(name, Imf::Slice(half ? Imf::HALF : Imf::FLOAT,
                                                        const_cast<char*>(base + std::size_t(c) * valueSize), xStride,
                                                        yStride));
                }
            }
            Imf::OutputFile file(temporaryPath.c_str(), header);
            file.setFrameBuffer(frameBuffer);
            file.writePixels(image.height);
        });
    } catch (const Error&) {
        throw;
    } catch (const Iex::BaseExc& e) {
        throw Error(path + ": cannot write EXR: " + e.what());
    } catch (const std::exception& e) {
        throw Error(path + ": cannot write EXR: " + e.what());
    }
}

namespace {

// Walks the header attributes (name, type, int32 size, value) of every part
// before OpenEXR sees the file: OpenEXR 3.1 allocates an attribute of an
// unknown type with the size it declares (a 412-byte file found by
// tests/fuzz asked for 1.6 GB), so a size beyond the end of the file is
// refused here, naming the attribute.
void checkExrHeaders(const std::string& path, std::uintmax_t fileBytes) {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) throw Error(path + ": cannot read EXR: " + std::strerror(errno));
    struct Closer {
        std::FILE* f;
        ~Closer() { std::fclose(f); }
    } closer{f};
    auto fail = [&](const std::string& what) { throw Error(path + ": cannot read EXR: " + what); };
    unsigned char start[8];
    if (std::fread(start, 1, 8, f) != 8) fail("file too short for an OpenEXR header (" + std::to_string(fileBytes) + " bytes)");
    const std::uint32_t magic = std::uint32_t(start[0]) | std::uint32_t(start[1]) << 8 | std::uint32_t(start[2]) << 16 |
                                std::uint32_t(start[3]) << 24;
    if (magic != 20000630u) fail("not an OpenEXR file (bad magic number)");
    const bool multiPart = (start[5] & 0x10) != 0; // version flags, bit 12
    const std::size_t maxName = (start[5] & 0x04) ? 255 : 31; // long-names flag, bit 10
    std::uintmax_t at = 8;
    // Reads a NUL-terminated string of at most maxName bytes; empty at the
    // end of a header.
    auto readName = [&](const char* what) {
        std::string name;
        for (;;) {
            const int c = std::fgetc(f);
            if (c == EOF) fail(std::string("truncated header (in an attribute ") + what + ")");
            ++at;
            if (c == 0) return name;
            name.push_back(char(c));
            if (name.size() > maxName) fail(std::string("header attribute ") + what + " longer than " + std::to_string(maxName) + " bytes");
        }
    };
    for (int part = 0;; ++part) {
        int attributes = 0;
        for (;; ++attributes) {
            const std::string name = readName("name");
            if (name.empty()) break;
            const std::string type = readName("type");
            unsigned char sizeBytes[4];
            if (std::fread(sizeBytes, 1, 4, f) != 4) fail("truncated header (size of attribute \"" + name + "\")");
            at += 4;
            const std::int32_t size = std::int32_t(std::uint32_t(sizeBytes[0]) | std::uint32_t(sizeBytes[1]) << 8 |
                                                   std::uint32_t(sizeBytes[2]) << 16 | std::uint32_t(sizeBytes[3]) << 24);
            if (size < 0 || std::uintmax_t(size) > fileBytes - at)
                fail("header attribute \"" + name + "\" (" + type + ") declares " + std::to_string(size) +
                     " bytes, beyond the end of the file (" + std::to_string(fileBytes) + " bytes)");
            if (std::fseek(f, long(size), SEEK_CUR) != 0) fail("cannot seek in the header");
            at += std::uintmax_t(size);
        }
        // A single-part header ends at its first empty name; multi-part
        // headers end with an empty header.
        if (!multiPart || attributes == 0) break;
    }
}

} // namespace

Image readExr(const std::string& path) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec))
        throw Error(path + ": cannot read EXR: " +
                    (std::filesystem::exists(path, ec) ? "not a regular file" : "no such file"));
    Image image;
    try {
        const std::uintmax_t fileBytes = std::filesystem::file_size(path);
        checkExrHeaders(path, fileBytes);
        Imf::MultiPartInputFile file(path.c_str());
        for (int p = 0; p < file.parts(); ++p) readPart(file, p, image, path, fileBytes);
    } catch (const Error&) {
        throw;
    } catch (const Iex::BaseExc& e) {
        throw Error(path + ": cannot read EXR: " + e.what());
    } catch (const std::exception& e) {
        throw Error(path + ": cannot read EXR: " + e.what());
    }
    return image;
}

namespace {

unsigned char encodeSrgb8(double linear) {
    if (!(linear > 0)) return 0; // negatives and NaN
    if (linear >= 1) return 255;
    const double s = linear <= 0.0031308 ? 12.92 * linear : 1.055 * std::pow(linear, 1.0 / 2.4) - 0.055;
    return (unsigned char)std::lround(s * 255.0);
}

struct PngErrorState {
    std::jmp_buf jump;
    char message[256] = {0};
};

void pngError(png_structp png, png_const_charp message) {
    auto* state = static_cast<PngErrorState*>(png_get_error_ptr(png));
    std::snprintf(state->message, sizeof state->message, "%s", message ? message : "libpng error");
    std::longjmp(state->jump, 1);
}

void pngWarning(png_structp, png_const_charp) {} // libraries never print

/// Encodes 8-bit RGB rows into `file`. Only plain data on this frame, because
/// libpng reports errors by longjmp. Returns false with state.message set.
bool encodePng(std::FILE* file, const unsigned char* rgb, int width, int height, PngErrorState& state) {
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &state, pngError, pngWarning);
    if (!png) {
        std::snprintf(state.message, sizeof state.message, "png_create_write_struct failed");
        return false;
    }
    png_infop info = png_create_info_struct(png);
    if (!info) {
        png_destroy_write_struct(&png, nullptr);
        std::snprintf(state.message, sizeof state.message, "png_create_info_struct failed");
        return false;
    }
    if (setjmp(state.jump)) {
        png_destroy_write_struct(&png, &info);
        return false;
    }
    png_init_io(png, file);
    png_set_IHDR(png, info, png_uint_32(width), png_uint_32(height), 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_set_sRGB(png, info, PNG_sRGB_INTENT_PERCEPTUAL);
    png_write_info(png, info);
    for (int y = 0; y < height; ++y)
        png_write_row(png, rgb + std::size_t(y) * std::size_t(width) * 3);
    png_write_end(png, info);
    png_destroy_write_struct(&png, &info);
    return true;
}

} // namespace

void writePng(const Layer& rgb, int width, int height, double exposureEv, const std::string& path) {
    if (width <= 0 || height <= 0)
        throw Error(path + ": cannot write an empty PNG (" + std::to_string(width) + "x" + std::to_string(height) + ")");
    const std::size_t pixelCount = std::size_t(width) * std::size_t(height);
    if (rgb.channels <= 0 || rgb.pixels.size() != pixelCount * std::size_t(rgb.channels))
        throw Error(path + ": layer \"" + rgb.name + "\" holds " + std::to_string(rgb.pixels.size()) +
                    " floats, expected " + std::to_string(pixelCount * std::size_t(std::max(rgb.channels, 1))) +
                    " for " + std::to_string(width) + "x" + std::to_string(height) + "x" + std::to_string(rgb.channels));
    if (!std::isfinite(exposureEv)) throw Error(path + ": exposure must be finite");
    const double scale = std::exp2(exposureEv);
    // One-channel layers (depth, visibility) become grey; RGBA drops alpha.
    std::vector<unsigned char> bytes(pixelCount * 3);
    for (std::size_t p = 0; p < pixelCount; ++p) {
        const float* px = rgb.pixels.data() + p * std::size_t(rgb.channels);
        for (int c = 0; c < 3; ++c) {
            const float v = rgb.channels >= 3 ? px[c] : px[0];
            bytes[p * 3 + std::size_t(c)] = encodeSrgb8(double(v) * scale);
        }
    }
    writeFileAtomically(path, [&](const std::string& temporaryPath) {
        std::FILE* file = std::fopen(temporaryPath.c_str(), "wb");
        if (!file) throw Error(path + ": cannot write PNG: " + std::strerror(errno));
        PngErrorState state;
        const bool ok = encodePng(file, bytes.data(), width, height, state);
        const bool closed = std::fclose(file) == 0;
        if (!ok) throw Error(path + ": cannot write PNG: " + state.message);
        if (!closed) throw Error(path + ": cannot write PNG: " + std::strerror(errno));
    });
}

} // namespace haze::view
