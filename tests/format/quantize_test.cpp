// Error-bounded quantisation (format/src/quantize.cpp, SPEC §6.7) and the
// writer option that applies it (FieldWriteOptions::relativeTolerance).
#include <gtest/gtest.h>

#include "test_util.h"

#include <openvdb/Types.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "format/field_fixtures.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/quantize.h"

namespace haze {
namespace {

namespace fs = std::filesystem;
using testing::makeField;

constexpr double kTolerance = 1e-3;

fs::path freshDir(const std::string& name) { return haze::test::freshDir("quantize", name); }

std::string slurp(const fs::path& p) { return haze::test::slurp(p); }

std::uint32_t bitsOf(float v) {
    std::uint32_t bits = 0;
    std::memcpy(&bits, &v, 4);
    return bits;
}

/// A field whose shell i has the scale 10^(decadesPerShell·(i − 6)), with
/// mixed signs, coefficients up to 10× the shell's mean |DC| and a few exact
/// zeros: a quantiser that ignored the per-shell scale, or the float16
/// rounding on top of its step, breaks the bound somewhere. With one decade
/// per shell the scales span 12 decades, beyond what float16 can hold.
Field wideRangeField(FieldKind kind, std::uint32_t seed, double decadesPerShell = 1.0) {
    std::mt19937 random(seed);
    std::uniform_real_distribution<double> unit(-1.0, 1.0);
    Field f = makeField(kind, 4, 13, 8, 16, [&](int i, int, int, int, int n) {
        const double scale = std::pow(10.0, decadesPerShell * (i - 6));
        const double u = unit(random);
        if (n == 0) return float(scale * (1.5 + u));         // DC in [0.5, 2.5]·scale
        if (std::abs(u) < 0.02) return 0.0f;                  // exact zeros survive
        return float(scale * 10.0 * u * std::pow(0.5, n / 4)); // up to 10·scale, decaying by band
    });
    return f;
}

/// The same with |coefficient| ≤ 2.5·scale and 4 decades in all: float16
/// can hold it within 1e-3 of each shell's DC, but only with a step that
/// leaves room for the half rounding.
Field halfFriendlyField(FieldKind kind, std::uint32_t seed) {
    Field f = wideRangeField(kind, seed, 1.0 / 3.0);
    for (std::size_t s = 0; s < f.coefficients.size(); ++s)
        if (s % std::size_t(f.coefficientCount()) != 0) f.coefficients[s] *= 0.1f;
    return f;
}

/// Per shell and channel, the largest |stored − exact| must be ≤ ε·D(exact).
/// The factor (1 + 1e-12) only absorbs the rounding of the mean D itself.
void expectBoundHolds(const Field& exact, const Field& stored, double epsilon, const std::string& what) {
    const int nCoeff = exact.coefficientCount();
    for (int i = 0; i < exact.layout.nShells; ++i)
        for (int c = 0; c < exact.channelCount(); ++c) {
            double dc = 0, worst = 0;
            for (int j = 0; j < exact.layout.nTheta; ++j)
                for (int k = 0; k < exact.layout.nPhi; ++k) {
                    const float* x = exact.sample(i, j, k) + c * nCoeff;
                    const float* y = stored.sample(i, j, k) + c * nCoeff;
                    dc += std::abs(double(x[0]));
                    for (int n = 0; n < nCoeff; ++n) worst = std::max(worst, std::abs(double(y[n]) - double(x[n])));
                }
            dc /= double(exact.layout.nTheta * exact.layout.nPhi);
            EXPECT_LE(worst, epsilon * dc * (1 + 1e-12))
                << what << ": shell " << i << " channel " << c << ": max error " << worst << ", bound ε·D = "
                << epsilon * dc;
        }
}

TEST(Quantize, ErrorStaysWithinToleranceOfEachShellsDcAsFloat32) {
    const Field exact = wideRangeField(FieldKind::SourceRadiance, 1);
    Field q = exact;
    const QuantizationResult r = quantizeCoefficients(q, kTolerance, false);
    EXPECT_TRUE(r.fits);
    EXPECT_TRUE(r.changed);
    expectBoundHolds(exact, q, kTolerance, "float32");
    const ShellError e = measureShellError(exact, q);
    EXPECT_LE(e.maxOverDc, kTolerance * (1 + 1e-12));
    // The step is the largest power of two ≤ 2εD, so it uses more than half
    // of the budget somewhere: the measure is not vacuous.
    EXPECT_GT(e.maxOverDc, kTolerance / 4);
}

TEST(Quantize, ErrorBoundIncludesHalfRounding) {
    // Coefficients up to 10·scale, D ≈ 1.5·scale: plain half rounding alone
    // errs up to 2⁻⁸·scale ≈ 2.6e-3·D in the binade [8, 16)·scale, over the
    // budget; a quantiser that took the step 2εD and let OpenVDB round to
    // half afterwards would break the bound on these fields.
    const Field wide = wideRangeField(FieldKind::ObjectOcclusion, 2, 1.0 / 3.0);
    Field plain = wide;
    for (float& v : plain.coefficients) v = float(openvdb::math::half(v));
    EXPECT_GT(measureShellError(wide, plain).maxOverDc, kTolerance);
    // Where half cannot make it the quantiser says so and leaves the field alone.
    Field refused = wide;
    EXPECT_FALSE(quantizeCoefficients(refused, kTolerance, true).fits);
    EXPECT_EQ(refused.coefficients, wide.coefficients);

    const Field mild = halfFriendlyField(FieldKind::ObjectOcclusion, 2);
    Field half = mild;
    const QuantizationResult r = quantizeCoefficients(half, kTolerance, true);
    ASSERT_TRUE(r.fits);
    EXPECT_TRUE(r.changed);
    expectBoundHolds(mild, half, kTolerance, "float16");
    for (float v : half.coefficients) ASSERT_EQ(float(openvdb::math::half(v)), v) << "not a half: " << v;
}

TEST(Quantize, ZeroShellsStayExact) {
    Field exact = wideRangeField(FieldKind::SourceRadiance, 3);
    const int nCoeff = exact.coefficientCount();
    for (int j = 0; j < exact.layout.nTheta; ++j)
        for (int k = 0; k < exact.layout.nPhi; ++k) {
            float* s = exact.sample(2, j, k);
            for (int n = 0; n < 3 * nCoeff; ++n) s[n] = 0; // an empty shell (D = 0)
            float* t = exact.sample(5, j, k);
            for (int c = 0; c < 3; ++c) t[c * nCoeff] = 0; // D = 0 but not empty: nothing to scale a step by
        }
    Field q = exact;
    quantizeCoefficients(q, kTolerance, false);
    for (int j = 0; j < exact.layout.nTheta; ++j)
        for (int k = 0; k < exact.layout.nPhi; ++k)
            for (int n = 0; n < 3 * nCoeff; ++n) {
                EXPECT_EQ(bitsOf(q.sample(2, j, k)[n]), 0u);
                EXPECT_EQ(bitsOf(q.sample(5, j, k)[n]), bitsOf(exact.sample(5, j, k)[n]));
            }
    expectBoundHolds(exact, q, kTolerance, "with zero shells");
}

TEST(Quantize, QuantisingTwiceChangesNothing) {
    for (const bool toHalf : {false, true}) {
        Field f = toHalf ? halfFriendlyField(FieldKind::SourceRadiance, 4) : wideRangeField(FieldKind::SourceRadiance, 4);
        ASSERT_TRUE(quantizeCoefficients(f, kTolerance, toHalf).fits);
        const std::vector<float> once = f.coefficients;
        const QuantizationResult again = quantizeCoefficients(f, kTolerance, toHalf);
        EXPECT_TRUE(again.fits);
        EXPECT_FALSE(again.changed) << (toHalf ? "float16" : "float32");
        for (std::size_t n = 0; n < once.size(); ++n)
            ASSERT_EQ(bitsOf(f.coefficients[n]), bitsOf(once[n])) << "float " << n;
    }
}

TEST(Quantize, RefusesBadTolerances) {
    Field f = wideRangeField(FieldKind::ObjectOcclusion, 5);
    EXPECT_THROW(quantizeCoefficients(f, -1e-3, false), Error);
    EXPECT_THROW(quantizeCoefficients(f, NAN, false), Error);
    const fs::path path = freshDir("bad") / "a.oof.vdb";
    FieldWriteOptions options;
    options.relativeTolerance = -1;
    try {
        writeField(f, path.string(), options);
        ADD_FAILURE() << "negative tolerance accepted";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find(path.string() + ": relative tolerance"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(path));
}

TEST(QuantizedWrite, FileMeetsTheBoundAndRecordsIt) {
    const fs::path dir = freshDir("write");
    const Field exact = wideRangeField(FieldKind::SourceRadiance, 6);
    for (const StoragePrecision precision : {StoragePrecision::Float32, StoragePrecision::Float16}) {
        const fs::path path = dir / "a.srf.vdb";
        FieldWriteOptions options{precision, Compression::Blosc, kTolerance};
        const FieldWriteResult result = writeField(exact, path.string(), options);
        // 12 decades are too wide for half (subnormal and overflowing shells):
        // the writer keeps the bound and stores float32.
        EXPECT_EQ(result.precision, StoragePrecision::Float32);
        EXPECT_TRUE(result.quantizationChangedValues);
        EXPECT_EQ(result.quantizationTolerance, kTolerance);
        const Field back = readField(path.string());
        expectBoundHolds(exact, back, kTolerance, "file");
        EXPECT_EQ(back.metadata.quantizationTolerance, kTolerance);
        const FieldFileInfo info = readFieldInfo(path.string());
        EXPECT_EQ(info.header.metadata.quantizationTolerance, kTolerance);
        EXPECT_TRUE(back.metadata.extra.empty()); // the key is interpreted, not an extra
        for (const GridInfo& g : info.grids) EXPECT_FALSE(g.savedAsHalf) << g.name;
    }
    // Lossless writes carry no key, so their bytes are those of earlier builds.
    writeField(exact, (dir / "b.srf.vdb").string());
    EXPECT_EQ(readField((dir / "b.srf.vdb").string()).metadata.quantizationTolerance, 0.0);
    EXPECT_EQ(slurp(dir / "b.srf.vdb").find("haze:quantization_tolerance"), std::string::npos);
}

TEST(QuantizedWrite, HalfWhereItFitsDeterministicAndIdempotent) {
    const fs::path dir = freshDir("half");
    const Field exact = halfFriendlyField(FieldKind::ObjectOcclusion, 7);
    const FieldWriteOptions options{StoragePrecision::Float16, Compression::Blosc, kTolerance};
    const FieldWriteResult result = writeField(exact, (dir / "a.oof.vdb").string(), options);
    EXPECT_EQ(result.precision, StoragePrecision::Float16);
    writeField(exact, (dir / "b.oof.vdb").string(), options);
    EXPECT_EQ(slurp(dir / "a.oof.vdb"), slurp(dir / "b.oof.vdb")) << "same input, different bytes";

    const Field back = readField((dir / "a.oof.vdb").string());
    expectBoundHolds(exact, back, kTolerance, "half file");
    for (const GridInfo& g : readFieldInfo((dir / "a.oof.vdb").string()).grids) EXPECT_TRUE(g.savedAsHalf);
    // Rewriting the quantised asset with the same options changes no byte:
    // no value moves, so the recorded tolerance stays ε rather than growing.
    const FieldWriteResult again = writeField(back, (dir / "c.oof.vdb").string(), options);
    EXPECT_FALSE(again.quantizationChangedValues);
    EXPECT_EQ(again.quantizationTolerance, kTolerance);
    EXPECT_EQ(slurp(dir / "a.oof.vdb"), slurp(dir / "c.oof.vdb"));
    // A lossless rewrite keeps the recorded bound (the values are still quantised).
    writeField(back, (dir / "d.oof.vdb").string());
    EXPECT_EQ(readField((dir / "d.oof.vdb").string()).metadata.quantizationTolerance, kTolerance);
}

TEST(QuantizedWrite, PrecisionIsChosenPerGrid) {
    const fs::path dir = freshDir("mixed");
    // Every grid fits float16 except sh_05, whose values reach ~13× the
    // shell's mean |DC|: beyond 2048 steps of ε·D, so half's 11-bit
    // significand alone misses the bound there (the DC and band-1 grids of a
    // real SRF are like this). Only that grid may stay float32.
    Field exact = halfFriendlyField(FieldKind::SourceRadiance, 8);
    constexpr int kWide = 5;
    const std::size_t nCoeff = std::size_t(exact.coefficientCount());
    for (std::size_t s = 0; s < exact.coefficients.size(); ++s)
        if (s % nCoeff == kWide) exact.coefficients[s] *= 40.0f;
    std::vector<bool> expected(nCoeff, true);
    expected[kWide] = false;
    EXPECT_EQ(halfMeetsBound(exact, kTolerance), expected);

    const FieldWriteOptions options{StoragePrecision::Float16, Compression::Blosc, kTolerance};
    const FieldWriteResult result = writeField(exact, (dir / "a.srf.vdb").string(), options);
    EXPECT_EQ(result.precision, StoragePrecision::Float16); // haze:storage: some grid is half
    EXPECT_EQ(result.gridSavedAsHalf, expected);
    EXPECT_EQ(result.quantizationTolerance, kTolerance);
    EXPECT_NE(slurp(dir / "a.srf.vdb").find("float16"), std::string::npos);

    // Reported per grid without loading coefficients.
    const FieldFileInfo info = readFieldInfo((dir / "a.srf.vdb").string());
    ASSERT_EQ(info.grids.size(), nCoeff);
    for (std::size_t n = 0; n < nCoeff; ++n) EXPECT_EQ(info.grids[n].savedAsHalf, expected[n]) << info.grids[n].name;

    // readField verifies haze:coefficient_sha256, which the writer computed
    // with half rounding on the half grids only; every shell meets the bound,
    // and the half grids hold exact halves.
    const Field back = readField((dir / "a.srf.vdb").string());
    expectBoundHolds(exact, back, kTolerance, "mixed file");
    for (std::size_t s = 0; s < back.coefficients.size(); ++s)
        if (expected[s % nCoeff]) {
            const float v = back.coefficients[s];
            ASSERT_EQ(float(openvdb::math::half(v)), v) << "coefficient " << s % nCoeff << " is not a half";
        }

    // Deterministic, and a rewrite with the same options moves nothing.
    writeField(exact, (dir / "b.srf.vdb").string(), options);
    EXPECT_EQ(slurp(dir / "a.srf.vdb"), slurp(dir / "b.srf.vdb")) << "same input, different bytes";
    const FieldWriteResult again = writeField(back, (dir / "c.srf.vdb").string(), options);
    EXPECT_FALSE(again.quantizationChangedValues);
    EXPECT_EQ(again.gridSavedAsHalf, expected);
    EXPECT_EQ(slurp(dir / "a.srf.vdb"), slurp(dir / "c.srf.vdb"));

    // Float32 requested: no grid is half.
    const FieldWriteResult f32 =
        writeField(exact, (dir / "d.srf.vdb").string(), {StoragePrecision::Float32, Compression::Blosc, kTolerance});
    EXPECT_EQ(f32.precision, StoragePrecision::Float32);
    EXPECT_EQ(f32.gridSavedAsHalf, std::vector<bool>(nCoeff, false));
    for (const GridInfo& g : readFieldInfo((dir / "d.srf.vdb").string()).grids) EXPECT_FALSE(g.savedAsHalf) << g.name;
}

TEST(Quantize, GridPrecisionsMustMatchTheCoefficients) {
    Field f = halfFriendlyField(FieldKind::ObjectOcclusion, 9);
    const std::string message = [&] {
        try {
            quantizeCoefficients(f, kTolerance, std::vector<bool>(3, true));
        } catch (const Error& e) {
            return std::string(e.what());
        }
        return std::string("no error");
    }();
    EXPECT_NE(message.find("3 grid precisions given for 16 coefficients"), std::string::npos) << message;
    EXPECT_THROW(halfMeetsBound(f, -1), Error);
}

TEST(QuantizedWrite, SmoothFieldLosesItsLowBitsAndShrinks) {
    const fs::path dir = freshDir("smooth");
    // A smooth field whose coefficients stay within 4·D of each shell's mean
    // |DC|: the step q > ε·D, so |x|/q < 4/ε < 2^12 and every quantised
    // float32 has at most 12 significant bits: its low 11 bits are zero.
    const Field exact = makeField(FieldKind::SourceRadiance, 4, 8, 16, 16, [](int i, int j, int k, int c, int n) {
        const double scale = std::exp(-0.5 * i);
        const double smooth = std::cos(0.2 * j + 0.4 * c) * std::sin(0.39 * k + 0.1 * n);
        return float(scale * (n == 0 ? 2.0 + smooth : 0.5 * smooth / (1 + n)));
    });
    Field q = exact;
    quantizeCoefficients(q, kTolerance, false);
    expectBoundHolds(exact, q, kTolerance, "smooth");
    for (float v : q.coefficients) ASSERT_EQ(bitsOf(v) & 0x7ffu, 0u) << v << " keeps low bits";
    writeField(exact, (dir / "exact.srf.vdb").string());
    writeField(exact, (dir / "quantized.srf.vdb").string(), {StoragePrecision::Float32, Compression::Blosc, kTolerance});
    const auto exactBytes = fs::file_size(dir / "exact.srf.vdb");
    const auto quantizedBytes = fs::file_size(dir / "quantized.srf.vdb");
    EXPECT_LT(quantizedBytes, exactBytes) << "quantised " << quantizedBytes << " bytes, lossless " << exactBytes;
}

} // namespace
} // namespace haze
