#pragma once
/// \file hash.h
/// SHA-256 for content hashes recorded in assets (mesh, bake parameters) and
/// cache keys. Deterministic across platforms: feed explicit little-endian data.

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace haze {

class Sha256 {
public:
    Sha256();
    void update(const void* data, std::size_t size);
    void update(std::string_view text) { update(text.data(), text.size()); }
    /// Appends the little-endian bytes of a value (portable across hosts).
    void updateU32(std::uint32_t v);
    void updateU64(std::uint64_t v);
    void updateF64(double v);
    std::array<std::uint8_t, 32> digest();
    /// Lower-case hex of digest().
    std::string hexDigest();

private:
    void compress(const std::uint8_t* block);
    std::array<std::uint32_t, 8> mState;
    std::array<std::uint8_t, 64> mBuffer;
    std::uint64_t mLength = 0;
    std::size_t mBufferSize = 0;
};

std::string sha256Hex(std::string_view data);

} // namespace haze
