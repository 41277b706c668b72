#include <gtest/gtest.h>

#include "test_util.h"

#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>

#include "format/field_fixtures.h"
#include "format/vdb_rewrite.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/hash.h"
#include "haze/format/proxy.h"
#include "haze/format/quantize.h"
#include "haze/format/version.h"

namespace haze {
namespace {

namespace fs = std::filesystem;
using testing::makeField;
using testing::wiggle;

fs::path freshDir(const std::string& name) { return haze::test::freshDir("field_io", name); }

std::string slurp(const fs::path& p) { return haze::test::slurp(p); }

void spit(const fs::path& p, const std::string& bytes) {
    std::ofstream out(p, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), std::streamsize(bytes.size()));
}

bool sameBits(float a, float b) { return std::memcmp(&a, &b, sizeof a) == 0; }

using test::errorOf;

/// Test-only OpenVDB rewrite (a "future" or damaged asset the writer would
/// refuse), with the grid hashes of what it wrote unless `resealGridHashes`
/// is false (the "kept-grid-hash" case keeps the stale ones).
void rewrite(const fs::path& in, const fs::path& out,
             const std::function<void(openvdb::MetaMap&, openvdb::GridPtrVec&)>& edit, bool resealGridHashes = true) {
    haze::testing::rewriteAsset(in, out, edit, {.zip = false, .resealGridHashes = resealGridHashes});
}

Field richSrf() {
    Field f = makeField(FieldKind::SourceRadiance, 3, 4, 3, 5, wiggle);
    f.metadata.extra["studio:shot"] = std::string("sq010_sh020");
    f.metadata.extra["haze:from_the_future"] = std::int32_t(42);
    f.metadata.extra["x:flag"] = true;
    f.metadata.extra["x:big"] = std::int64_t(1) << 40;
    f.metadata.extra["x:f"] = 1.5f;
    f.metadata.extra["x:d"] = 1.0 / 3.0;
    f.metadata.extra["x:v"] = Vec3(1, -2, 1e-300);
    return f;
}

void expectSameMetadata(const Field& a, const Field& b) {
    EXPECT_EQ(a.kind, b.kind);
    EXPECT_EQ(a.shOrder, b.shOrder);
    EXPECT_EQ(a.layout.centre, b.layout.centre);
    EXPECT_EQ(a.layout.boundingRadius, b.layout.boundingRadius);
    EXPECT_EQ(a.layout.nShells, b.layout.nShells);
    EXPECT_EQ(a.layout.nTheta, b.layout.nTheta);
    EXPECT_EQ(a.layout.nPhi, b.layout.nPhi);
    EXPECT_EQ(a.layout.rMin, b.layout.rMin);
    EXPECT_EQ(a.layout.rMax, b.layout.rMax);
    const FieldMetadata &m = a.metadata, &n = b.metadata;
    EXPECT_EQ(m.generator, n.generator);
    EXPECT_EQ(m.sourceFile, n.sourceFile);
    EXPECT_EQ(m.nodeName, n.nodeName);
    EXPECT_EQ(m.sourceMeshHash, n.sourceMeshHash);
    EXPECT_EQ(m.bakeParametersHash, n.bakeParametersHash);
    EXPECT_EQ(m.bakeParametersJson, n.bakeParametersJson);
    EXPECT_EQ(m.worldFromObject, n.worldFromObject);
    EXPECT_EQ(m.sigmaT, n.sigmaT);
    EXPECT_EQ(m.raysPerSample, n.raysPerSample);
    EXPECT_EQ(m.projectionNoise, n.projectionNoise);
    EXPECT_EQ(m.farField, n.farField);
    EXPECT_EQ(m.farFieldRadius, n.farFieldRadius);
    EXPECT_EQ(m.extra, n.extra);
}

TEST(FieldIo, Float32RoundTripIsBitExact) {
    const fs::path dir = freshDir("float32");
    Field oof = makeField(FieldKind::ObjectOcclusion, 4, 5, 6, 7, wiggle);
    oof.metadata.farField = FarField::Cap;
    oof.metadata.farFieldRadius = 0.75;
    for (const Field& field : {richSrf(), oof}) {
        for (Compression c : {Compression::Blosc, Compression::Zip, Compression::None}) {
            const std::string path = (dir / ("a." + std::string(toString(field.kind)) + ".vdb")).string();
            writeField(field, path, {StoragePrecision::Float32, c});
            const Field back = readField(path);
            expectSameMetadata(field, back);
            ASSERT_EQ(back.coefficients.size(), field.coefficients.size());
            for (std::size_t n = 0; n < field.coefficients.size(); ++n)
                ASSERT_TRUE(sameBits(back.coefficients[n], field.coefficients[n]))
                    << "float " << n << ": " << back.coefficients[n] << " vs " << field.coefficients[n];
        }
    }
}

// Layouts whose grids have 1, 64 and 216 leaf nodes: OpenVDB's delayed-load
// metadata then holds a leaf mask that is stored raw (under 48 bytes),
// padded to 128 bytes before Blosc (48–127) or compressed as is; the
// container pre-scan checks each form and must accept all three.
TEST(FieldIo, BloscLeafMasksOfEverySizeAreAccepted) {
    const fs::path dir = freshDir("leaf-masks");
    for (int side : {8, 32, 48}) {
        const Field field = makeField(FieldKind::ObjectOcclusion, 1, side, side, side, wiggle);
        const std::string path = (dir / ("side" + std::to_string(side) + ".oof.vdb")).string();
        writeField(field, path, {StoragePrecision::Float32, Compression::Blosc});
        const Field back = readField(path);
        ASSERT_EQ(back.coefficients, field.coefficients) << side;
        EXPECT_EQ(readFieldInfo(path).grids.size(), 1u) << side;
    }
}

TEST(FieldIo, Float16RoundTripWithinHalfPrecision) {
    const fs::path path = freshDir("float16") / "h.srf.vdb";
    Field f = richSrf();
    f.coefficients[7] = 3e-6f;  // subnormal in half
    f.coefficients[8] = -6e-5f; // near the smallest normal half
    f.coefficients[9] = 60000;  // near the largest half
    writeField(f, path.string(), {StoragePrecision::Float16, Compression::Blosc});
    const Field back = readField(path.string());
    expectSameMetadata(f, back);
    // Round to nearest with an 11-bit significand: relative error ≤ 2^-11 for
    // normal halves; below 2^-14 the spacing is 2^-24, so absolute error ≤ 2^-25.
    for (std::size_t n = 0; n < f.coefficients.size(); ++n) {
        const double x = f.coefficients[n], y = back.coefficients[n];
        EXPECT_LE(std::abs(x - y), std::ldexp(std::abs(x), -11) + std::ldexp(1.0, -25))
            << "float " << n << ": wrote " << x << ", read " << y;
    }
    const FieldFileInfo info = readFieldInfo(path.string());
    for (const GridInfo& g : info.grids) EXPECT_TRUE(g.savedAsHalf) << g.name;
}

TEST(FieldIo, Float16RefusesValuesBeyondHalfRange) {
    const fs::path path = freshDir("float16-range") / "h.oof.vdb";
    Field f = makeField(FieldKind::ObjectOcclusion, 2, 2, 2, 2, wiggle);
    f.sample(1, 0, 1)[3] = 70000;
    const std::string message =
        errorOf([&] { writeField(f, path.string(), {StoragePrecision::Float16, Compression::Blosc}); });
    EXPECT_NE(message.find("float16"), std::string::npos) << message;
    EXPECT_FALSE(fs::exists(path));
}

TEST(FieldIo, EvaluateAfterReadMatchesInMemory) {
    const fs::path path = freshDir("evaluate") / "e.srf.vdb";
    const Field f = makeField(FieldKind::SourceRadiance, 2, 4, 4, 8, wiggle);
    writeField(f, path.string());
    const Field back = readField(path.string());
    std::vector<float> a(12), b(12);
    const Vec3 p = f.layout.centre + Vec3(0.3, 1.1, -2.3);
    f.evaluate(p, a.data());
    back.evaluate(p, b.data());
    EXPECT_EQ(a, b);
}

TEST(FieldIo, InfoReadsDescriptorsWithoutData) {
    const fs::path path = freshDir("info") / "i.srf.vdb";
    const Field f = richSrf();
    writeField(f, path.string(), {StoragePrecision::Float32, Compression::Zip});
    const FieldFileInfo info = readFieldInfo(path.string());
    EXPECT_EQ(info.path, path.string());
    EXPECT_EQ(info.fileSizeBytes, std::int64_t(fs::file_size(path)));
    // An RGB SRF: the oldest version that holds it (SPEC §8).
    EXPECT_EQ(info.versionMajor, kFieldFormatMajorInitial);
    EXPECT_EQ(info.versionMinor, kFieldFormatMinorInitial);
    EXPECT_EQ(info.compression, "zip");
    EXPECT_TRUE(info.header.coefficients.empty());
    expectSameMetadata(f, info.header);
    ASSERT_EQ(info.grids.size(), 9u);
    for (int n = 0; n < 9; ++n) {
        const GridInfo& g = info.grids[std::size_t(n)];
        EXPECT_EQ(g.name, "sh_0" + std::to_string(n));
        EXPECT_EQ(g.valueType, "vec3s");
        EXPECT_EQ(g.activeVoxels, 4 * 3 * 5);
        EXPECT_EQ(g.bboxMin[0], 0);
        EXPECT_EQ(g.bboxMax[0], 3);
        EXPECT_EQ(g.bboxMax[1], 2);
        EXPECT_EQ(g.bboxMax[2], 4);
        EXPECT_FALSE(g.savedAsHalf);
    }
}

TEST(FieldIo, WriterRefusesInvalidFieldsAndKeepsTheOldFile) {
    const fs::path path = freshDir("refuse") / "r.oof.vdb";
    Field f = makeField(FieldKind::ObjectOcclusion, 2, 2, 2, 2, wiggle);
    writeField(f, path.string());
    const std::string before = slurp(path);
    f.coefficients[3] = std::nanf("");
    EXPECT_EQ(errorOf([&] { writeField(f, path.string()); }),
              path.string() + ": refusing to write an invalid field: sample (0,0,0) channel 0 coefficient 3: "
                              "non-finite coefficient (NaN)");
    EXPECT_EQ(slurp(path), before);
    f.coefficients[3] = 0;
    f.metadata.extra["haze:kind"] = std::string("srf");
    EXPECT_NE(errorOf([&] { writeField(f, path.string()); }).find("collides"), std::string::npos);
    EXPECT_EQ(std::distance(fs::directory_iterator(path.parent_path()), fs::directory_iterator()), 1);
    EXPECT_NE(errorOf([&] { writeField(makeField(FieldKind::ObjectOcclusion, 1, 2, 1, 1, wiggle),
                                      (path.parent_path() / "missing" / "x.oof.vdb").string()); })
                  .find("missing/x.oof.vdb"),
              std::string::npos);
}

TEST(FieldIo, UnknownMajorVersionIsRefusedNamingBothVersions) {
    const fs::path dir = freshDir("major");
    const fs::path good = dir / "good.oof.vdb", future = dir / "x.oof.vdb";
    writeField(makeField(FieldKind::ObjectOcclusion, 2, 2, 2, 2, wiggle), good.string());
    rewrite(good, future, [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) {
        meta.removeMeta("haze:format_version_major");
        meta.insertMeta("haze:format_version_major", openvdb::Int32Metadata(kFieldFormatMajor + 1));
    });
    const std::string expected = future.string() + ": format version " + std::to_string(kFieldFormatMajor + 1) +
                                 ".0 is newer than this reader supports (" +
                                 std::to_string(kFieldFormatMajor) + "." + std::to_string(kFieldFormatMinor) + ")";
    EXPECT_EQ(errorOf([&] { readField(future.string()); }), expected);
    EXPECT_EQ(errorOf([&] { readFieldInfo(future.string()); }), expected);
}

TEST(FieldIo, NewerMinorVersionIsReadAndItsUnknownKeysKept) {
    const fs::path dir = freshDir("minor");
    const fs::path good = dir / "good.oof.vdb", newer = dir / "newer.oof.vdb", again = dir / "again.oof.vdb";
    const Field f = makeField(FieldKind::ObjectOcclusion, 2, 2, 2, 2, wiggle);
    writeField(f, good.string());
    rewrite(good, newer, [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) {
        meta.removeMeta("haze:format_version_minor");
        meta.insertMeta("haze:format_version_minor", openvdb::Int32Metadata(kFieldFormatMinor + 7));
        meta.insertMeta("haze:new_feature", openvdb::StringMetadata("something v1.7 added"));
    });
    const Field back = readField(newer.string());
    EXPECT_EQ(readFieldInfo(newer.string()).versionMinor, kFieldFormatMinor + 7);
    ASSERT_EQ(back.metadata.extra.count("haze:new_feature"), 1u);
    EXPECT_EQ(std::get<std::string>(back.metadata.extra.at("haze:new_feature")), "something v1.7 added");
    writeField(back, again.string());
    EXPECT_EQ(readField(again.string()).metadata.extra, back.metadata.extra);
}

TEST(FieldIo, ForeignAndDamagedFilesGiveClearErrors) {
    const fs::path dir = freshDir("foreign");
    const fs::path good = dir / "good.oof.vdb";
    writeField(makeField(FieldKind::ObjectOcclusion, 2, 3, 2, 2, wiggle), good.string());
    const std::string missing = (dir / "missing.oof.vdb").string();
    EXPECT_EQ(errorOf([&] { readField(missing); }), missing + ": cannot open: no such file");

    const fs::path text = dir / "x.oof.vdb";
    spit(text, "this is not a volume\n");
    EXPECT_EQ(errorOf([&] { readField(text.string()); }), text.string() + ": not an OpenVDB file (bad magic)");
    EXPECT_EQ(errorOf([&] { readFieldInfo(text.string()); }), text.string() + ": not an OpenVDB file (bad magic)");
    spit(text, "");
    EXPECT_EQ(errorOf([&] { readField(text.string()); }), text.string() + ": empty file (not an OpenVDB file)");

    // A plain OpenVDB file that is not a haze asset.
    const fs::path plain = dir / "plain.vdb";
    {
        openvdb::initialize();
        auto grid = openvdb::FloatGrid::create(0.0f);
        grid->setName("density");
        openvdb::io::File(plain.string()).write({grid});
    }
    EXPECT_EQ(errorOf([&] { readField(plain.string()); }),
              plain.string() + ": not a haze field asset (OpenVDB file without haze:format metadata)");

    struct Case {
        const char* name;
        std::function<void(openvdb::MetaMap&, openvdb::GridPtrVec&)> edit;
        std::string fragment;
    };
    const std::vector<Case> cases = {
        {"missing-grid", [](auto&, auto& grids) { grids.pop_back(); }, "holds 3 grids, SH order 2 needs 4"},
        {"renamed-grid", [](auto&, auto& grids) { grids[2]->setName("sh_2"); },
         "unexpected grid \"sh_2\" (an order-2 field has grids sh_00 … sh_03)"},
        {"wrong-kind",
         [](auto& meta, auto&) {
             meta.removeMeta("haze:kind");
             meta.insertMeta("haze:kind", openvdb::StringMetadata("srf"));
             meta.insertMeta("haze:sigma_t", openvdb::DoubleMetadata(0.1));
         },
         "grid sh_00 has value type float, an srf needs vec3s"},
        {"wrong-shape",
         [](auto& meta, auto&) {
             meta.removeMeta("haze:n_phi");
             meta.insertMeta("haze:n_phi", openvdb::Int32Metadata(3));
         },
         "grid sh_00: 12 active voxels"},
        {"missing-key", [](auto& meta, auto&) { meta.removeMeta("haze:r_max"); },
         "required metadata haze:r_max is missing"},
        {"wrong-type",
         [](auto& meta, auto&) {
             meta.removeMeta("haze:r_min");
             meta.insertMeta("haze:r_min", openvdb::FloatMetadata(0.8f));
         },
         "metadata haze:r_min has type float, expected double"},
        {"bad-basis",
         [](auto& meta, auto&) {
             meta.removeMeta("haze:sh_basis");
             meta.insertMeta("haze:sh_basis", openvdb::StringMetadata("complex"));
         },
         "metadata haze:sh_basis = \"complex\" is not supported"},
        {"bad-matrix",
         [](auto& meta, auto&) {
             meta.removeMeta("haze:world_from_object");
             meta.insertMeta("haze:world_from_object", openvdb::StringMetadata("1 0 0"));
         },
         "haze:world_from_object: number 4 of 16 is missing"},
        {"changed-value",
         [](auto&, auto& grids) {
             openvdb::gridPtrCast<openvdb::FloatGrid>(grids[1])->tree().setValue(openvdb::Coord(1, 1, 1), 5.0f);
         },
         "coefficients do not match haze:coefficient_sha256"},
        {"nan-value",
         [](auto& meta, auto& grids) {
             meta.removeMeta("haze:coefficient_sha256");
             openvdb::gridPtrCast<openvdb::FloatGrid>(grids[1])->tree().setValue(openvdb::Coord(2, 0, 1),
                                                                                 std::nanf(""));
         },
         "sample (2,0,1) channel 0 coefficient 1: non-finite coefficient (NaN)"},
        {"moved-grid",
         [](auto&, auto& grids) {
             grids[0]->setTransform(openvdb::math::Transform::createLinearTransform(0.5));
         },
         "grid sh_00: transform is not the identity"},
    };
    for (const Case& c : cases) {
        const fs::path bad = dir / (std::string(c.name) + ".oof.vdb");
        rewrite(good, bad, c.edit);
        const std::string message = errorOf([&] { readField(bad.string()); });
        EXPECT_EQ(message.rfind(bad.string() + ": ", 0), 0u) << c.name << ": " << message;
        EXPECT_NE(message.find(c.fragment), std::string::npos) << c.name << ": " << message;
    }
    // With the container checksum kept, any change to a grid is caught before
    // OpenVDB parses the grid.
    {
        const fs::path bad = dir / "kept-grid-hash.oof.vdb";
        rewrite(good, bad, cases[8].edit, false);
        EXPECT_EQ(errorOf([&] { readField(bad.string()); }),
                  bad.string() + ": corrupted: grid data do not match haze:grid_sha256");
    }
}

/// Truncated and bit-flipped files must give haze::Error (or, for a flip in
/// a metadata value, a field that still validates), never a crash or another
/// exception type.
/// Offsets to damage: every `dense`-th byte of the header and first grid
/// descriptor region (counts, lengths, offsets), then a sparse sweep of the
/// grid data, so the test stays fast on a 40 KiB file.
std::vector<std::size_t> damageOffsets(std::size_t size, std::size_t dense, std::size_t sparse) {
    std::vector<std::size_t> at;
    for (std::size_t n = 0; n < size; n += (n < 2048 ? dense : sparse)) at.push_back(n);
    at.push_back(size - 1);
    return at;
}

double secondsSince(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

TEST(FieldIo, TruncatedFilesGiveErrorsAtEveryOffset) {
    const fs::path dir = freshDir("truncated");
    const fs::path good = dir / "good.srf.vdb", cut = dir / "cut.srf.vdb";
    writeField(makeField(FieldKind::SourceRadiance, 2, 3, 2, 4, wiggle), good.string());
    const std::string bytes = slurp(good);
    for (std::size_t size : damageOffsets(bytes.size(), 3, 211)) {
        spit(cut, bytes.substr(0, size));
        const auto start = std::chrono::steady_clock::now();
        // readFieldInfo included: the container scan checks every grid's end offset.
        for (bool infoOnly : {false, true}) {
            try {
                if (infoOnly) readFieldInfo(cut.string());
                else readField(cut.string());
                ADD_FAILURE() << "a file truncated to " << size << " of " << bytes.size() << " bytes was accepted"
                              << (infoOnly ? " by readFieldInfo" : "");
            } catch (const Error& e) {
                EXPECT_EQ(std::string(e.what()).rfind(cut.string() + ": ", 0), 0u) << e.what();
            }
        }
        EXPECT_LT(secondsSince(start), 2.0) << "truncated to " << size;
    }
}

/// A flipped bit must give haze::Error, or (for a flip inside a metadata
/// string such as the node name) a field that still validates; never a
/// crash, a hang or another exception type. Runs in a forked child (a death
/// test): OpenVDB leaks the nodes it was building when it throws from inside
/// a tree, and a crash must fail this test, not the whole binary.
void flipBitsAndRead(const fs::path& good, const fs::path& bad) {
    const std::string bytes = slurp(good);
    int errors = 0, accepted = 0, problems = 0;
    const bool trace = std::getenv("HAZE_TEST_TRACE") != nullptr; // to find the byte that crashes
    for (std::size_t at : damageOffsets(bytes.size(), 7, 263)) {
        for (int bit : {0, 5}) {
            std::string flipped = bytes;
            flipped[at] = char(flipped[at] ^ (1 << bit));
            spit(bad, flipped);
            if (trace) std::fprintf(stderr, "bit %d of byte %zu\n", bit, at);
            const auto start = std::chrono::steady_clock::now();
            try {
                const Field f = readField(bad.string());
                if (!validate(f).empty()) {
                    std::fprintf(stderr, "bit %d of byte %zu: accepted an invalid field\n", bit, at);
                    ++problems;
                }
                ++accepted;
            } catch (const Error&) {
                ++errors;
            } catch (const std::exception& e) {
                std::fprintf(stderr, "bit %d of byte %zu: non-haze exception: %s\n", bit, at, e.what());
                ++problems;
            }
            try {
                readFieldInfo(bad.string());
            } catch (const Error&) {
            } catch (const std::exception& e) {
                std::fprintf(stderr, "bit %d of byte %zu: readFieldInfo: non-haze exception: %s\n", bit, at, e.what());
                ++problems;
            }
            if (secondsSince(start) > 2.0) {
                std::fprintf(stderr, "bit %d of byte %zu: took %.1f s\n", bit, at, secondsSince(start));
                ++problems;
            }
        }
    }
    // Flips in metadata strings (node name, hashes, JSON) are the accepted ones.
    if (errors <= accepted) {
        std::fprintf(stderr, "only %d errors against %d accepted flips\n", errors, accepted);
        ++problems;
    }
    std::exit(problems == 0 ? 0 : 1);
}

TEST(FieldIo, BitFlippedFilesGiveErrorsNotCrashes) {
    GTEST_FLAG_SET(death_test_style, "threadsafe");
    const fs::path dir = freshDir("flipped");
    for (Compression compression : {Compression::Blosc, Compression::None}) {
        const fs::path good = dir / "good.oof.vdb", bad = dir / "bad.oof.vdb";
        writeField(makeField(FieldKind::ObjectOcclusion, 2, 3, 2, 4, wiggle), good.string(),
                   {StoragePrecision::Float32, compression});
        EXPECT_EXIT(flipBitsAndRead(good, bad), ::testing::ExitedWithCode(0), "")
            << "compression " << int(compression);
    }
}

TEST(FieldIo, VdbPrintListsEveryGrid) {
    const fs::path path = freshDir("vdb_print") / "p.srf.vdb";
    writeField(makeField(FieldKind::SourceRadiance, 3, 3, 2, 4, wiggle), path.string());
    const std::string command = "/usr/bin/vdb_print -l \"" + path.string() + "\" 2>&1";
    FILE* pipe = popen(command.c_str(), "r");
    ASSERT_NE(pipe, nullptr);
    std::string output;
    char buffer[4096];
    while (std::size_t n = std::fread(buffer, 1, sizeof buffer, pipe)) output.append(buffer, n);
    EXPECT_EQ(pclose(pipe), 0) << output;
    for (int n = 0; n < 9; ++n) {
        const std::string name = "sh_0" + std::to_string(n);
        EXPECT_NE(output.find(name), std::string::npos) << name << " missing from:\n" << output;
    }
    EXPECT_NE(output.find("vec3s"), std::string::npos) << output;
    EXPECT_NE(output.find("haze:format"), std::string::npos) << output;
}

// ---- Golden v1.0 files (tests/data/golden/v1.0) ------------------------------
//
// Written ONCE by DISABLED_WriteGoldenV1Files and committed; never regenerated,
// so that a reader change which breaks old assets fails here.

float goldenValue(int i, int j, int k, int c, int n) { return 0.25f * i + 0.125f * j - 0.0625f * k + n + 0.5f * c; }

Field goldenField(FieldKind kind) {
    Field f;
    f.kind = kind;
    f.shOrder = 2;
    f.layout = haze::test::shellLayout(Vec3(0.5, 1.0, -2.0), 0.5, 3, 2, 4, 0.25, 4.0);
    FieldMetadata& m = f.metadata;
    m.generator = "haze golden generator 0.1.0 (tests/format/field_io_test.cpp)";
    m.sourceFile = "golden.gltf";
    m.nodeName = kind == FieldKind::SourceRadiance ? "GoldenLight" : "GoldenOccluder";
    m.sourceMeshHash = sha256Hex(m.nodeName);
    m.bakeParametersJson = R"({"n_phi":4,"n_shells":3,"n_theta":2,"sh_order":2})";
    m.bakeParametersHash = sha256Hex(m.bakeParametersJson);
    m.worldFromObject.translation = Vec3(1, 2, 3);
    m.sigmaT = kind == FieldKind::SourceRadiance ? 0.125 : 0.0;
    m.raysPerSample = 64;
    m.projectionNoise = 0.015625;
    if (kind == FieldKind::ObjectOcclusion) {
        m.farField = FarField::Cap;
        m.farFieldRadius = 0.5;
    }
    m.extra["golden:note"] = std::string("frozen v1.0 test asset; never regenerate");
    f.allocate();
    const int nCoeff = f.coefficientCount();
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 2; ++j)
            for (int k = 0; k < 4; ++k)
                for (int c = 0; c < f.channelCount(); ++c)
                    for (int n = 0; n < nCoeff; ++n) f.sample(i, j, k)[c * nCoeff + n] = goldenValue(i, j, k, c, n);
    return f;
}

TEST(FieldIoGolden, DISABLED_WriteGoldenV1Files) {
    // Run by hand only, then copy into tests/data/golden/v1.0 for a NEW version.
    const fs::path dir = fs::path(HAZE_BINARY_DIR) / "golden-new";
    fs::create_directories(dir);
    writeField(goldenField(FieldKind::ObjectOcclusion), (dir / "golden.oof.vdb").string(),
               {StoragePrecision::Float32, Compression::Blosc});
    writeField(goldenField(FieldKind::SourceRadiance), (dir / "golden.srf.vdb").string(),
               {StoragePrecision::Float16, Compression::Zip});
}

TEST(FieldIoGolden, V1FilesStillLoad) {
    const fs::path dir = fs::path(HAZE_TEST_DATA_DIR) / "golden" / "v1.0";
    for (FieldKind kind : {FieldKind::ObjectOcclusion, FieldKind::SourceRadiance}) {
        const fs::path path = dir / ("golden." + std::string(toString(kind)) + ".vdb");
        const Field f = readField(path.string());
        const Field expected = goldenField(kind);
        expectSameMetadata(expected, f);
        ASSERT_EQ(f.coefficients.size(), expected.coefficients.size());
        // Every value is a multiple of 1/16 below 16: exact in float16 too.
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 2; ++j)
                for (int k = 0; k < 4; ++k)
                    for (int c = 0; c < f.channelCount(); ++c)
                        for (int n = 0; n < 4; ++n)
                            EXPECT_EQ(f.sample(i, j, k)[c * 4 + n], goldenValue(i, j, k, c, n))
                                << path << " (" << i << "," << j << "," << k << ") c" << c << " n" << n;
        const FieldFileInfo info = readFieldInfo(path.string());
        EXPECT_EQ(info.versionMajor, 1);
        EXPECT_EQ(info.versionMinor, 0);
        EXPECT_EQ(info.compression, kind == FieldKind::ObjectOcclusion ? "blosc" : "zip");
        for (const GridInfo& g : info.grids) EXPECT_EQ(g.savedAsHalf, kind == FieldKind::SourceRadiance);
    }
}

