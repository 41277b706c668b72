// The scene half of the bad-input corpus: tiny glTF and mesh files in
// tests/data/bad/, each refused by haze-bake with exit 1 and the exact message
// listed in expected.tsv, writing nothing. Also the seeds of the gltf_loader
// fuzz target (tests/fuzz/corpus/gltf_loader/) and their replay.
//
// The files are generated here (JSON is deterministic, so the test checks the
// checked-in bytes against the generator); HAZE_REGENERATE_CORPUS=1 rewrites them.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>
#include <set>

#include <nlohmann/json.hpp>

#include "bad_input_corpus.h"
#if __has_include("haze/bake/job_manifest.h")
#define HAZE_HAVE_JOB_MANIFEST 1
#include "fuzz/bake_manifest_target.h"
#endif
#include "fuzz/gltf_loader_target.h"
#include "scene_test_util.h"

namespace {

namespace fs = std::filesystem;
namespace corpus = haze::test::corpus;
using haze::scene::test::GltfBuilder;
using Json = nlohmann::json;

constexpr int kFloat = 5126, kU16 = 5123;

/// An emissive quad ("Lamp") above a box-less floor quad ("Floor"), with a
/// medium: the valid scene every bad glTF is one defect away from.
GltfBuilder validScene(std::vector<std::array<float, 3>> lamp = {{-0.5f, 2, 0.5f}, {0.5f, 2, 0.5f}, {0.5f, 2, -0.5f}, {-0.5f, 2, -0.5f}}) {
    GltfBuilder b;
    const int lampPositions = b.addPositions(lamp);
    const int indices = b.addIndices(std::vector<std::uint16_t>{0, 2, 1, 0, 3, 2});
    const int floorPositions = b.addPositions({{-2, 0, 2}, {2, 0, 2}, {2, 0, -2}, {-2, 0, -2}});
    b.add("materials", {{"name", "Glow"}, {"emissiveFactor", {4.0, 4.0, 4.0}}});
    b.add("materials", {{"name", "Grey"}});
    b.addMesh(lampPositions, indices, 4, 0, "LampMesh");
    b.addMesh(floorPositions, indices, 4, 1, "FloorMesh");
    b.addNode({{"name", "Lamp"}, {"mesh", 0}});
    b.addNode({{"name", "Floor"}, {"mesh", 1}});
    b.setScene({0, 1});
    b.j["scenes"][0]["extras"] = {{"haze", {{"medium", {{"sigma_t", 0.1}, {"sigma_s", 0.05}, {"g", 0.3}}}}}};
    return b;
}

std::string gltfText(const GltfBuilder& b) { return b.finalJson(true).dump(1) + "\n"; }
std::string gltfText(const Json& j) { return j.dump(1) + "\n"; }

std::string glbBytes(const GltfBuilder& b) {
    // GltfBuilder::writeGlb writes to its temp folder; read the bytes back.
    return corpus::slurp(b.writeGlb("corpus.glb"));
}

/// Every generated scene file of tests/data/bad/, name -> bytes.
std::map<std::string, std::string> badScenes() {
    std::map<std::string, std::string> files;
    {   // buffer file that does not exist
        Json j = validScene().finalJson(false);
        j["buffers"][0]["uri"] = "gltf-missing-buffer.bin";
        files["gltf-missing-buffer.gltf"] = gltfText(j);
    }
    {   // embedded buffer shorter than its byteLength
        GltfBuilder b = validScene();
        Json j = b.finalJson(true);
        j["buffers"][0]["byteLength"] = b.bin.size() + 64;
        files["gltf-short-buffer.gltf"] = gltfText(j);
    }
    {   // GLB whose BIN chunk is shorter than the buffer's byteLength
        GltfBuilder b = validScene();
        std::string glb = glbBytes(b);
        // Cut the BIN chunk by 16 bytes and fix both lengths so only the buffer is short.
        const std::size_t cut = 16;
        glb.resize(glb.size() - cut);
        auto put32 = [&](std::size_t at, std::uint32_t v) { std::memcpy(&glb[at], &v, 4); };
        std::uint32_t jsonLength;
        std::memcpy(&jsonLength, &glb[12], 4);
        put32(8, std::uint32_t(glb.size()));
        put32(20 + jsonLength, std::uint32_t(b.bin.size() - cut));
        files["gltf-short-buffer.glb"] = glb;
    }
    {   // GLB cut in the middle of its JSON chunk
        std::string glb = glbBytes(validScene());
        files["gltf-truncated.glb"] = glb.substr(0, 60);
    }
    {   // bufferView running past the end of its buffer
        Json j = validScene().finalJson(true);
        j["bufferViews"][0]["byteLength"] = 4096;
        files["gltf-view-beyond-buffer.gltf"] = gltfText(j);
    }
    {   // POSITION names an accessor that does not exist
        Json j = validScene().finalJson(true);
        j["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 9;
        files["gltf-accessor-out-of-range.gltf"] = gltfText(j);
    }
    {   // accessor count larger than its bufferView holds
        Json j = validScene().finalJson(true);
        j["accessors"][0]["count"] = 400;
        files["gltf-accessor-beyond-view.gltf"] = gltfText(j);
    }
    {   // accessor count of 2^33 elements (an allocation bomb if trusted)
        Json j = validScene().finalJson(true);
        j["accessors"][0]["count"] = std::uint64_t(1) << 33;
        files["gltf-enormous-count.gltf"] = gltfText(j);
    }
    {   // 3e9 positions without a bufferView (all zeros: nothing in the file backs the count)
        Json j = validScene().finalJson(true);
        j["accessors"][0].erase("bufferView");
        j["accessors"][0]["count"] = 3000000000ull;
        files["gltf-enormous-count-no-view.gltf"] = gltfText(j);
    }
    {   // accessor names a bufferView that does not exist
        Json j = validScene().finalJson(true);
        j["accessors"][0]["bufferView"] = 7;
        files["gltf-bufferview-out-of-range.gltf"] = gltfText(j);
    }
    {   // triangle index 1234 with 4 vertices
        GltfBuilder b;
        const int p = b.addPositions({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}});
        const int i = b.addIndices(std::vector<std::uint16_t>{0, 1, 2, 0, 2, 1234});
        b.addMesh(p, i, 4, -1, "Table");
        b.addNode({{"name", "Table"}, {"mesh", 0}});
        b.setScene({0});
        files["gltf-index-out-of-range.gltf"] = gltfText(b);
    }
    {   // NaN vertex
        const float nan = std::numeric_limits<float>::quiet_NaN();
        files["gltf-nan-vertex.gltf"] = gltfText(validScene({{-0.5f, 2, 0.5f}, {0.5f, 2, 0.5f}, {0.5f, nan, -0.5f}, {-0.5f, 2, -0.5f}}));
    }
    {   // infinite vertex
        const float inf = std::numeric_limits<float>::infinity();
        files["gltf-inf-vertex.gltf"] = gltfText(validScene({{-0.5f, 2, 0.5f}, {inf, 2, 0.5f}, {0.5f, 2, -0.5f}, {-0.5f, 2, -0.5f}}));
    }
    {   // emitter whose four vertices are collinear: zero area
        files["gltf-zero-area-emitter.gltf"] = gltfText(validScene({{0, 2, 0}, {1, 2, 0}, {2, 2, 0}, {3, 2, 0}}));
    }
    {   // a scene whose only node has no mesh
        GltfBuilder b;
        b.addNode({{"name", "Empty"}});
        b.setScene({0});
        files["gltf-no-objects.gltf"] = gltfText(b);
    }
    {   // a node scale of 1e300 on a lamp of size 1e10: world coordinates overflow to inf
        GltfBuilder b = validScene({{-1e10f, 2, 1e10f}, {1e10f, 2, 1e10f}, {1e10f, 2, -1e10f}, {-1e10f, 2, -1e10f}});
        b.j["nodes"][0]["scale"] = {1e300, 1e300, 1e300};
        files["gltf-enormous-scale.gltf"] = gltfText(b);
    }
    {   // a node that is its own grandchild
        GltfBuilder b = validScene();
        b.j["nodes"][0]["children"] = {1};
        b.j["nodes"][1]["children"] = {0};
        b.setScene({0});
        files["gltf-node-cycle.gltf"] = gltfText(b);
    }
    {   // a negative extinction in the medium
        GltfBuilder b = validScene();
        b.j["scenes"][0]["extras"]["haze"]["medium"]["sigma_t"] = -1.0;
        files["gltf-negative-sigma.gltf"] = gltfText(b);
    }
    // A valid scene, for the rows that give haze-bake absurd parameters.
    files["good-scene.gltf"] = gltfText(validScene());
    files["gltf-invalid-json.gltf"] = "{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [\n";
    // Single-mesh formats (CGAL's readers).
    files["off-index-out-of-range.off"] = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n";
    files["obj-nan-vertex.obj"] = "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n";
    files["stl-empty.stl"] = "";
    return files;
}

/// Valid scenes (and a few bad ones) to start the gltf_loader fuzzer from.
std::map<std::string, std::string> gltfSeeds() {
    std::map<std::string, std::string> seeds;
    seeds["seed-two-quads.gltf"] = gltfText(validScene());
    seeds["seed-two-quads.glb"] = glbBytes(validScene());
    {   // hierarchy with TRS, a matrix, a camera, strips and fans, u8 indices
        GltfBuilder b;
        const int p = b.addPositions({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0.5f, 1.5f, 0}});
        const int i8 = b.addIndices(std::vector<std::uint8_t>{0, 1, 3, 2, 4});
        b.add("materials", {{"name", "Lit"}, {"emissiveFactor", {1.0, 0.5, 0.25}}, {"doubleSided", true},
                            {"extensions", {{"KHR_materials_emissive_strength", {{"emissiveStrength", 3.0}}}}}});
        b.addMesh(p, i8, 5, 0, "Strip");
        b.addMesh(p, -1, 6, -1, "Fan");
        b.add("cameras", {{"type", "perspective"}, {"perspective", {{"yfov", 0.7}, {"znear", 0.1}, {"aspectRatio", 1.5}}}});
        b.addNode({{"name", "Root"}, {"children", {1, 2}}, {"translation", {0.0, 1.0, 0.0}},
                   {"rotation", {0.0, 0.3826834, 0.0, 0.9238795}}, {"scale", {2.0, 2.0, 2.0}}});
        b.addNode({{"name", "Strip"}, {"mesh", 0}});
        b.addNode({{"mesh", 1}, {"matrix", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 3, 1}}});
        b.addNode({{"name", "Cam"}, {"camera", 0}, {"translation", {0.0, 0.0, 5.0}}});
        b.setScene({0, 3});
        seeds["seed-hierarchy-strip-fan.gltf"] = gltfText(b);
    }
    {   // sparse accessor, quantized (normalized u16) positions, byteStride
        GltfBuilder b;
        const std::vector<std::uint16_t> q = {0, 0, 0, 0, 65535, 0, 0, 0, 65535, 0, 65535, 0, 65535, 0, 0, 0};
        const int view = b.addView(q.data(), q.size() * 2, 8);
        const int p = b.addAccessor(view, kU16, 4, "VEC3", 0, true);
        const std::vector<std::uint16_t> sparseIndex = {3};
        const std::vector<float> sparseValue = {0.5f, 0.5f, 0.5f};
        const int iv = b.addView(sparseIndex.data(), 2);
        const int vv = b.addView(sparseValue.data(), 12);
        b.j["accessors"][std::size_t(p)]["componentType"] = kU16;
        b.j["accessors"][std::size_t(p)]["sparse"] = {{"count", 1},
                                                      {"indices", {{"bufferView", iv}, {"componentType", kU16}}},
                                                      {"values", {{"bufferView", vv}}}};
        b.j["extensionsRequired"] = {"KHR_mesh_quantization"};
        b.j["extensionsUsed"] = {"KHR_mesh_quantization"};
        const int idx = b.addIndices(std::vector<std::uint32_t>{0, 1, 2, 0, 2, 3});
        b.addMesh(p, idx, 4, -1, "Quantized");
        b.addNode({{"mesh", 0}});
        seeds["seed-sparse-quantized.gltf"] = gltfText(b);
        (void)kFloat;
    }
    for (const auto& [name, bytes] : badScenes())
        if (name.rfind("gltf-", 0) == 0) seeds["bad-" + name] = bytes;
    return seeds;
}

