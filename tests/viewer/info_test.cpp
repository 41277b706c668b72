#include <gtest/gtest.h>

#include "test_util.h"

#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include <nlohmann/json.hpp>

#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/version.h"
#include "haze/view/info.h"

namespace haze::view {
namespace {

namespace fs = std::filesystem;

fs::path freshDir(const std::string& name) { return haze::test::freshDir("info", name); }

std::string slurp(const fs::path& p) { return haze::test::slurp(p); }

/// Exit status of a shell command.
int run(const std::string& command) {
    const int status = std::system(command.c_str());
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string quoted(const fs::path& p) {
    std::string s = "'";
    s += p.string();
    s += '\'';
    return s;
}

/// A small SRF with known coefficients: sample value 1 + 0.5·c on y0, 0.25 on
/// every band-1 coefficient, 0 elsewhere.
Field knownSrf() {
    Field f;
    f.kind = FieldKind::SourceRadiance;
    f.shOrder = 3;
    f.layout = haze::test::shellLayout(Vec3(0, 1, 0), 0.2, 3, 2, 4, 0.5, 4);
    f.metadata.generator = "info test";
    f.metadata.nodeName = "Lamp";
    f.metadata.sourceMeshHash = "abc123";
    f.metadata.bakeParametersJson = R"({"sh_order":3})";
    f.metadata.sigmaT = 0.1;
    f.metadata.extra["studio:tag"] = std::string("hero");
    f.metadata.extra["studio:offset"] = Vec3(1, 2, 3);
    f.allocate();
    for (std::size_t s = 0; s < f.layout.sampleCount(); ++s)
        for (int c = 0; c < 3; ++c) {
            float* p = f.coefficients.data() + s * 27 + std::size_t(c) * 9;
            p[0] = 1 + 0.5f * c;
            p[1] = p[2] = p[3] = 0.25f;
        }
    return f;
}

TEST(Info, JsonReportHasMetadataShapesAndBandEnergy) {
    const fs::path path = freshDir("json") / "lamp.srf.vdb";
    writeField(knownSrf(), path.string());
    const InfoReport report = describeFieldFile(path.string(), {true, false});
    EXPECT_TRUE(report.valid) << report.problem;
    const auto j = nlohmann::ordered_json::parse(report.output);
    EXPECT_EQ(j.begin().key(), "generator");
    EXPECT_EQ(std::next(j.begin()).key(), "schema_version");
    EXPECT_EQ(j["schema_version"], kJsonSchemaVersion);
    EXPECT_EQ(j["kind"], "srf");
    EXPECT_EQ(j["sh_order"], 3);
    EXPECT_EQ(j["file_size_bytes"], std::int64_t(fs::file_size(path)));
    EXPECT_EQ(j["layout"]["n_phi"], 4);
    EXPECT_EQ(j["provenance"]["node_name"], "Lamp");
    EXPECT_EQ(j["extra"]["studio:tag"], "hero");
    EXPECT_EQ(j["grids"].size(), 9u);
    EXPECT_EQ(j["grids"][4]["name"], "sh_04");
    EXPECT_EQ(j["grids"][4]["active_voxels"], 24);
    // Band 0: (1 + 0.5c)²; band 1: 3 · 0.25²; band 2: 0 — identical at every sample.
    const auto& energy = j["statistics"]["band_energy"];
    for (int c = 0; c < 3; ++c) {
        EXPECT_DOUBLE_EQ(energy[0][c].get<double>(), (1 + 0.5 * c) * (1 + 0.5 * c));
        EXPECT_DOUBLE_EQ(energy[1][c].get<double>(), 3 * 0.0625);
        EXPECT_DOUBLE_EQ(energy[2][c].get<double>(), 0.0);
    }
    EXPECT_EQ(j["statistics"]["coefficient_range"][0]["max"][2], 2.0);
    EXPECT_EQ(j["validation"]["valid"], true);
}

TEST(Info, TextReportNamesTheEssentials) {
    const fs::path path = freshDir("text") / "lamp.srf.vdb";
    writeField(knownSrf(), path.string(), {StoragePrecision::Float16, Compression::Zip});
    const InfoReport report = describeFieldFile(path.string());
    EXPECT_TRUE(report.valid);
    for (const char* fragment : {"haze-field 1.0, float16, zip compression", "SH order 3 (9 coefficients)",
                                 "3 shells x 2 theta x 4 phi = 24 samples", "sh_08  vec3s  24 voxels",
                                 "l=1  0.1875 0.1875 0.1875", "studio:tag = \"hero\"", "validation:        OK"})
        EXPECT_NE(report.output.find(fragment), std::string::npos) << fragment << " missing from:\n" << report.output;
}

TEST(Info, MixedPrecisionFileReportsEachGrid) {
    // Quantised float16 with ε = 1e-3: sh_04 holds values ~5× the shell's DC,
    // where half's spacing (2⁻⁸·DC) misses the bound, so only sh_04 is float32
    // (format/SPEC.md §6.5).
    Field f = knownSrf();
    for (std::size_t s = 0; s < f.layout.sampleCount(); ++s)
        for (int c = 0; c < 3; ++c) {
            float* p = f.coefficients.data() + s * 27 + std::size_t(c) * 9;
            p[4] = p[0] * (5.0013f + 0.01f * float(s));
        }
    const fs::path path = freshDir("mixed") / "lamp.srf.vdb";
    const FieldWriteResult written = writeField(f, path.string(), {StoragePrecision::Float16, Compression::Blosc, 1e-3});
    ASSERT_EQ(written.gridSavedAsHalf, std::vector<bool>({true, true, true, true, false, true, true, true, true}));

    const InfoReport text = describeFieldFile(path.string());
    EXPECT_TRUE(text.valid) << text.problem;
    for (const char* fragment : {"haze-field 1.0, mixed (8 of 9 grids float16) quantized", "sh_03  vec3s  24 voxels  [0,0,0]-[2,1,3]  half",
                                 "sh_04  vec3s  24 voxels  [0,0,0]-[2,1,3]  min"})
        EXPECT_NE(text.output.find(fragment), std::string::npos) << fragment << " missing from:\n" << text.output;
    const auto j = nlohmann::json::parse(describeFieldFile(path.string(), {true, true}).output);
    EXPECT_EQ(j["storage"], "mixed");
    for (int n = 0; n < 9; ++n) EXPECT_EQ(j["grids"][n]["saved_as_half"], n != 4) << n;
}

TEST(Info, CorruptedCoefficientsMakeAnInvalidReport) {
    const fs::path dir = freshDir("corrupt");
    const fs::path path = dir / "lamp.srf.vdb";
    writeField(knownSrf(), path.string(), {StoragePrecision::Float32, Compression::None});
    std::string bytes = slurp(path);
    bytes[bytes.size() - 2] ^= 0x10; // inside the last grid's voxel values
    std::ofstream(path, std::ios::binary | std::ios::trunc).write(bytes.data(), std::streamsize(bytes.size()));
    const InfoReport report = describeFieldFile(path.string(), {true, false});
    EXPECT_FALSE(report.valid);
    EXPECT_NE(report.problem.find("grid data do not match haze:grid_sha256"), std::string::npos) << report.problem;
    const auto j = nlohmann::json::parse(report.output);
    EXPECT_EQ(j["validation"]["valid"], false);
    EXPECT_TRUE(j["statistics"].is_null());
    // Metadata only: the header is fine, the data is not looked at.
    EXPECT_TRUE(describeFieldFile(path.string(), {false, true}).valid);
}

TEST(Info, UnreadableFileThrowsNamingIt) {
    const fs::path path = freshDir("unreadable") / "nothing.oof.vdb";
    try {
        describeFieldFile(path.string());
        FAIL();
    } catch (const Error& e) {
        EXPECT_EQ(std::string(e.what()), path.string() + ": cannot open: no such file");
    }
}

/// End to end: the tool's JSON validates against schemas/field-metadata.schema.json
/// (python3-jsonschema), for a valid and for an invalid asset.
TEST(HazeViewInfo, JsonValidatesAgainstTheSchema) {
    const fs::path dir = freshDir("schema");
    const fs::path good = dir / "lamp.srf.vdb", bad = dir / "broken.srf.vdb";
    Field oof = knownSrf();
    writeField(oof, good.string());
    writeField(oof, bad.string(), {StoragePrecision::Float32, Compression::None});
    std::string bytes = slurp(bad);
    bytes[bytes.size() - 2] ^= 0x10;
    std::ofstream(bad, std::ios::binary | std::ios::trunc).write(bytes.data(), std::streamsize(bytes.size()));

    const fs::path schema = fs::path(HAZE_SOURCE_DIR) / "schemas" / "field-metadata.schema.json";
    const std::string validator = "/usr/bin/python3 -c 'import json,sys,jsonschema; "
                                  "jsonschema.Draft7Validator.check_schema(json.load(open(sys.argv[1]))); "
                                  "jsonschema.validate(json.load(open(sys.argv[2])), json.load(open(sys.argv[1])))' ";
    for (const auto& [asset, expectedExit] : {std::pair{good, 0}, std::pair{bad, 1}}) {
        const fs::path out = dir / (asset.stem().string() + ".json"), err = dir / (asset.stem().string() + ".err");
        EXPECT_EQ(run(std::string(HAZE_VIEW_EXE) + " info --json " + quoted(asset) + " > " + quoted(out) + " 2> " +
                      quoted(err)),
                  expectedExit)
            << slurp(err);
        EXPECT_EQ(run(validator + quoted(schema) + " " + quoted(out) + " 2>&1"), 0)
            << "schema validation failed for " << out << ":\n" << slurp(out);
    }
    EXPECT_NE(slurp(dir / "broken.srf.err").find("invalid"), std::string::npos);
}

TEST(HazeViewInfo, ExitCodesAndMessages) {
    const fs::path dir = freshDir("exit");
    const fs::path out = dir / "out.txt", err = dir / "err.txt";
    const std::string exe = HAZE_VIEW_EXE;
    const std::string redirect = " > " + quoted(out) + " 2> " + quoted(err);
    EXPECT_EQ(run(exe + " --help" + redirect), 0);
    EXPECT_NE(slurp(out).find("info"), std::string::npos);
    EXPECT_NE(slurp(out).find("Exit codes"), std::string::npos);
    EXPECT_EQ(run(exe + " --version" + redirect), 0);
    EXPECT_NE(slurp(out).find(std::string("writes haze-field ") + std::to_string(kFieldFormatMajor) + "." +
                              std::to_string(kFieldFormatMinor)),
              std::string::npos)
        << slurp(out);
    EXPECT_EQ(run(exe + " info --help" + redirect), 0);
    EXPECT_NE(slurp(out).find("--json"), std::string::npos);
    EXPECT_EQ(run(exe + " info" + redirect), 2);      // missing FILE
    EXPECT_EQ(run(exe + " frobnicate" + redirect), 2); // unknown command
    EXPECT_EQ(run(exe + redirect), 2);
    const fs::path text = dir / "x.oof.vdb";
    std::ofstream(text) << "not a volume";
    EXPECT_EQ(run(exe + " info " + quoted(text) + redirect), 1);
    EXPECT_EQ(slurp(err), "haze-view: " + text.string() + ": not an OpenVDB file (bad magic)\n");
}

} // namespace
} // namespace haze::view

namespace haze::view {
namespace {

// The proxies of the golden 1.1/2.1 files (format/SPEC.md §6.9) in the text
// report, in the JSON (validated against the schema) and what renderers do.
TEST(HazeViewInfo, ProxiesAreReported) {
    const fs::path golden = fs::path(HAZE_TEST_DATA_DIR) / "golden";
    const InfoReport srf = describeFieldFile((golden / "v2.1" / "golden.srf.vdb").string());
    EXPECT_NE(srf.output.find("light proxy:       polygons (1 polygon, 4 vertices, one-sided), fit error 0.00781"),
              std::string::npos)
        << srf.output;
    const InfoReport oldSrf = describeFieldFile((golden / "v2.0" / "golden.srf.vdb").string());
    EXPECT_NE(oldSrf.output.find("light proxy:       none stored (format 1.0/2.0): renderers use the plain SH path"),
              std::string::npos)
        << oldSrf.output;
    const InfoReport oof = describeFieldFile((golden / "v1.1" / "golden.oof.vdb").string());
    EXPECT_NE(oof.output.find("occluder proxy:    "), std::string::npos) << oof.output;

    const fs::path dir = freshDir("proxies");
    const fs::path schema = fs::path(HAZE_SOURCE_DIR) / "schemas" / "field-metadata.schema.json";
    const std::string validator = "/usr/bin/python3 -c 'import json,sys,jsonschema; "
                                  "jsonschema.validate(json.load(open(sys.argv[2])), json.load(open(sys.argv[1])))' ";
    for (const char* file : {"v2.1/golden.srf.vdb", "v1.1/golden.oof.vdb"}) {
        const fs::path out = dir / (std::string(file).substr(0, 4) + ".json");
        ASSERT_EQ(run(std::string(HAZE_VIEW_EXE) + " info --json " + quoted(golden / file) + " > " + quoted(out)), 0);
        EXPECT_EQ(run(validator + quoted(schema) + " " + quoted(out) + " 2>&1"), 0) << slurp(out);
        const nlohmann::json j = nlohmann::json::parse(slurp(out));
        const char* key = std::string(file).find("srf") != std::string::npos ? "light_proxy" : "occluder_proxy";
        ASSERT_TRUE(j.contains(key)) << file;
        EXPECT_EQ(j[key]["renderers_use"], "proxy") << file;
    }
}

} // namespace
} // namespace haze::view