// ---- Scalar SRFs (format 2.0, SPEC §6.8) ------------------------------------

/// An SRF of one colour: channel c = colour[c] · s exactly (float32), as the baker makes it.
Field monochromeSrf(std::array<float, 3> colour, int shells = 3, int theta = 4, int phi = 6, int order = 3) {
    Field f = makeField(FieldKind::SourceRadiance, order, shells, theta, phi, wiggle);
    const int reference = int(std::find(colour.begin(), colour.end(), 1.f) - colour.begin());
    const std::size_t n = std::size_t(f.coefficientCount());
    for (std::size_t s = 0; s < f.layout.sampleCount(); ++s)
        for (std::size_t k = 0; k < n; ++k)
            for (int c = 0; c < 3; ++c)
                f.coefficients[(s * 3 + std::size_t(c)) * n + k] =
                    colour[std::size_t(c)] * f.coefficients[(s * 3 + std::size_t(reference)) * n + k];
    f.metadata.srfColour = colour;
    return f;
}

TEST(ScalarSrf, RoundTripsBitExactAsFormat2WithFloatGrids) {
    const fs::path dir = freshDir("scalar-srf");
    const Field f = monochromeSrf({0.8f, 1.f, 0.3f});
    const FieldWriteResult written = writeField(f, (dir / "a.srf.vdb").string());
    EXPECT_TRUE(written.scalarSrf);
    const Field back = readField((dir / "a.srf.vdb").string());
    ASSERT_TRUE(back.metadata.srfColour);
    EXPECT_EQ(*back.metadata.srfColour, *f.metadata.srfColour);
    ASSERT_EQ(back.coefficients.size(), f.coefficients.size());
    for (std::size_t i = 0; i < f.coefficients.size(); ++i) ASSERT_EQ(back.coefficients[i], f.coefficients[i]) << i;
    const FieldFileInfo info = readFieldInfo((dir / "a.srf.vdb").string());
    EXPECT_EQ(info.versionMajor, kFieldFormatMajorScalarSrf);
    EXPECT_EQ(info.versionMinor, 0);
    ASSERT_EQ(info.grids.size(), std::size_t(f.coefficientCount()));
    for (const GridInfo& g : info.grids) EXPECT_EQ(g.valueType, "float");
    // Writing it again gives the same bytes (determinism through the read path).
    writeField(back, (dir / "b.srf.vdb").string());
    EXPECT_EQ(slurp(dir / "a.srf.vdb"), slurp(dir / "b.srf.vdb"));
}