fs::path seedDir() { return fs::path(HAZE_SOURCE_DIR) / "tests" / "fuzz" / "corpus" / "gltf_loader"; }

/// Job manifests to start the bake_manifest fuzzer from: every key, nulls,
/// defaults overridden per job, and a few refused ones.
std::map<std::string, std::string> manifestSeeds() {
    std::map<std::string, std::string> seeds;
    const Json full = {
        {"schema_version", 1},
        {"defaults", {{"n_shells", 8}, {"n_theta", 8}, {"n_phi", 16}, {"sh_order", 3}, {"rays_per_sample", 256},
                      {"srf_cutoff", 0.001}, {"repair", true}, {"half", false}, {"sigma_t", 0.1}}},
        {"jobs", {{{"scene", "scenes/table.gltf"}},
                  {{"scene", "/abs/lamp.glb"}, {"name", "lamp-hi"}, {"sh_order", 6}, {"r_min", 0.1}, {"r_max", 20.0},
                   {"only", {"Lamp", "Shade"}}},
                  {{"scene", "mesh.obj"}, {"sigma_t", nullptr}, {"half", true}, {"rays_per_sample", 0}}}}};
    seeds["seed-full.json"] = full.dump(1) + "\n";
    seeds["seed-minimal.json"] = Json({{"schema_version", 1}, {"jobs", {{{"scene", "a.gltf"}}}}}).dump() + "\n";
    seeds["bad-unknown-key.json"] = Json({{"schema_version", 1}, {"jobs", {{{"scene", "a.gltf"}, {"sh_ordr", 3}}}}}).dump() + "\n";
    seeds["bad-duplicate-name.json"] =
        Json({{"schema_version", 1}, {"jobs", {{{"scene", "a/x.gltf"}}, {{"scene", "b/x.gltf"}}}}}).dump() + "\n";
    seeds["bad-range.json"] = Json({{"schema_version", 1}, {"jobs", {{{"scene", "a.gltf"}, {"n_theta", 1000000000}}}}}).dump() + "\n";
    return seeds;
}

