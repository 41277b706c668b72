// The asset half of the bad-input corpus (tests/data/bad/*.vdb, rows of
// expected.tsv run through `haze-view info`) and the seeds of the
// field_reader fuzz target (tests/fuzz/corpus/field_reader/).
//
// The damaged files are made from a valid asset written by haze::writeField
// and then edited with OpenVDB directly (the writer refuses to write them).
// OpenVDB stamps every file with a random UUID, so the files are not
// byte-reproducible: the checked-in ones are used, and HAZE_REGENERATE_CORPUS=1
// rewrites them.
#include <gtest/gtest.h>

#include "test_util.h"

#include <cstdio>

#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>

#include <array>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <set>

#include "bad_input_corpus.h"
#include "format/field_fixtures.h"
#include "format/vdb_rewrite.h"
#include "fuzz/field_reader_target.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"

namespace {

namespace fs = std::filesystem;
namespace corpus = haze::test::corpus;
using haze::Field;
using haze::FieldKind;

/// A small valid field: 2 shells × 2 × 3 directions.
Field smallField(FieldKind kind, int order = 2, int nShells = 2, int nTheta = 2, int nPhi = 3) {
    Field f;
    f.kind = kind;
    f.shOrder = order;
    f.layout = haze::test::shellLayout(haze::Vec3(0, 1, 0), 0.5, nShells, nTheta, nPhi, 0.25, 4);
    f.metadata.generator = "haze bad_asset_corpus_test";
    f.metadata.sourceFile = "corpus.gltf";
    f.metadata.nodeName = kind == FieldKind::SourceRadiance ? "Lamp" : "Table";
    f.metadata.sourceMeshHash = "00112233445566778899aabbccddeeff";
    f.metadata.bakeParametersHash = "ffeeddccbbaa99887766554433221100";
    f.metadata.bakeParametersJson = R"({"sh_order":2})";
    f.metadata.sigmaT = kind == FieldKind::SourceRadiance ? 0.1 : 0.0;
    f.metadata.raysPerSample = 64;
    f.allocate();
    for (std::size_t n = 0; n < f.coefficients.size(); ++n) f.coefficients[n] = float(std::sin(0.7 * double(n)) + 0.25);
    return f;
}

/// Rewrites `in` through OpenVDB as `out` (zip, to stay small). With
/// `dropHashes` the content hashes go and the grid hashes are resealed, so
/// the defect the file is about, not a hash mismatch, is what a reader finds.
void rewrite(const fs::path& in, const fs::path& out,
             const std::function<void(openvdb::MetaMap&, openvdb::GridPtrVec&)>& edit, bool dropHashes = false) {
    haze::testing::rewriteAsset(in, out, edit,
                                {.zip = true, .resealGridHashes = dropHashes, .dropCoefficientHash = dropHashes});
}

void spit(const fs::path& path, const std::string& bytes) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), std::streamsize(bytes.size()));
}

const haze::FieldWriteOptions kPlain{haze::StoragePrecision::Float32, haze::Compression::None};
const haze::FieldWriteOptions kZip{haze::StoragePrecision::Float32, haze::Compression::Zip};