TEST(ScalarSrf, RgbOptionWritesFormat1ThatReadsTheSameValues) {
    const fs::path dir = freshDir("scalar-srf-rgb");
    const Field f = monochromeSrf({1.f, 0.95f, 0.85f}, 16, 16, 32, 4);
    FieldWriteOptions rgb;
    rgb.scalarSrf = false;
    EXPECT_FALSE(writeField(f, (dir / "rgb.srf.vdb").string(), rgb).scalarSrf);
    writeField(f, (dir / "scalar.srf.vdb").string());
    const FieldFileInfo info = readFieldInfo((dir / "rgb.srf.vdb").string());
    EXPECT_EQ(info.versionMajor, kFieldFormatMajorInitial);
    for (const GridInfo& g : info.grids) EXPECT_EQ(g.valueType, "vec3s");
    const Field a = readField((dir / "rgb.srf.vdb").string()), b = readField((dir / "scalar.srf.vdb").string());
    EXPECT_FALSE(a.metadata.srfColour); // 1.0 cannot say it
    EXPECT_EQ(a.coefficients, b.coefficients);
    // One channel stored instead of three (float32, Blosc: the values do not compress).
    const double ratio = double(fs::file_size(dir / "scalar.srf.vdb")) / double(fs::file_size(dir / "rgb.srf.vdb"));
    EXPECT_LT(ratio, 0.45) << ratio;
}

