// SHA-256 by OpenSSL's EVP interface (hash.h).
#include "haze/format/hash.h"

#include <bit>
#include <cstring>

#include <openssl/evp.h>

#include "haze/format/error.h"

namespace haze {

struct Sha256::Context {
    EVP_MD_CTX* context = nullptr;
    ~Context() { EVP_MD_CTX_free(context); }
};

namespace {

void check(int ok, const char* step) {
    if (ok != 1) throw Error(std::string("SHA-256: libcrypto ") + step + " failed");
}

} // namespace

Sha256::Sha256() : mContext(std::make_unique<Context>()) {
    mContext->context = EVP_MD_CTX_new();
    if (!mContext->context) throw Error("SHA-256: libcrypto EVP_MD_CTX_new failed (out of memory)");
    check(EVP_DigestInit_ex(mContext->context, EVP_sha256(), nullptr), "EVP_DigestInit_ex");
}

Sha256::~Sha256() = default;
Sha256::Sha256(Sha256&&) noexcept = default;
Sha256& Sha256::operator=(Sha256&&) noexcept = default;

void Sha256::flush() {
    if (mBufferSize == 0) return;
    check(EVP_DigestUpdate(mContext->context, mBuffer.data(), mBufferSize), "EVP_DigestUpdate");
    mBufferSize = 0;
}

void Sha256::update(const void* data, std::size_t size) {
    if (size >= kBufferSize) { // large inputs go straight through
        flush();
        check(EVP_DigestUpdate(mContext->context, data, size), "EVP_DigestUpdate");
        return;
    }
    if (mBufferSize + size > kBufferSize) flush();
    std::memcpy(mBuffer.data() + mBufferSize, data, size);
    mBufferSize += size;
}

void Sha256::updateU32(std::uint32_t v) {
    std::uint8_t b[4];
    for (int i = 0; i < 4; ++i) b[i] = std::uint8_t(v >> (8 * i));
    update(b, sizeof b);
}

void Sha256::updateU64(std::uint64_t v) {
    std::uint8_t b[8];
    for (int i = 0; i < 8; ++i) b[i] = std::uint8_t(v >> (8 * i));
    update(b, sizeof b);
}

void Sha256::updateF64(double v) { updateU64(std::bit_cast<std::uint64_t>(v)); }

std::array<std::uint8_t, 32> Sha256::digest() {
    flush();
    std::array<std::uint8_t, 32> out{};
    unsigned int size = 0;
    check(EVP_DigestFinal_ex(mContext->context, out.data(), &size), "EVP_DigestFinal_ex");
    if (size != out.size()) throw Error("SHA-256: libcrypto returned a digest of " + std::to_string(size) + " bytes");
    check(EVP_DigestInit_ex(mContext->context, EVP_sha256(), nullptr), "EVP_DigestInit_ex");
    return out;
}

std::string Sha256::hexDigest() {
    static constexpr char kHex[] = "0123456789abcdef";
    const auto d = digest();
    std::string s(64, '0');
    for (std::size_t i = 0; i < d.size(); ++i) {
        s[2 * i] = kHex[d[i] >> 4];
        s[2 * i + 1] = kHex[d[i] & 15];
    }
    return s;
}

std::string sha256Hex(std::string_view data) {
    Sha256 h;
    h.update(data);
    return h.hexDigest();
}

} // namespace haze