fs::path manifestSeedDir() { return fs::path(HAZE_SOURCE_DIR) / "tests" / "fuzz" / "corpus" / "bake_manifest"; }

/// Checks (or with HAZE_REGENERATE_CORPUS=1 writes) `files` in `dir`.
void syncFiles(const fs::path& dir, const std::map<std::string, std::string>& files) {
    if (corpus::regenerating()) {
        fs::create_directories(dir);
        for (const auto& [name, bytes] : files) {
            std::ofstream out(dir / name, std::ios::binary | std::ios::trunc);
            out.write(bytes.data(), std::streamsize(bytes.size()));
        }
        return;
    }
    for (const auto& [name, bytes] : files) {
        ASSERT_TRUE(fs::exists(dir / name)) << dir / name << " is missing; run with HAZE_REGENERATE_CORPUS=1";
        EXPECT_EQ(corpus::slurp(dir / name), bytes)
            << dir / name << " differs from its generator; run with HAZE_REGENERATE_CORPUS=1 to refresh it";
    }
}

TEST(BadInputCorpus, CheckedInFilesMatchTheGenerator) {
    syncFiles(corpus::badDir(), badScenes());
    syncFiles(seedDir(), gltfSeeds());
    syncFiles(manifestSeedDir(), manifestSeeds());
}