TEST(ScalarSrf, QuantisedChannelsKeepTheBoundAgainstTheBake) {
    const fs::path dir = freshDir("scalar-srf-quantized");
    // A colour whose products round: the bound must hold for the channels as rebuilt.
    const Field f = monochromeSrf({0.7f, 1.f, 0.123456f}, 6, 8, 8, 4);
    FieldWriteOptions options;
    options.precision = StoragePrecision::Float16;
    options.relativeTolerance = 1e-3;
    const FieldWriteResult written = writeField(f, (dir / "q.srf.vdb").string(), options);
    EXPECT_TRUE(written.scalarSrf);
    EXPECT_EQ(written.quantizationTolerance, 1e-3);
    const Field back = readField((dir / "q.srf.vdb").string());
    const ShellError error = measureShellError(f, back);
    EXPECT_LE(error.maxOverDc, 1e-3);
    EXPECT_GT(error.maxOverDc, 1e-5); // it did quantise
    EXPECT_TRUE(validate(back).empty());
}

TEST(ScalarSrf, ChannelsThatAreNotColourTimesScalarAreRefused) {
    const fs::path dir = freshDir("scalar-srf-bad");
    Field f = monochromeSrf({1.f, 0.5f, 0.25f});
    f.coefficients[9 + 5] = std::nextafter(f.coefficients[9 + 5], 10.f); // channel 1, coefficient 5 of sample 0
    EXPECT_NE(errorOf([&] { writeField(f, (dir / "x.srf.vdb").string()); })
                  .find("haze:srf_colour: 1 coefficients are not the colour times the scalar field"),
              std::string::npos);
    Field g = monochromeSrf({1.f, 0.5f, 0.25f});
    g.metadata.srfColour = std::array<float, 3>{0.5f, 0.5f, 0.25f};
    EXPECT_NE(errorOf([&] { writeField(g, (dir / "y.srf.vdb").string()); })
                  .find("with its largest component exactly 1"),
              std::string::npos);
    Field oof = makeField(FieldKind::ObjectOcclusion, 2, 2, 2, 2, wiggle);
    oof.metadata.srfColour = std::array<float, 3>{1.f, 1.f, 1.f};
    EXPECT_NE(errorOf([&] { writeField(oof, (dir / "z.oof.vdb").string()); }).find("applies to SRFs only"),
              std::string::npos);
    EXPECT_FALSE(fs::exists(dir / "x.srf.vdb") || fs::exists(dir / "y.srf.vdb") || fs::exists(dir / "z.oof.vdb"));
}

