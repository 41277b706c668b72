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

// Bytes OpenEXR 3.1 reads for the value of an attribute of a fixed-size
// type, whatever size the header declares for it; 0 for other types.
std::size_t fixedValueBytes(const std::string& type) {
    static const std::map<std::string, std::size_t> sizes = {
        {"box2i", 16},   {"box2f", 16}, {"chromaticities", 32}, {"compression", 1}, {"deepImageState", 1},
        {"double", 8},   {"envmap", 1}, {"float", 4},           {"int", 4},         {"keycode", 28},
        {"lineOrder", 1}, {"m33f", 36}, {"m33d", 72},           {"m44f", 64},       {"m44d", 128},
        {"rational", 8}, {"tiledesc", 9}, {"timecode", 8},      {"v2i", 8},         {"v2f", 8},
        {"v2d", 16},     {"v3i", 12},   {"v3f", 12},            {"v3d", 24}};
    const auto found = sizes.find(type);
    return found == sizes.end() ? 0 : found->second;
}

std::uint32_t littleEndian32(const unsigned char* bytes) {
    return std::uint32_t(bytes[0]) | std::uint32_t(bytes[1]) << 8 | std::uint32_t(bytes[2]) << 16 |
           std::uint32_t(bytes[3]) << 24;
}

// Why an attribute's value does not fill exactly the bytes its header
// declares, as OpenEXR 3.1 would read it; empty when it does. OpenEXR reads
// a known type's value by its own layout and then carries on from wherever
// that left the stream, so a value shorter or longer than its declared size
// puts OpenEXR's reading of the rest of the header out of step with the
// declared sizes checked here (a fuzzed channel list made it read a 1.9 GB
// "attribute" out of the middle of another one). Requiring agreement keeps
// every later size check valid.
std::string valueDisagreement(const std::string& type, const std::vector<unsigned char>& value) {
    const std::size_t size = value.size();
    auto declares = [&](std::size_t expected) {
        return "declares " + std::to_string(size) + " bytes for a value of " + std::to_string(expected);
    };
    if (const std::size_t fixed = fixedValueBytes(type)) return size == fixed ? "" : declares(fixed);
    if (type == "chlist") {
        // Channels: a NUL-terminated name (at most 255 bytes) and 16 bytes of
        // type, linearity and sampling each; an empty name ends the list.
        std::size_t at = 0;
        for (;;) {
            const std::size_t nameStart = at;
            while (at < size && value[at] != 0 && at - nameStart < 255) ++at;
            if (at >= size || value[at] != 0) return "holds a channel list that does not end within its " + std::to_string(size) + " bytes";
            const bool last = at == nameStart;
            at += last ? 1 : 17;
            if (last) return at == size ? "" : "holds a channel list of " + std::to_string(at) + " bytes but declares " + std::to_string(size);
            if (at > size) return "holds a channel list that does not end within its " + std::to_string(size) + " bytes";
        }
    }
    if (type == "preview") {
        if (size < 8) return declares(8);
        const std::uint64_t expected = 8 + std::uint64_t(littleEndian32(&value[0])) * littleEndian32(&value[4]) * 4;
        return expected == size ? "" : "declares " + std::to_string(size) + " bytes for a preview image of " + std::to_string(expected);
    }
    if (type == "stringvector") {
        // Each string: an int32 length and that many bytes, up to the size.
        std::size_t at = 0;
        while (at < size) {
            if (size - at < 4) return "holds a string vector whose last length does not fit its " + std::to_string(size) + " bytes";
            const std::uint32_t length = littleEndian32(&value[at]);
            at += 4;
            if (length > size - at) return "holds a string of " + std::to_string(length) + " bytes beyond its " + std::to_string(size) + " bytes";
            at += length;
        }
        return "";
    }
    if (type == "floatvector") return size % 4 == 0 ? "" : "declares " + std::to_string(size) + " bytes, not a whole number of floats";
    // OpenEXR 3.1 reads an 8-byte uncompressed size and then size - 4 bytes,
    // 4 bytes more than any declared size: never in step.
    if (type == "idmanifest") return "declares " + std::to_string(size) + " bytes, but OpenEXR 3.1 reads " + std::to_string(size + 4) + " for an ID manifest";
    // string, and types OpenEXR does not know (read as opaque bytes): the
    // declared size is what is read.
    return "";
}

// Walks the header attributes (name, type, int32 size, value) of every part
// before OpenEXR sees the file, the way OpenEXR 3.1 will read them: it
// allocates an attribute of an unknown type with the size it declares (a
// 412-byte file found by tests/fuzz asked for 1.6 GB), so a size beyond the
// end of the file is refused here, naming the attribute, and so is a value
// that does not fill its declared size (see valueDisagreement).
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
    if (littleEndian32(start) != 20000630u) fail("not an OpenEXR file (bad magic number)");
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
    std::vector<unsigned char> value;
    for (int part = 0;; ++part) {
        int attributes = 0;
        for (;; ++attributes) {
            const std::string name = readName("name");
            if (name.empty()) break;
            const std::string type = readName("type");
            unsigned char sizeBytes[4];
            if (std::fread(sizeBytes, 1, 4, f) != 4) fail("truncated header (size of attribute \"" + name + "\")");
            at += 4;
            const std::int32_t size = std::int32_t(littleEndian32(sizeBytes));
            if (size < 0 || std::uintmax_t(size) > fileBytes - at)
                fail("header attribute \"" + name + "\" (" + type + ") declares " + std::to_string(size) +
                     " bytes, beyond the end of the file (" + std::to_string(fileBytes) + " bytes)");
            value.resize(std::size_t(size));
            if (size > 0 && std::fread(value.data(), 1, value.size(), f) != value.size())
                fail("truncated header (value of attribute \"" + name + "\")");
            at += std::uintmax_t(size);
            const std::string disagreement = valueDisagreement(type, value);
            if (!disagreement.empty()) fail("header attribute \"" + name + "\" (" + type + ") " + disagreement);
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