TEST(BadInputCorpus, EveryFileHasARowAndEveryRowAFile) {
    std::set<std::string> listed;
    for (const corpus::Row& row : corpus::readTable()) {
        listed.insert(row.file);
        EXPECT_TRUE(fs::exists(corpus::badDir() / row.file)) << "expected.tsv:" << row.line << ": " << row.file;
        EXPECT_FALSE(row.message.empty()) << "expected.tsv:" << row.line;
    }
    for (const auto& entry : fs::directory_iterator(corpus::badDir())) {
        const std::string name = entry.path().filename().string();
        if (name == "expected.tsv" || name == "README.md") continue;
        EXPECT_TRUE(listed.count(name)) << name << " has no row in expected.tsv";
    }
}

TEST(BadInputCorpus, HazeBakeRefusesEveryFile) { corpus::checkRows("haze-bake", HAZE_BAKE_EXE); }

/// Every seed and saved crash input of the gltf_loader fuzz target replays
/// cleanly in the ordinary (and the sanitizer) suite.
TEST(GltfLoaderFuzzCorpus, Replays) {
    ASSERT_TRUE(fs::is_directory(seedDir())) << seedDir();
    int n = 0;
    for (const auto& entry : fs::directory_iterator(seedDir())) {
        SCOPED_TRACE(entry.path().string());
        const auto bytes = haze::fuzz::readBytes(entry.path().string());
        // The fuzzer feeds every input as .gltf; the loader sniffs GLBs.
        const std::string path = (haze::scene::test::tempDir() / "replay.gltf").string();
        haze::fuzz::writeBytes(path, bytes.data(), bytes.size());
        EXPECT_NO_THROW(haze::fuzz::checkSceneFile(path));
        ++n;
    }
    EXPECT_GE(n, 4);
}

#if HAZE_HAVE_JOB_MANIFEST
/// The same for the bake_manifest fuzz target.
TEST(BakeManifestFuzzCorpus, Replays) {
    ASSERT_TRUE(fs::is_directory(manifestSeedDir())) << manifestSeedDir();
    int n = 0;
    for (const auto& entry : fs::directory_iterator(manifestSeedDir())) {
        SCOPED_TRACE(entry.path().string());
        EXPECT_NO_THROW(haze::fuzz::checkJobManifest(corpus::slurp(entry.path())));
        ++n;
    }
    EXPECT_GE(n, 5);
    EXPECT_EQ(haze::bake::parseJobManifest(corpus::slurp(manifestSeedDir() / "seed-full.json"), "seed-full.json").size(), 3u);
}

#endif

} // namespace