TEST(ScalarSrf, ReaderRefusesAColourInAVersion1FileAndAColourThatIsNotFloat) {
    const fs::path dir = freshDir("scalar-srf-reader");
    writeField(monochromeSrf({1.f, 0.5f, 0.25f}), (dir / "good.srf.vdb").string());
    rewrite(dir / "good.srf.vdb", dir / "v1.srf.vdb", [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) {
        meta.removeMeta("haze:format_version_major");
        meta.insertMeta("haze:format_version_major", openvdb::Int32Metadata(1));
    });
    EXPECT_EQ(errorOf([&] { readField((dir / "v1.srf.vdb").string()); }),
              (dir / "v1.srf.vdb").string() +
                  ": metadata haze:srf_colour needs format version 2.0 or later (the file says 1.0)");
    rewrite(dir / "good.srf.vdb", dir / "double.srf.vdb", [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) {
        meta.removeMeta("haze:srf_colour");
        meta.insertMeta("haze:srf_colour", openvdb::Vec3DMetadata(openvdb::Vec3d(1, 0.1, 0.25)));
    });
    EXPECT_EQ(errorOf([&] { readField((dir / "double.srf.vdb").string()); }),
              (dir / "double.srf.vdb").string() + ": metadata haze:srf_colour component 1 = 0.100000 is not a float32 value");
    // Without the colour the float grids are not an RGB SRF.
    rewrite(dir / "good.srf.vdb", dir / "nocolour.srf.vdb", [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) {
        meta.removeMeta("haze:srf_colour");
    });
    EXPECT_NE(errorOf([&] { readField((dir / "nocolour.srf.vdb").string()); }).find("has value type float, an srf needs vec3s"),
              std::string::npos);
}

