#pragma once
// Fixture helpers for the scene-library tests: a temp directory, a tiny glTF
// writer (JSON + one binary buffer, as .gltf with a base64 data URI or as
// .glb) and a minimal PNG encoder (zlib "stored" blocks, no compression).

#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "haze/format/error.h"
#include "haze/scene/scene.h"

namespace haze::scene::test {

inline std::filesystem::path tempDir() {
    static const std::filesystem::path dir = [] {
        auto d = std::filesystem::temp_directory_path() / ("haze_scene_test_" + std::to_string(::getpid()));
        std::filesystem::create_directories(d);
        return d;
    }();
    return dir;
}

inline std::string writeFile(const std::string& name, const std::string& bytes) {
    const auto path = tempDir() / name;
    std::ofstream out(path, std::ios::binary);
    out.write(bytes.data(), std::streamsize(bytes.size()));
    return path.string();
}

inline std::string base64(const std::vector<std::uint8_t>& data) {
    static const char* kChars = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    for (std::size_t i = 0; i < data.size(); i += 3) {
        const std::uint32_t b0 = data[i], b1 = i + 1 < data.size() ? data[i + 1] : 0,
                            b2 = i + 2 < data.size() ? data[i + 2] : 0;
        const std::uint32_t v = (b0 << 16) | (b1 << 8) | b2;
        out += kChars[(v >> 18) & 63];
        out += kChars[(v >> 12) & 63];
        out += i + 1 < data.size() ? kChars[(v >> 6) & 63] : '=';
        out += i + 2 < data.size() ? kChars[v & 63] : '=';
    }
    return out;
}

/// The message of the haze::Error that `f` throws ("" and a test failure if none).
template <class F>
std::string errorOf(F&& f) {
    try {
        f();
    } catch (const haze::Error& e) {
        return e.what();
    } catch (const std::exception& e) {
        ADD_FAILURE() << "not a haze::Error: " << e.what();
        return e.what();
    }
    ADD_FAILURE() << "no exception thrown";
    return "";
}

/// Collects warnings passed through LoadOptions.
struct WarningCollector {
    std::vector<std::string> messages;
    LoadOptions options() {
        LoadOptions o;
        o.warn = [](void* user, const std::string& m) { static_cast<WarningCollector*>(user)->messages.push_back(m); };
        o.warnUser = this;
        return o;
    }
};

/// Builds a glTF document around one binary buffer.
struct GltfBuilder {
    nlohmann::json j = {{"asset", {{"version", "2.0"}}}};
    std::vector<std::uint8_t> bin;

    int add(const char* array, nlohmann::json value) {
        j[array].push_back(std::move(value));
        return int(j[array].size()) - 1;
    }
    int addView(const void* data, std::size_t size, std::size_t stride = 0) {
        while (bin.size() % 4) bin.push_back(0);
        const std::size_t offset = bin.size();
        bin.insert(bin.end(), static_cast<const std::uint8_t*>(data), static_cast<const std::uint8_t*>(data) + size);
        nlohmann::json v = {{"buffer", 0}, {"byteOffset", offset}, {"byteLength", size}};
        if (stride) v["byteStride"] = stride;
        return add("bufferViews", v);
    }
    int addAccessor(int view, int componentType, std::size_t count, const char* type, std::size_t byteOffset = 0,
                    bool normalized = false) {
        nlohmann::json a = {{"bufferView", view}, {"componentType", componentType}, {"count", count}, {"type", type}};
        if (byteOffset) a["byteOffset"] = byteOffset;
        if (normalized) a["normalized"] = true;
        return add("accessors", a);
    }
    int addPositions(const std::vector<std::array<float, 3>>& p) {
        return addAccessor(addView(p.data(), p.size() * 12), 5126, p.size(), "VEC3");
    }
    template <class T>
    int addIndices(const std::vector<T>& idx) {
        const int type = sizeof(T) == 1 ? 5121 : sizeof(T) == 2 ? 5123 : 5125;
        return addAccessor(addView(idx.data(), idx.size() * sizeof(T)), type, idx.size(), "SCALAR");
    }
    /// A mesh with one primitive; returns the mesh index.
    int addMesh(int positions, int indices = -1, int mode = 4, int material = -1, const std::string& name = "") {
        nlohmann::json prim = {{"attributes", {{"POSITION", positions}}}, {"mode", mode}};
        if (indices >= 0) prim["indices"] = indices;
        if (material >= 0) prim["material"] = material;
        nlohmann::json mesh = {{"primitives", nlohmann::json::array({prim})}};
        if (!name.empty()) mesh["name"] = name;
        return add("meshes", mesh);
    }
    int addNode(nlohmann::json node) { return add("nodes", std::move(node)); }
    void setScene(std::vector<int> roots) { j["scenes"] = {{{"nodes", roots}}}; }