/// Writes every .vdb file of the corpus into `dir`.
void generateBadAssets(const fs::path& dir) {
    const fs::path good = dir / "good.tmp-src.oof.vdb", goodSrf = dir / "good.tmp-src.srf.vdb";
    const fs::path plain = dir / "plain.tmp-src.oof.vdb";
    // Order 1 (one grid): every OpenVDB grid carries ~10 KiB of node masks
    // whatever its size, and each corpus file stays below 20 KiB.
    haze::writeField(smallField(FieldKind::ObjectOcclusion, 1), good.string(), kZip);
    haze::writeField(smallField(FieldKind::SourceRadiance, 1), goodSrf.string(), kZip);
    // Order 1, uncompressed: the coefficient bytes are in the file as they are.
    haze::writeField(smallField(FieldKind::ObjectOcclusion, 1), plain.string(), kPlain);
    const std::string bytes = corpus::slurp(good);

    // truncated: the good OOF cut in the middle of its grids
    spit(dir / "vdb-truncated.oof.vdb", bytes.substr(0, bytes.size() / 2));
    // bit-flipped magic number
    {
        std::string b = bytes;
        b[0] = char(b[0] ^ 0x10);
        spit(dir / "vdb-bitflip-magic.oof.vdb", b);
    }
    // bit-flipped coefficient: coefficient 0 is sin(0) + 0.25 = 0.25; flip a
    // mantissa bit of its stored float (uncompressed storage)
    {
        std::string b = corpus::slurp(plain);
        const float marker = 0.25f;
        const std::size_t at = b.find(std::string(reinterpret_cast<const char*>(&marker), 4));
        ASSERT_NE(at, std::string::npos);
        b[at] = char(b[at] ^ 0x01);
        spit(dir / "vdb-bitflip-coefficient.oof.vdb", b);
    }
    // empty file
    spit(dir / "vdb-empty.oof.vdb", "");
    // a plain OpenVDB file, not a haze asset
    {
        openvdb::initialize();
        auto grid = openvdb::FloatGrid::create(0.0f);
        grid->setName("density");
        grid->tree().setValue(openvdb::Coord(0, 0, 0), 1.0f);
        openvdb::io::File(( dir / "vdb-not-haze.vdb").string()).write({grid});
    }
    // an OOF whose grids hold vec3s (SRF data)
    rewrite(goodSrf, dir / "vdb-wrong-grid-type.oof.vdb", [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) {
        meta.removeMeta("haze:kind");
        meta.insertMeta("haze:kind", openvdb::StringMetadata("oof"));
        meta.removeMeta("haze:sigma_t");
        meta.insertMeta("haze:sigma_t", openvdb::DoubleMetadata(0.0));
    });
    // an OOF that says SH order 2 (4 grids) and holds 1
    rewrite(good, dir / "vdb-wrong-grid-count.oof.vdb", [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) {
        meta.removeMeta("haze:sh_order");
        meta.insertMeta("haze:sh_order", openvdb::Int32Metadata(2));
    }, true);
    // haze:n_shells missing
    rewrite(good, dir / "vdb-missing-metadata.oof.vdb",
            [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) { meta.removeMeta("haze:n_shells"); });
    // a NaN and an inf coefficient (hash removed, so validation is what sees them)
    rewrite(good, dir / "vdb-non-finite.oof.vdb", [](openvdb::MetaMap& meta, openvdb::GridPtrVec& grids) {
        meta.removeMeta("haze:coefficient_sha256");
        auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(grids[0]);
        grid->tree().setValue(openvdb::Coord(1, 0, 2), std::numeric_limits<float>::quiet_NaN());
        grid->tree().setValue(openvdb::Coord(0, 1, 0), std::numeric_limits<float>::infinity());
    }, true);
    // written by another tool without the grid hashes: not parsed (SPEC §6.3)
    rewrite(good, dir / "vdb-no-grid-hash.oof.vdb",
            [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) { meta.removeMeta("haze:grid_sha256"); });
    // 0 shells
    rewrite(good, dir / "vdb-zero-shells.oof.vdb", [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) {
        meta.removeMeta("haze:n_shells");
        meta.insertMeta("haze:n_shells", openvdb::Int32Metadata(0));
    });
    // 10^9 directions per shell
    rewrite(good, dir / "vdb-huge-directions.oof.vdb", [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) {
        meta.removeMeta("haze:n_theta");
        meta.insertMeta("haze:n_theta", openvdb::Int32Metadata(1000000000));
    });
    // SH order 1000
    rewrite(good, dir / "vdb-huge-sh-order.oof.vdb", [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) {
        meta.removeMeta("haze:sh_order");
        meta.insertMeta("haze:sh_order", openvdb::Int32Metadata(1000));
    });
    // a future major version
    rewrite(good, dir / "vdb-newer-major.oof.vdb", [](openvdb::MetaMap& meta, openvdb::GridPtrVec&) {
        meta.removeMeta("haze:format_version_major");
        meta.insertMeta("haze:format_version_major", openvdb::Int32Metadata(3));
    });
    fs::remove(good);
    fs::remove(goodSrf);
    fs::remove(plain);
}