TEST(FieldIoGolden, DISABLED_WriteGoldenV2Files) {
    // Run by hand only, then copy into tests/data/golden/v2.0 for a NEW version.
    const fs::path dir = fs::path(HAZE_BINARY_DIR) / "golden-new-v2";
    fs::create_directories(dir);
    Field f = goldenField(FieldKind::SourceRadiance);
    const std::array<float, 3> colour = {0.5f, 1.f, 0.25f};
    for (std::size_t s = 0; s < f.layout.sampleCount(); ++s)
        for (int c = 0; c < 3; ++c)
            for (int n = 0; n < 4; ++n)
                f.coefficients[(s * 3 + std::size_t(c)) * 4 + std::size_t(n)] =
                    colour[std::size_t(c)] * f.coefficients[(s * 3 + 1) * 4 + std::size_t(n)];
    f.metadata.srfColour = colour;
    writeField(f, (dir / "golden.srf.vdb").string(), {StoragePrecision::Float16, Compression::Zip});
}

TEST(FieldIoGolden, V2ScalarSrfStillLoads) {
    const fs::path path = fs::path(HAZE_TEST_DATA_DIR) / "golden" / "v2.0" / "golden.srf.vdb";
    const Field f = readField(path.string());
    expectSameMetadata(goldenField(FieldKind::SourceRadiance), f);
    ASSERT_TRUE(f.metadata.srfColour);
    const std::array<float, 3> colour = {0.5f, 1.f, 0.25f};
    EXPECT_EQ(*f.metadata.srfColour, colour);
    // Channel 1 of the v1 golden values, times the colour: all exact (multiples of 1/64).
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 2; ++j)
            for (int k = 0; k < 4; ++k)
                for (int c = 0; c < 3; ++c)
                    for (int n = 0; n < 4; ++n)
                        EXPECT_EQ(f.sample(i, j, k)[c * 4 + n], colour[std::size_t(c)] * goldenValue(i, j, k, 1, n))
                            << "(" << i << "," << j << "," << k << ") c" << c << " n" << n;
    const FieldFileInfo info = readFieldInfo(path.string());
    EXPECT_EQ(info.versionMajor, 2);
    EXPECT_EQ(info.versionMinor, 0);
    EXPECT_EQ(info.compression, "zip");
    for (const GridInfo& g : info.grids) EXPECT_TRUE(g.savedAsHalf);
}

