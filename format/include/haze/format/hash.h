#pragma once
/// \file hash.h
/// SHA-256 (FIPS 180-4) for the content hashes recorded in assets (mesh,
/// bake parameters, grid sections, coefficients) and for cache keys, computed
/// by OpenSSL's libcrypto (which uses the CPU's SHA extensions where it has
/// them). Deterministic across platforms: feed explicit little-endian data.

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

namespace haze {

/// An incremental SHA-256. Not thread-safe (one per thread); movable, not
/// copyable. Small updates are gathered into a buffer before they reach
/// libcrypto, so hashing value by value costs about as much as one large
/// update. Throws haze::Error if libcrypto cannot provide SHA-256.
class Sha256 {
public:
    Sha256();
    ~Sha256();
    Sha256(Sha256&&) noexcept;
    Sha256& operator=(Sha256&&) noexcept;

    void update(const void* data, std::size_t size);
    void update(std::string_view text) { update(text.data(), text.size()); }
    /// Appends the little-endian bytes of a value (portable across hosts).
    void updateU32(std::uint32_t v);
    void updateU64(std::uint64_t v);
    void updateF64(double v);
    /// The digest of everything fed so far; the object then starts a new message.
    std::array<std::uint8_t, 32> digest();
    /// Lower-case hex of digest().
    std::string hexDigest();

private:
    void flush();
    struct Context;
    std::unique_ptr<Context> mContext;
    static constexpr std::size_t kBufferSize = 4096;
    std::array<std::uint8_t, kBufferSize> mBuffer;
    std::size_t mBufferSize = 0;
};

std::string sha256Hex(std::string_view data);

} // namespace haze