/// The field_reader seeds: small valid assets of every kind, storage and compression.
void generateFieldReaderSeeds(const fs::path& dir) {
    haze::writeField(smallField(FieldKind::ObjectOcclusion, 1, 2, 1, 1), (dir / "seed-oof-order1-plain.vdb").string(), kPlain);
    haze::writeField(smallField(FieldKind::ObjectOcclusion), (dir / "seed-oof-order2-blosc.vdb").string());
    haze::writeField(smallField(FieldKind::SourceRadiance, 1), (dir / "seed-srf-order1-blosc-half.vdb").string(),
                     {haze::StoragePrecision::Float16, haze::Compression::Blosc});
    haze::writeField(smallField(FieldKind::SourceRadiance), (dir / "seed-srf-order2-zip-half.vdb").string(),
                     {haze::StoragePrecision::Float16, haze::Compression::Zip});
    // A scalar SRF (format 2.0): channels 0.5 ×, 1 ×, 0.25 × channel 1.
    Field scalar = smallField(FieldKind::SourceRadiance);
    const std::size_t n = std::size_t(scalar.coefficientCount());
    for (std::size_t sample = 0; sample < scalar.layout.sampleCount(); ++sample)
        for (std::size_t k = 0; k < n; ++k) {
            float* v = scalar.coefficients.data() + sample * 3 * n;
            v[k] = 0.5f * v[n + k];
            v[2 * n + k] = 0.25f * v[n + k];
        }
    scalar.metadata.srfColour = std::array<float, 3>{0.5f, 1.f, 0.25f};
    haze::writeField(scalar, (dir / "seed-srf-order2-scalar-blosc.vdb").string());
}

fs::path seedDir() { return fs::path(HAZE_SOURCE_DIR) / "tests" / "fuzz" / "corpus" / "field_reader"; }

TEST(BadAssetCorpus, Generator) {
    if (!corpus::regenerating()) {
        // The checked-in files are the corpus; regenerating is explicit.
        for (const corpus::Row& row : corpus::readTable())
            if (row.tool() == "haze-view") {
                EXPECT_TRUE(fs::exists(corpus::badDir() / row.file)) << row.file;
            }
        GTEST_SKIP() << "set HAZE_REGENERATE_CORPUS=1 to rewrite tests/data/bad/*.vdb and the field_reader seeds";
    }
    fs::create_directories(corpus::badDir());
    generateBadAssets(corpus::badDir());
    fs::create_directories(seedDir());
    generateFieldReaderSeeds(seedDir());
}

TEST(BadAssetCorpus, FilesAreTiny) {
    for (const auto& entry : fs::directory_iterator(corpus::badDir()))
        EXPECT_LT(fs::file_size(entry.path()), 20u * 1024) << entry.path();
}

/// The library gives each file's expected message (readField reads everything;
/// readFieldInfo, which stops at the grid descriptors, fails the same way or,
/// for damage inside the voxel data, not at all).
TEST(BadAssetCorpus, ReaderGivesTheExpectedMessage) {
    int checked = 0;
    for (const corpus::Row& row : corpus::readTable()) {
        if (row.tool() != "haze-view") continue;
        ++checked;
        const std::string path = (corpus::badDir() / row.file).string();
        const std::string expected = corpus::replaceAll(row.message, "{file}", path);
        std::string actual = "(no error)";
        try {
            haze::readField(path);
        } catch (const haze::Error& e) {
            actual = e.what();
        }
        EXPECT_NE(actual.find(expected), std::string::npos)
            << "expected.tsv:" << row.line << "\n  expected: " << expected << "\n  actual:   " << actual;
        try {
            haze::readFieldInfo(path);
        } catch (const haze::Error& e) {
            EXPECT_NE(std::string(e.what()).find(path + ": "), std::string::npos) << e.what();
        }
    }
    EXPECT_GT(checked, 0);
}

/// `haze-view info FILE` exits 1 with the message (once haze-view has `info`).
TEST(BadAssetCorpus, HazeViewInfoRefusesEveryFile) {
    const std::string probe = std::string(HAZE_VIEW_EXE) + " info --help >/dev/null 2>&1";
    if (std::system(probe.c_str()) != 0) GTEST_SKIP() << "haze-view has no `info` command yet";
    corpus::checkRows("haze-view", HAZE_VIEW_EXE);
}

/// Every seed and every saved crash input of the field_reader fuzz target
/// replays cleanly in the ordinary (and the sanitizer) suite.
TEST(FieldReaderFuzzCorpus, Replays) {
    ASSERT_TRUE(fs::is_directory(seedDir())) << seedDir();
    int n = 0;
    for (const auto& entry : fs::directory_iterator(seedDir())) {
        SCOPED_TRACE(entry.path().string());
        EXPECT_NO_THROW(haze::fuzz::checkFieldFile(entry.path().string()));
        ++n;
    }
    EXPECT_GE(n, 4);
    // The seeds themselves are valid assets.
    for (const char* seed : {"seed-oof-order1-plain.vdb", "seed-oof-order2-blosc.vdb", "seed-srf-order2-zip-half.vdb",
                             "seed-srf-order1-blosc-half.vdb", "seed-srf-order2-scalar-blosc.vdb"})
        EXPECT_NO_THROW(haze::readField((seedDir() / seed).string())) << seed;
}

} // namespace
