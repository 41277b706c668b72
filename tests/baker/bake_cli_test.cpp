// haze-bake end to end: good files bake, bad files are refused cleanly
// (exit 1, one clear line naming the file, nothing written).
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bake_fixtures.h"
#include "test_util.h"
#include "haze/format/version.h"

namespace {

namespace fs = std::filesystem;

struct RunResult {
    int exitCode = -1;
    std::string out, err;
};

std::string readText(const std::string& path) { return haze::test::slurp(path); }

RunResult run(const std::string& arguments) {
    // CTest runs test cases as parallel processes: one capture file each.
    const std::string stem = fs::temp_directory_path().string() + "/haze-bake-cli-" + std::to_string(::getpid());
    const std::string outPath = stem + ".out", errPath = stem + ".err";
    const std::string command = std::string(HAZE_BAKE_EXE) + " " + arguments + " >" + outPath + " 2>" + errPath;
    const int status = std::system(command.c_str());
    RunResult r;
    r.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = readText(outPath);
    r.err = readText(errPath);
    return r;
}

const std::string kSmall = " --shells 2 --theta 4 --phi 4 --rays 64 -q";

std::string base64(const std::string& bytes) {
    static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    std::size_t i = 0;
    for (; i + 2 < bytes.size(); i += 3) {
        const unsigned v = (unsigned char)bytes[i] << 16 | (unsigned char)bytes[i + 1] << 8 | (unsigned char)bytes[i + 2];
        out += {table[v >> 18], table[(v >> 12) & 63], table[(v >> 6) & 63], table[v & 63]};
    }
    if (i + 1 == bytes.size()) {
        const unsigned v = (unsigned char)bytes[i] << 16;
        out += {table[v >> 18], table[(v >> 12) & 63], '=', '='};
    } else if (i + 2 == bytes.size()) {
        const unsigned v = (unsigned char)bytes[i] << 16 | (unsigned char)bytes[i + 1] << 8;
        out += {table[v >> 18], table[(v >> 12) & 63], table[(v >> 6) & 63], '='};
    }
    return out;
}

/// A one-mesh glTF with float positions and u32 indices in an embedded buffer.
nlohmann::json gltfWithMesh(const std::vector<float>& positions, const std::vector<std::uint32_t>& indices,
                            bool emissive, const std::string& name = "Thing") {
    std::string buffer(reinterpret_cast<const char*>(positions.data()), positions.size() * 4);
    buffer.append(reinterpret_cast<const char*>(indices.data()), indices.size() * 4);
    nlohmann::json material = {{"name", "m"}};
    if (emissive) material["emissiveFactor"] = {1.0, 1.0, 1.0};
    return {{"asset", {{"version", "2.0"}}},
            {"scene", 0},
            {"scenes", {{{"nodes", {0}}, {"extras", {{"haze", {{"medium", {{"sigma_t", 0.1}}}}}}}}}},
            {"nodes", {{{"name", name}, {"mesh", 0}}}},
            {"meshes", {{{"primitives", {{{"attributes", {{"POSITION", 0}}}, {"indices", 1}, {"material", 0}}}}}}},
            {"materials", {material}},
            {"buffers", {{{"byteLength", buffer.size()},
                          {"uri", "data:application/octet-stream;base64," + base64(buffer)}}}},
            {"bufferViews", {{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", positions.size() * 4}},
                             {{"buffer", 0}, {"byteOffset", positions.size() * 4}, {"byteLength", indices.size() * 4}}}},
            {"accessors", {{{"bufferView", 0}, {"componentType", 5126}, {"count", positions.size() / 3}, {"type", "VEC3"}},
                           {{"bufferView", 1}, {"componentType", 5125}, {"count", indices.size()}, {"type", "SCALAR"}}}}};
}

const std::vector<float> kQuad = {-1, 0, 1, 1, 0, 1, 1, 0, -1, -1, 0, -1};
const std::vector<std::uint32_t> kQuadIndices = {0, 1, 2, 0, 2, 3};

std::string writeScene(const std::string& name, const nlohmann::json& gltf) {
    const std::string dir = haze::test::freshDirectory("cli-in-" + name);
    const std::string path = dir + "/" + name + ".gltf";
    std::ofstream(path) << gltf.dump();
    return path;
}

void expectRefused(const std::string& scene, const std::vector<std::string>& messageParts, const std::string& tag) {
    const std::string out = haze::test::freshDirectory("cli-out-" + tag);
    const RunResult r = run(scene + " -o " + out + kSmall);
    EXPECT_EQ(r.exitCode, 1) << tag << ": " << r.err;
    // Exactly one error line (warnings before it are fine).
    std::istringstream lines(r.err);
    std::string line, error;
    int errors = 0;
    while (std::getline(lines, line))
        if (line.rfind("haze-bake: warning: ", 0) != 0) ++errors, error = line;
    EXPECT_EQ(errors, 1) << tag << ": one error line expected: " << r.err;
    EXPECT_EQ(error.rfind("haze-bake: ", 0), 0u) << r.err;
    for (const std::string& part : messageParts) EXPECT_NE(r.err.find(part), std::string::npos) << tag << ": " << r.err;
    EXPECT_TRUE(fs::is_empty(out)) << tag << ": something was written";
}

// bad/zero-sized-bin-chunk-issue-440.glb is a conformant file: tinygltf's own
// regression test for issue 440 REQUIREs that it loads (the spec only says a
// BIN chunk SHOULD be omitted when empty), and it holds one valid triangle.
// Refusing it would refuse a valid asset, so it is baked like the good ones.
TEST(BakeCli, GoodTinygltfFilesBake) {
    for (const std::string name : {"good/Cube.gltf", "good/box01.glb", "bad/zero-sized-bin-chunk-issue-440.glb"}) {
        const std::string out = haze::test::freshDirectory("cli-good-" + fs::path(name).stem().string());
        const RunResult r = run(std::string(HAZE_SHARED_TESTDATA_DIR) + "/tinygltf/" + name + " -o " + out +
                                kSmall + " --json");
        ASSERT_EQ(r.exitCode, 0) << name << ": " << r.err;
        ASSERT_TRUE(fs::exists(out + "/manifest.json"));
        const auto manifest = nlohmann::json::parse(readText(out + "/manifest.json"));
        const auto& assets = manifest["jobs"][0]["assets"];
        ASSERT_GE(assets.size(), 1u);
        std::istringstream lines(r.out);
        std::string line;
        std::size_t records = 0;
        while (std::getline(lines, line)) {
            const auto event = nlohmann::json::parse(line);
            if (event["event"] != "asset_written") continue;
            EXPECT_TRUE(fs::exists(out + "/" + event["asset"]["path"].get<std::string>())) << line;
            ++records;
        }
        EXPECT_EQ(records, assets.size());
        for (const auto& asset : assets) EXPECT_EQ(asset["kind"], "oof"); // no emitters in these files

        // The manifest validates against its schema.
        const std::string command = "/usr/bin/python3 -c \"import json,sys,jsonschema; "
                                    "jsonschema.validate(json.load(open(sys.argv[1])), json.load(open(sys.argv[2])))\" " +
                                    out + "/manifest.json " + HAZE_SOURCE_DIR + "/schemas/bake-manifest.schema.json";
        EXPECT_EQ(std::system(command.c_str()), 0) << "manifest does not validate";
    }
}

TEST(BakeCli, ExampleSceneBakesWithLightAndOccluders) {
    const std::string out = haze::test::freshDirectory("cli-example");
    const RunResult r = run(std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf -o " + out + kSmall);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    for (const char* file : {"AreaLight.srf.vdb", "AreaLight.oof.vdb", "Table.oof.vdb", "Floor.oof.vdb", "manifest.json"})
        EXPECT_TRUE(fs::exists(out + "/" + file)) << file;
}

TEST(BakeCli, AutomaticEstimatorIsRecordedAndTheManifestValidates) {
    // Without --rays the automatic mode piloted both estimators; the
    // example's planar light and its occluders are far cheaper by
    // quadrature and silhouette cells at the default noise target.
    const std::string out = haze::test::freshDirectory("cli-auto");
    const RunResult r = run(std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf -o " + out +
                            " --shells 3 --theta 8 --phi 8 -q");
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const nlohmann::json manifest = nlohmann::json::parse(readText(out + "/manifest.json"));
    int assets = 0;
    for (const auto& asset : manifest["jobs"][0]["assets"]) {
        ++assets;
        const bool srf = asset["kind"] == "srf";
        EXPECT_EQ(asset["parameters"]["estimator"], srf ? "quadrature" : "silhouette-cells") << asset["name"];
        EXPECT_EQ(asset["parameters"]["estimator_requested"], "auto");
        EXPECT_LE(asset["projection_noise"].get<double>(), 1e-3) << asset["name"];
        if (srf) {
            EXPECT_EQ(asset["rays_per_sample"], 0); // a planar light never hides itself
        }
    }
    EXPECT_EQ(assets, 4);
    const std::string command = "/usr/bin/python3 -c \"import json,sys,jsonschema; "
                                "jsonschema.validate(json.load(open(sys.argv[1])), json.load(open(sys.argv[2])))\" " +
                                out + "/manifest.json " + HAZE_SOURCE_DIR + "/schemas/bake-manifest.schema.json";
    EXPECT_EQ(std::system(command.c_str()), 0) << "manifest does not validate";
    // --estimator monte-carlo keeps the randomised estimators.
    const std::string mc = haze::test::freshDirectory("cli-monte-carlo");
    ASSERT_EQ(run(std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf -o " + mc + kSmall +
                  " --estimator monte-carlo --only AreaLight")
                  .exitCode,
              0);
    // Named: a range-for over a member of a temporary would outlive it.
    const nlohmann::json mcManifest = nlohmann::json::parse(readText(mc + "/manifest.json"));
    for (const auto& asset : mcManifest["jobs"][0]["assets"])
        EXPECT_EQ(asset["parameters"]["estimator"], asset["kind"] == "srf" ? "monte-carlo-mis" : "monte-carlo-cone");
}

TEST(BakeCli, BadTinygltfFilesAreRefused) {
    const fs::path bad = fs::path(HAZE_SHARED_TESTDATA_DIR) / "tinygltf" / "bad";
    int count = 0;
    for (const auto& entry : fs::directory_iterator(bad)) {
        const std::string ext = entry.path().extension().string();
        if (ext != ".gltf" && ext != ".glb") continue;
        if (entry.path().filename() == "zero-sized-bin-chunk-issue-440.glb") continue; // valid: see above
        expectRefused(entry.path().string(), {entry.path().filename().string()}, entry.path().stem().string());
        ++count;
    }
    EXPECT_EQ(count, 6);
}

TEST(BakeCli, MissingFileIsRefused) {
    expectRefused("/nonexistent/nope.gltf", {"/nonexistent/nope.gltf"}, "missing");
}

TEST(BakeCli, OutOfRangeIndicesAreRefused) {
    const std::string scene = writeScene("indices", gltfWithMesh(kQuad, {0, 1, 2, 0, 2, 7}, false));
    expectRefused(scene, {"indices.gltf", "7"}, "indices"); // index 7, 4 vertices
}

TEST(BakeCli, NanVerticesAreRefused) {
    std::vector<float> positions = kQuad;
    positions[4] = std::numeric_limits<float>::quiet_NaN(); // vertex 1, y
    const std::string scene = writeScene("nan", gltfWithMesh(positions, kQuadIndices, false));
    expectRefused(scene, {"nan.gltf", "Thing"}, "nan");
}

TEST(BakeCli, EmptyMeshIsRefused) {
    nlohmann::json gltf = gltfWithMesh(kQuad, kQuadIndices, false);
    gltf["meshes"][0]["primitives"][0]["mode"] = 0; // points: no triangles at all
    expectRefused(writeScene("empty", gltf), {"empty.gltf", "Thing"}, "empty");
}

TEST(BakeCli, ZeroAreaEmitterIsRefused) {
    const std::vector<float> line = {-1, 0, 0, 0, 0, 0, 1, 0, 0, 2, 0, 0}; // all on the x axis
    const std::string scene = writeScene("zeroarea", gltfWithMesh(line, kQuadIndices, true, "Lamp"));
    expectRefused(scene, {"zeroarea.gltf", "Lamp"}, "zeroarea");
    expectRefused(scene + " --no-repair", {"zeroarea.gltf", "\"Lamp\": emitter has zero area"}, "zeroarea-norepair");
}

TEST(BakeCli, SceneWithoutObjectsIsRefused) {
    nlohmann::json gltf = gltfWithMesh(kQuad, kQuadIndices, false);
    gltf["nodes"] = {{{"name", "JustACamera"}, {"camera", 0}}};
    gltf["cameras"] = {{{"type", "perspective"}, {"perspective", {{"yfov", 0.8}, {"znear", 0.1}}}}};
    expectRefused(writeScene("noobjects", gltf), {"noobjects.gltf", "no objects"}, "noobjects");
}

TEST(BakeCli, LightWithoutExtinctionIsRefused) {
    nlohmann::json gltf = gltfWithMesh(kQuad, kQuadIndices, true, "Lamp");
    gltf["scenes"][0].erase("extras");
    expectRefused(writeScene("nosigma", gltf), {"nosigma.gltf", "--sigma-t"}, "nosigma");
}

TEST(BakeCli, AssetsAboveTheMemoryBudgetAreRefusedBeforeAllocating) {
    // 1024 shells × 1024 × 2048 directions at L = 8: 2^31 samples, terabytes.
    const std::string scene = writeScene("huge", gltfWithMesh(kQuad, kQuadIndices, false, "Slab"));
    const std::string refused = haze::test::freshDirectory("cli-huge");
    const RunResult r = run(scene + " -o " + refused + " --shells 1024 --theta 1024 --phi 2048 --sh-order 8 --rays 16 --max-memory 1 -q");
    EXPECT_EQ(r.exitCode, 1) << r.err;
    for (const std::string part : {"huge.gltf", "\"Slab\": oof needs ",
                                   " GiB to bake (1 concurrent), above the memory budget of 1.00 GiB (--max-memory)"})
        EXPECT_NE(r.err.find(part), std::string::npos) << r.err;
    EXPECT_TRUE(fs::is_empty(refused));
    // The same bake fits a budget it is given room in.
    const std::string out = haze::test::freshDirectory("cli-budget");
    EXPECT_EQ(run(scene + " -o " + out + kSmall + " --max-memory 1").exitCode, 0);
}

TEST(BakeCli, UsageErrorsExitTwoAndHelpExitsZero) {
    EXPECT_EQ(run("--sh-order 9 x.gltf -o y").exitCode, 2);
    EXPECT_EQ(run("--bogus x.gltf -o y").exitCode, 2);
    EXPECT_EQ(run("x.gltf").exitCode, 2); // no -o
    EXPECT_EQ(run("--estimator fastest x.gltf -o y").exitCode, 2);
    const RunResult fixedRays = run("--estimator quadrature --rays 256 x.gltf -o y");
    EXPECT_EQ(fixedRays.exitCode, 2);
    EXPECT_NE(fixedRays.err.find("--rays: must be 0 with --estimator quadrature"), std::string::npos) << fixedRays.err;
    const RunResult help = run("--help");
    EXPECT_EQ(help.exitCode, 0);
    EXPECT_NE(help.out.find("Examples:"), std::string::npos);
    EXPECT_NE(help.out.find("--sigma-t"), std::string::npos);
    for (const char* flag : {"--version", "-V"}) { // alone: no scene, no -o
        const RunResult version = run(flag);
        EXPECT_EQ(version.exitCode, 0) << flag << ": " << version.err;
        EXPECT_EQ(version.out, haze::versionText("haze-bake") + "\n") << flag;
        EXPECT_NE(version.out.find("haze-field " + std::to_string(haze::kFieldFormatMajor) + "."), std::string::npos)
            << version.out;
    }
}

} // namespace