    nlohmann::json finalJson(bool embedded) const {
        nlohmann::json out = j;
        if (!bin.empty()) {
            nlohmann::json buf = {{"byteLength", bin.size()}};
            if (embedded) buf["uri"] = "data:application/octet-stream;base64," + base64(bin);
            out["buffers"] = nlohmann::json::array({buf});
        }
        return out;
    }
    std::string writeGltf(const std::string& name) const { return writeFile(name, finalJson(true).dump(1)); }
    std::string writeGlb(const std::string& name) const {
        std::string json = finalJson(false).dump();
        while (json.size() % 4) json += ' ';
        std::vector<std::uint8_t> b = bin;
        while (b.size() % 4) b.push_back(0);
        std::string out;
        auto u32 = [&](std::uint32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); };
        const std::size_t total = 12 + 8 + json.size() + (b.empty() ? 0 : 8 + b.size());
        out += "glTF";
        u32(2);
        u32(std::uint32_t(total));
        u32(std::uint32_t(json.size()));
        u32(0x4E4F534A); // JSON
        out += json;
        if (!b.empty()) {
            u32(std::uint32_t(b.size()));
            u32(0x004E4942); // BIN
            out.append(reinterpret_cast<const char*>(b.data()), b.size());
        }
        return writeFile(name, out);
    }
};

/// A unit quad in the z = 0 plane, CCW seen from +z.
inline std::vector<std::array<float, 3>> quadPositions() { return {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}}; }

// --- minimal PNG (RGB8, stored deflate blocks) ---------------------------------

inline std::uint32_t crc32(const std::uint8_t* p, std::size_t n, std::uint32_t crc = 0) {
    crc = ~crc;
    for (std::size_t i = 0; i < n; ++i) {
        crc ^= p[i];
        for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

inline std::vector<std::uint8_t> encodePngRgb8(int w, int h, const std::vector<std::uint8_t>& rgb) {
    std::vector<std::uint8_t> raw; // filter byte 0 + row
    for (int y = 0; y < h; ++y) {
        raw.push_back(0);
        raw.insert(raw.end(), rgb.begin() + y * w * 3, rgb.begin() + (y + 1) * w * 3);
    }
    std::vector<std::uint8_t> z = {0x78, 0x01, 0x01}; // zlib header, one final stored block
    const auto len = std::uint16_t(raw.size());
    z.push_back(std::uint8_t(len & 0xff));
    z.push_back(std::uint8_t(len >> 8));
    z.push_back(std::uint8_t(~len & 0xff));
    z.push_back(std::uint8_t((~len >> 8) & 0xff));
    z.insert(z.end(), raw.begin(), raw.end());
    std::uint32_t a = 1, b = 0;
    for (std::uint8_t c : raw) a = (a + c) % 65521, b = (b + a) % 65521;
    const std::uint32_t adler = (b << 16) | a;
    for (int s = 24; s >= 0; s -= 8) z.push_back(std::uint8_t(adler >> s));

    std::vector<std::uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    auto chunk = [&](const char* type, const std::vector<std::uint8_t>& data) {
        const auto n = std::uint32_t(data.size());
        for (int s = 24; s >= 0; s -= 8) png.push_back(std::uint8_t(n >> s));
        std::vector<std::uint8_t> td(type, type + 4);
        td.insert(td.end(), data.begin(), data.end());
        png.insert(png.end(), td.begin(), td.end());
        const std::uint32_t c = crc32(td.data(), td.size());
        for (int s = 24; s >= 0; s -= 8) png.push_back(std::uint8_t(c >> s));
    };
    std::vector<std::uint8_t> ihdr;
    for (int v : {w, h})
        for (int s = 24; s >= 0; s -= 8) ihdr.push_back(std::uint8_t(std::uint32_t(v) >> s));
    ihdr.insert(ihdr.end(), {8, 2, 0, 0, 0}); // 8-bit, RGB, deflate, no filter, no interlace
    chunk("IHDR", ihdr);
    chunk("IDAT", z);
    chunk("IEND", {});
    return png;
}

inline double srgbToLinear(double c) { return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4); }

} // namespace haze::scene::test
