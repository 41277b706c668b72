#include <gtest/gtest.h>

#include <string>

#include "haze/format/hash.h"

namespace haze {
namespace {

// FIPS 180-4 example vectors (NIST CSRC "SHA256.pdf", and the 1M 'a' vector).
TEST(Sha256, StandardVectors) {
    EXPECT_EQ(sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
    EXPECT_EQ(sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    EXPECT_EQ(sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
              "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
    EXPECT_EQ(sha256Hex(std::string(1000000, 'a')),
              "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256, ChunkedUpdatesMatchOneShot) {
    std::string text;
    for (int i = 0; i < 20000; ++i) text += char('a' + i % 26);
    const std::string expected = sha256Hex(text);
    // Odd chunk sizes cross the 64-byte block boundary at every offset, and
    // the larger ones Sha256's 4096-byte gathering buffer.
    for (std::size_t chunk : {1u, 3u, 55u, 56u, 63u, 64u, 65u, 127u, 4095u, 4096u, 4097u, 9000u}) {
        Sha256 h;
        for (std::size_t at = 0; at < text.size(); at += chunk)
            h.update(std::string_view(text).substr(at, chunk));
        EXPECT_EQ(h.hexDigest(), expected) << "chunk " << chunk;
    }
}

TEST(Sha256, MixedSmallAndLargeUpdatesKeepTheirOrder) {
    std::string text;
    for (int i = 0; i < 30000; ++i) text += char('A' + (i * 7) % 26);
    Sha256 h;
    std::size_t at = 0;
    for (std::size_t chunk : {10u, 5000u, 1u, 4096u, 100u, 8000u, 3u}) {
        h.update(std::string_view(text).substr(at, chunk));
        at += chunk;
    }
    h.update(std::string_view(text).substr(at));
    EXPECT_EQ(h.hexDigest(), sha256Hex(text));
}

TEST(Sha256, DigestResetsForTheNextMessage) {
    Sha256 h;
    h.update("garbage");
    (void)h.digest();
    h.update("abc");
    EXPECT_EQ(h.hexDigest(), sha256Hex("abc"));
}

TEST(Sha256, ValuesAreHashedLittleEndian) {
    Sha256 a;
    a.updateU32(0x64636261u); // bytes 'a' 'b' 'c' 'd'
    EXPECT_EQ(a.hexDigest(), sha256Hex("abcd"));
    Sha256 b;
    b.updateU64(0x6867666564636261ull);
    EXPECT_EQ(b.hexDigest(), sha256Hex("abcdefgh"));
    Sha256 c;
    c.updateF64(1.0); // 0x3ff0000000000000
    EXPECT_EQ(c.hexDigest(), sha256Hex(std::string("\0\0\0\0\0\0\xf0\x3f", 8)));
}

} // namespace
} // namespace haze