// ---- Golden v1.1 / v2.1 files: proxies (SPEC §6.9) ----------------------------

// The proxies of the v1.1 / v2.1 golden files (values exact in binary).
LightProxy goldenLightProxy() {
    LightProxy p;
    p.shape = LightProxy::Shape::Polygons;
    p.polygons = {{{-0.5, 0, -0.25}, {-0.5, 0, 0.25}, {0.5, 0, 0.25}, {0.5, 0, -0.25}}};
    p.fitError = 0.0078125;
    return p;
}

OccluderProxy goldenOccluderProxy() {
    OccluderProxy p;
    p.method = OccluderProxy::Method::Decomposition;
    p.boxes.push_back({{0, 0.75, 0}, {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, {0.5, 0.125, 0.25}});
    p.spheres.push_back({{0, 0.25, 0}, 0.125});
    p.fitError = 0.0625;
    return p;
}

TEST(FieldIoGolden, DISABLED_WriteGoldenProxyFiles) {
    // Run by hand only, then copy into tests/data/golden/v1.1 and v2.1 for a NEW version.
    const fs::path dir = fs::path(HAZE_BINARY_DIR) / "golden-new-proxies";
    fs::create_directories(dir);
    Field oof = goldenField(FieldKind::ObjectOcclusion);
    oof.metadata.occluderProxy = goldenOccluderProxy();
    writeField(oof, (dir / "golden-v1.1.oof.vdb").string(), {StoragePrecision::Float32, Compression::Blosc});
    Field srf = goldenField(FieldKind::SourceRadiance);
    srf.metadata.lightProxy = goldenLightProxy();
    writeField(srf, (dir / "golden-v1.1.srf.vdb").string(), {StoragePrecision::Float16, Compression::Zip});
    Field scalar = goldenField(FieldKind::SourceRadiance);
    const std::array<float, 3> colour = {0.5f, 1.f, 0.25f};
    for (std::size_t s = 0; s < scalar.layout.sampleCount(); ++s)
        for (int c = 0; c < 3; ++c)
            for (int n = 0; n < 4; ++n)
                scalar.coefficients[(s * 3 + std::size_t(c)) * 4 + std::size_t(n)] =
                    colour[std::size_t(c)] * scalar.coefficients[(s * 3 + 1) * 4 + std::size_t(n)];
    scalar.metadata.srfColour = colour;
    scalar.metadata.lightProxy = goldenLightProxy();
    writeField(scalar, (dir / "golden-v2.1.srf.vdb").string(), {StoragePrecision::Float16, Compression::Zip});
}

TEST(FieldIoGolden, ProxyFilesStillLoad) {
    const fs::path golden = fs::path(HAZE_TEST_DATA_DIR) / "golden";
    struct Case {
        const char* path;
        FieldKind kind;
        int major, minor;
    };
    for (const Case& c : {Case{"v1.1/golden.oof.vdb", FieldKind::ObjectOcclusion, 1, 1},
                          Case{"v1.1/golden.srf.vdb", FieldKind::SourceRadiance, 1, 1},
                          Case{"v2.1/golden.srf.vdb", FieldKind::SourceRadiance, 2, 1}}) {
        const std::string path = (golden / c.path).string();
        const Field f = readField(path);
        expectSameMetadata(goldenField(c.kind), f);
        const FieldFileInfo info = readFieldInfo(path);
        EXPECT_EQ(info.versionMajor, c.major) << path;
        EXPECT_EQ(info.versionMinor, c.minor) << path;
        if (c.kind == FieldKind::ObjectOcclusion) {
            ASSERT_TRUE(f.metadata.occluderProxy) << path;
            EXPECT_EQ(encodeOccluderProxy(*f.metadata.occluderProxy), encodeOccluderProxy(goldenOccluderProxy()));
            EXPECT_FALSE(f.metadata.lightProxy);
        } else {
            ASSERT_TRUE(f.metadata.lightProxy) << path;
            EXPECT_EQ(encodeLightProxy(*f.metadata.lightProxy), encodeLightProxy(goldenLightProxy()));
            EXPECT_EQ(f.metadata.srfColour.has_value(), c.major == 2) << path;
        }
        // The coefficients are the v1.0 golden values (channel 1 times the colour for 2.1).
        const std::array<float, 3> colour = {0.5f, 1.f, 0.25f};
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 2; ++j)
                for (int k = 0; k < 4; ++k)
                    for (int ch = 0; ch < f.channelCount(); ++ch)
                        for (int n = 0; n < 4; ++n)
                            EXPECT_EQ(f.sample(i, j, k)[ch * 4 + n],
                                      c.major == 2 ? colour[std::size_t(ch)] * goldenValue(i, j, k, 1, n)
                                                   : goldenValue(i, j, k, ch, n))
                                << path;
    }
}

} // namespace
} // namespace haze
