// No data lost: a failing bake or render never overwrites or removes an
// existing good output. Each test makes a good output, runs a command that
// fails (refused input, a failure after other assets were baked, a
// cancellation, a failure after rendering), and checks the folder byte for
// byte: same files, same bytes, no leftover *.tmp-* temporaries.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <map>

#include "bad_input_corpus.h"
#include "scene_test_util.h"

namespace {

namespace fs = std::filesystem;
using haze::scene::test::GltfBuilder;
using Snapshot = std::map<std::string, std::string>; // relative path -> bytes

const std::string kSmall = " --shells 2 --theta 4 --phi 4 --rays 64 -q";

Snapshot snapshot(const fs::path& dir) {
    Snapshot s;
    for (const auto& entry : fs::recursive_directory_iterator(dir))
        if (entry.is_regular_file()) s[fs::relative(entry.path(), dir).string()] = haze::test::corpus::slurp(entry.path());
    return s;
}

std::string names(const Snapshot& s) {
    std::string out;
    for (const auto& [name, bytes] : s) out += " " + name + " (" + std::to_string(bytes.size()) + " B)";
    return out;
}

/// Fails the test unless `dir` holds exactly `before`, byte for byte.
void expectUnchanged(const fs::path& dir, const Snapshot& before, const std::string& what) {
    const Snapshot after = snapshot(dir);
    EXPECT_EQ(after.size(), before.size()) << what << "\n  before:" << names(before) << "\n  after: " << names(after);
    for (const auto& [name, bytes] : before) {
        const auto it = after.find(name);
        if (it == after.end()) {
            ADD_FAILURE() << what << ": " << name << " was removed";
            continue;
        }
        EXPECT_TRUE(it->second == bytes) << what << ": " << name << " was overwritten (" << bytes.size() << " -> "
                                         << it->second.size() << " bytes)";
    }
    for (const auto& [name, bytes] : after)
        EXPECT_EQ(name.find(".tmp-"), std::string::npos) << what << ": leftover temporary " << name;
}

struct Result {
    int exitCode = -1;
    std::string err;
};

Result shell(const std::string& command, const fs::path& errPath) {
    const int status = std::system((command + " >/dev/null 2>" + errPath.string()).c_str());
    Result r;
    r.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
    r.err = haze::test::corpus::slurp(errPath);
    return r;
}

fs::path freshDir(const std::string& name) {
    const fs::path dir = fs::path(HAZE_BINARY_DIR) / "test-tmp" / "no-data-lost" / name;
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
}

/// A lamp above a floor, a small pebble, a camera; `lampY` moves the lamp's
/// vertices (all at one height: a valid emitter; collinear: zero area).
std::string writeScene(const fs::path& path, bool zeroAreaLamp = false, bool withLamp = true) {
    GltfBuilder b;
    const int indices = b.addIndices(std::vector<std::uint16_t>{0, 2, 1, 0, 3, 2});
    const int floor = b.addPositions({{-2, 0, 2}, {2, 0, 2}, {2, 0, -2}, {-2, 0, -2}});
    const int pebble = b.addPositions({{-0.05f, 0.1f, 0.05f}, {0.05f, 0.1f, 0.05f}, {0.05f, 0.1f, -0.05f}, {-0.05f, 0.1f, -0.05f}});
    b.add("materials", {{"name", "Grey"}});
    b.addMesh(floor, indices, 4, 0, "FloorMesh");
    b.addMesh(pebble, indices, 4, 0, "PebbleMesh");
    b.addNode({{"name", "Floor"}, {"mesh", 0}});
    b.addNode({{"name", "Pebble"}, {"mesh", 1}});
    b.add("cameras", {{"type", "perspective"}, {"perspective", {{"yfov", 0.8}, {"znear", 0.05}}}});
    b.addNode({{"name", "Camera"}, {"camera", 0}, {"translation", {0.0, 1.0, 5.0}}});
    std::vector<int> roots = {0, 1, 2};
    if (withLamp) {
        const int lamp = zeroAreaLamp ? b.addPositions({{0, 2, 0}, {1, 2, 0}, {2, 2, 0}, {3, 2, 0}})
                                      : b.addPositions({{-0.5f, 2, 0.5f}, {0.5f, 2, 0.5f}, {0.5f, 2, -0.5f}, {-0.5f, 2, -0.5f}});
        b.add("materials", {{"name", "Glow"}, {"emissiveFactor", {4.0, 4.0, 4.0}}});
        b.addMesh(lamp, indices, 4, 1, "LampMesh");
        roots.push_back(b.addNode({{"name", "Lamp"}, {"mesh", 2}}));
    }
    b.setScene(roots);
    b.j["scenes"][0]["extras"] = {{"haze", {{"medium", {{"sigma_t", 0.1}}}}}};
    std::ofstream(path) << b.finalJson(true).dump(1);
    return path.string();
}

const std::string bake = HAZE_BAKE_EXE;

/// Bakes the good scene into `out` and returns what it wrote.
Snapshot bakeGood(const fs::path& dir, const fs::path& out, bool withLamp = true) {
    const std::string scene = writeScene(dir / "good.gltf", false, withLamp);
    const Result r = shell(bake + " " + scene + " -o " + out.string() + kSmall, dir / "good.err");
    EXPECT_EQ(r.exitCode, 0) << r.err;
    const Snapshot s = snapshot(out);
    EXPECT_TRUE(s.count("manifest.json")) << names(s);
    EXPECT_TRUE(s.count("Floor.oof.vdb")) << names(s);
    return s;
}

TEST(NoDataLost, RefusedSceneKeepsEveryAsset) {
    const fs::path dir = freshDir("refused"), out = dir / "fields";
    const Snapshot good = bakeGood(dir, out);
    const std::string bad = writeScene(dir / "bad.gltf", /*zeroAreaLamp=*/true);
    const Result r = shell(bake + " " + bad + " -o " + out.string() + kSmall, dir / "bad.err");
    EXPECT_EQ(r.exitCode, 1) << r.err;
    EXPECT_NE(r.err.find("object \"Lamp\": no triangles left after removing degenerate"), std::string::npos) << r.err;
    expectUnchanged(out, good, "haze-bake of a scene with a zero-area emitter");
    // A scene that does not even parse.
    std::ofstream(dir / "broken.gltf") << "{\"asset\": ";
    const Result r2 = shell(bake + " " + (dir / "broken.gltf").string() + " -o " + out.string() + kSmall, dir / "broken.err");
    EXPECT_EQ(r2.exitCode, 1) << r2.err;
    expectUnchanged(out, good, "haze-bake of a broken glTF");
}

/// r_min 1 m is valid for the floor (OOF r_max = 8 × 2.8 m) but not for the
/// pebble (8 × 0.07 m): the bake fails at the pebble's asset, possibly after
/// the floor's was baked. The floor's existing asset must not be replaced by
/// the new one of a bake that then fails.
TEST(NoDataLost, BakeFailingAtALaterAssetKeepsEveryAsset) {
    const fs::path dir = freshDir("later-asset"), out = dir / "fields";
    const Snapshot good = bakeGood(dir, out, /*withLamp=*/false);
    const std::string scene = (dir / "good.gltf").string();
    const Result r = shell(bake + " " + scene + " -o " + out.string() + kSmall + " --r-min 1", dir / "bad.err");
    EXPECT_EQ(r.exitCode, 1) << r.err;
    EXPECT_NE(r.err.find("object \"Pebble\": r_min 1 m is not below r_max"), std::string::npos) << r.err;
    expectUnchanged(out, good, "haze-bake failing at the pebble's asset");
}

/// SIGTERM during a long bake: the bake stops with exit 1 and the assets of
/// the previous bake survive.
TEST(NoDataLost, CancelledBakeKeepsEveryAsset) {
    const fs::path dir = freshDir("cancelled"), out = dir / "fields";
    const Snapshot good = bakeGood(dir, out, /*withLamp=*/false);
    const std::string scene = (dir / "good.gltf").string();
    const std::string command = "sh -c '" + bake + " " + scene + " -o " + out.string() +
                                " --shells 64 --theta 64 --phi 128 --rays 4096 --only Floor -q & pid=$!; "
                                "sleep 1; kill -TERM $pid; wait $pid'";
    const Result r = shell(command, dir / "cancel.err");
    EXPECT_NE(r.exitCode, 0) << r.err;
    expectUnchanged(out, good, "a cancelled haze-bake");
}

bool viewHasRender() {
    return std::system((std::string(HAZE_VIEW_EXE) + " render --help >/dev/null 2>&1").c_str()) == 0;
}

/// A render that fails (bad scene, missing fields, PNG that cannot be
/// written) leaves an existing EXR (and PNG) as they were.
TEST(NoDataLost, FailingRenderKeepsTheExistingImage) {
    if (!viewHasRender()) GTEST_SKIP() << "haze-view has no `render` command yet";
    const fs::path dir = freshDir("render"), images = dir / "images";
    fs::create_directories(images);
    const std::string view = HAZE_VIEW_EXE;
    const std::string scene = writeScene(dir / "good.gltf");
    const std::string exr = (images / "frame.exr").string(), png = (images / "frame.png").string();
    const std::string small = " --method reference --width 8 --height 6 --spp 1 -q";
    const Result ok = shell(view + " render " + scene + " -o " + exr + " --png " + png + small, dir / "ok.err");
    ASSERT_EQ(ok.exitCode, 0) << ok.err;
    const Snapshot good = snapshot(images);
    ASSERT_EQ(good.size(), 2u) << names(good);

    const std::string bad = writeScene(dir / "bad.gltf", /*zeroAreaLamp=*/true);
    std::ofstream(dir / "broken.gltf") << "{\"asset\": ";
    struct Case {
        const char* what;
        std::string arguments;
    };
    const std::vector<Case> cases = {
        {"a broken scene", (dir / "broken.gltf").string() + " -o " + exr + " --png " + png + small},
        {"fields that do not exist", scene + " --fields " + (dir / "no-such-fields").string() + " -o " + exr +
                                         " --width 8 --height 6 -q"},
        {"a PNG that cannot be written", scene + " -o " + exr + " --png " + (dir / "no-such-folder" / "x.png").string() + small},
    };
    for (const Case& c : cases) {
        const Result r = shell(view + " render " + c.arguments, dir / "bad.err");
        EXPECT_EQ(r.exitCode, 1) << c.what << ": " << r.err;
        expectUnchanged(images, good, std::string("haze-view render with ") + c.what);
    }
}

} // namespace
