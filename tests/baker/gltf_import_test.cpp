// glTF import: real files from tinygltf's test suite, then fixtures built in
// code, one defect or feature each.

#include <cmath>
#include <limits>
#include <fstream>
#include <numbers>
#include <random>

#include "haze/scene/scene.h"
#include "scene_test_util.h"

using namespace haze;
using namespace haze::scene;
using namespace haze::scene::test;
using nlohmann::json;

namespace {

const std::string kShared = HAZE_SHARED_TESTDATA_DIR;

void expectNear(const Vec3& a, const Vec3& b, double tol = 1e-9) {
    EXPECT_NEAR(a.x, b.x, tol) << "got (" << a.x << ", " << a.y << ", " << a.z << ") expected (" << b.x << ", " << b.y
                               << ", " << b.z << ")";
    EXPECT_NEAR(a.y, b.y, tol);
    EXPECT_NEAR(a.z, b.z, tol);
}

void bounds(const Object& o, Vec3& lo, Vec3& hi) {
    lo = {1e300, 1e300, 1e300}, hi = -lo;
    for (const Vec3& p : o.positions)
        for (int i = 0; i < 3; ++i) lo[i] = std::min(lo[i], p[i]), hi[i] = std::max(hi[i], p[i]);
}

/// A quad mesh scene with one node; `node` extra members are merged in.
GltfBuilder quadScene(json node = json::object()) {
    GltfBuilder b;
    const int pos = b.addPositions(quadPositions());
    const int idx = b.addIndices(std::vector<std::uint16_t>{0, 1, 2, 0, 2, 3});
    node["mesh"] = b.addMesh(pos, idx, 4, -1, "Quad");
    b.addNode(node);
    b.setScene({0});
    return b;
}

} // namespace

TEST(GltfImport, CubeGltfLoads) {
    const std::string path = kShared + "/tinygltf/good/Cube.gltf";
    const Scene s = loadScene(path);
    ASSERT_EQ(s.objects.size(), 1u);
    const Object& o = s.objects[0];
    EXPECT_EQ(o.name, "Cube");
    EXPECT_EQ(o.nodeIndex, 0);
    EXPECT_EQ(o.triangles.size(), 12u); // 36 indices
    EXPECT_EQ(o.positions.size(), 36u);
    Vec3 lo, hi;
    bounds(o, lo, hi); // accessor min/max: [-1,-1,-1]..[1,1,1.000001]
    expectNear(lo, {-1, -1, -1}, 1e-6);
    expectNear(hi, {1, 1, 1.000001}, 1e-6);
    ASSERT_EQ(s.materials.size(), 1u);
    EXPECT_FALSE(s.materials[0].isEmissive());
    // baseColor = factor (1) × average of Cube_BaseColor.png, linear: a real texture, so just in (0, 1].
    EXPECT_GT(s.materials[0].baseColor.x, 0);
    EXPECT_LE(s.materials[0].baseColor.x, 1);
    EXPECT_EQ(o.triangleMaterials, std::vector<std::uint32_t>(12, 0));
}

TEST(GltfImport, Box01GlbLoads) {
    const Scene s = loadScene(kShared + "/tinygltf/good/box01.glb");
    ASSERT_EQ(s.objects.size(), 1u);
    const Object& o = s.objects[0];
    EXPECT_EQ(o.name, "node0"); // neither node nor mesh has a name
    EXPECT_EQ(o.triangles.size(), 12u);
    EXPECT_EQ(o.positions.size(), 32u);
    Vec3 lo, hi;
    bounds(o, lo, hi);
    expectNear(lo, {-0.5, -0.5, -0.5});
    expectNear(hi, {0.5, 0.5, 0.5});
    expectNear(s.materials.at(0).baseColor, {0.5, 0.5, 0.5});
    EXPECT_TRUE(o.worldFromObject == Affine{});
}

TEST(GltfImport, BadTestdataGivesErrorsNamingTheFile) {
    for (const char* name : {"integer-out-of-bounds.gltf", "invalid-buffer-index.gltf", "invalid-buffer-view-index.gltf",
                             "invalid-primitive-indices.gltf", "issue-416.gltf", "issue-492.glb"}) {
        const std::string path = kShared + "/tinygltf/bad/" + name;
        const std::string msg = errorOf([&] { loadScene(path); });
        EXPECT_NE(msg.find(name), std::string::npos) << name << ": " << msg;
        std::cout << "  " << name << " -> " << msg << "\n";
    }
}

TEST(GltfImport, ZeroSizedBinChunkRegressionFileIsValid) {
    // Despite its name and folder, this copy of tinygltf's issue-440 file has a
    // 44-byte BIN chunk matching buffers[0].byteLength: one valid triangle
    // (indices 0 1 2 over (0,0,0) (1,0,0) (0,1,0)). It must load, not crash.
    const Scene s = loadScene(kShared + "/tinygltf/bad/zero-sized-bin-chunk-issue-440.glb");
    ASSERT_EQ(s.objects.size(), 1u);
    EXPECT_EQ(s.objects[0].triangles, (std::vector<Triangle>{{0, 1, 2}}));
    EXPECT_EQ(s.objects[0].positions[1], (Vec3{1, 0, 0}));
    EXPECT_TRUE(s.materials.at(0).doubleSided);
}

TEST(GltfImport, GlbWithoutBinChunkIsAnError) {
    // a GLB whose buffer has no BIN chunk behind it (the real issue-440 shape)
    GltfBuilder b = quadScene();
    std::vector<std::uint8_t> keep = b.bin;
    std::string path = b.writeGlb("nobin.glb");
    {
        GltfBuilder c = b;
        c.bin.clear();
        nlohmann::json j = c.finalJson(false);
        j["buffers"] = {{{"byteLength", keep.size()}}};
        c.j = j;
        path = c.writeGlb("nobin.glb");
    }
    const std::string msg = errorOf([&] { loadScene(path); });
    EXPECT_NE(msg.find("nobin.glb"), std::string::npos) << msg;
    std::cout << "  nobin.glb -> " << msg << "\n";
}

TEST(GltfImport, HierarchyComposesParentToChild) {
    GltfBuilder b;
    const int mesh = b.addMesh(b.addPositions(quadPositions()), -1, 6);
    // parent: translate (1,2,3), rotate 90° about +z, scale 2; child: translate (1,0,0).
    const double h = std::sqrt(0.5);
    b.addNode({{"name", "parent"}, {"translation", {1, 2, 3}}, {"rotation", {0, 0, h, h}}, {"scale", {2, 2, 2}},
               {"children", {1}}});
    b.addNode({{"name", "child"}, {"translation", {1, 0, 0}}, {"mesh", mesh}});
    b.setScene({0});
    const Scene s = loadScene(b.writeGltf("hierarchy.gltf"));
    ASSERT_EQ(s.objects.size(), 1u);
    EXPECT_EQ(s.objects[0].name, "child");
    // vertex (1,0,0): child → (2,0,0); scale → (4,0,0); rotate → (0,4,0); translate → (1,6,3).
    expectNear(s.objects[0].worldFromObject.applyPoint({1, 0, 0}), {1, 6, 3}, 1e-12);
    expectNear(worldPositions(s.objects[0])[1], {1, 6, 3}, 1e-12);
}

TEST(GltfImport, MatrixEqualsTrs) {
    const double h = std::sqrt(0.5);
    // T(1,2,3)·Rz(90°)·S(2,3,4) as a column-major matrix.
    const std::vector<double> m = {0, 2, 0, 0, -3, 0, 0, 0, 0, 0, 4, 0, 1, 2, 3, 1};
    const Scene trs = loadScene(
        quadScene({{"translation", {1, 2, 3}}, {"rotation", {0, 0, h, h}}, {"scale", {2, 3, 4}}}).writeGltf("trs.gltf"));
    const Scene mat = loadScene(quadScene({{"matrix", m}}).writeGltf("matrix.gltf"));
    for (const Vec3& p : {Vec3{1, 0, 0}, Vec3{0, 1, 0}, Vec3{0, 0, 1}, Vec3{0.3, -2, 5}})
        expectNear(trs.objects[0].worldFromObject.applyPoint(p), mat.objects[0].worldFromObject.applyPoint(p), 1e-12);
    expectNear(mat.objects[0].worldFromObject.applyPoint({1, 0, 0}), {1, 4, 3}, 1e-12);
}

TEST(GltfImport, IndexTypesAndNonIndexed) {
    const std::vector<Triangle> expected = {{0, 1, 2}, {0, 2, 3}};
    auto load = [](GltfBuilder& b, int idx, const std::string& name) {
        b.addNode({{"mesh", b.addMesh(b.addPositions(quadPositions()), idx)}});
        b.setScene({0});
        return loadScene(b.writeGltf(name));
    };
    GltfBuilder b8, b16, b32;
    EXPECT_EQ(load(b8, b8.addIndices(std::vector<std::uint8_t>{0, 1, 2, 0, 2, 3}), "u8.gltf").objects[0].triangles, expected);
    EXPECT_EQ(load(b16, b16.addIndices(std::vector<std::uint16_t>{0, 1, 2, 0, 2, 3}), "u16.gltf").objects[0].triangles,
              expected);
    EXPECT_EQ(load(b32, b32.addIndices(std::vector<std::uint32_t>{0, 1, 2, 0, 2, 3}), "u32.gltf").objects[0].triangles,
              expected);
    // Non-indexed: six vertices, two triangles.
    GltfBuilder bn;
    bn.addNode({{"mesh", bn.addMesh(bn.addPositions({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 0, 0}, {1, 1, 0}, {0, 1, 0}}))}});
    bn.setScene({0});
    const Scene s = loadScene(bn.writeGltf("nonindexed.gltf"));
    EXPECT_EQ(s.objects[0].triangles, (std::vector<Triangle>{{0, 1, 2}, {3, 4, 5}}));
}

TEST(GltfImport, StripsAndFansStayCounterClockwise) {
    // Strip over 0(0,0) 1(1,0) 2(0,1) 3(1,1): triangles (0,1,2) and (1,3,2), both CCW seen from +z.
    GltfBuilder bs;
    const int sp = bs.addPositions({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}});
    bs.addNode({{"mesh", bs.addMesh(sp, bs.addIndices(std::vector<std::uint16_t>{0, 1, 2, 3}), 5)}});
    bs.setScene({0});
    const Scene strip = loadScene(bs.writeGltf("strip.gltf"));
    EXPECT_EQ(strip.objects[0].triangles, (std::vector<Triangle>{{0, 1, 2}, {1, 3, 2}}));
    // Fan around 0 over the quad: (1,2,0) and (2,3,0).
    GltfBuilder bf;
    bf.addNode({{"mesh", bf.addMesh(bf.addPositions(quadPositions()), -1, 6)}});
    bf.setScene({0});
    const Scene fan = loadScene(bf.writeGltf("fan.gltf"));
    EXPECT_EQ(fan.objects[0].triangles, (std::vector<Triangle>{{1, 2, 0}, {2, 3, 0}}));
    for (const Scene* s : {&strip, &fan})
        for (const Triangle& t : s->objects[0].triangles) {
            const auto& p = s->objects[0].positions;
            EXPECT_GT(cross(p[t[1]] - p[t[0]], p[t[2]] - p[t[0]]).z, 0);
        }
}

TEST(GltfImport, LinesAndPointsAreSkippedWithAWarning) {
    GltfBuilder b = quadScene();
    b.j["meshes"][0]["primitives"].push_back({{"attributes", {{"POSITION", 0}}}, {"mode", 1}}); // LINES
    WarningCollector w;
    const Scene s = loadScene(b.writeGltf("lines.gltf"), w.options());
    EXPECT_EQ(s.objects[0].triangles.size(), 2u);
    ASSERT_EQ(w.messages.size(), 1u);
    EXPECT_NE(w.messages[0].find("primitive 1: mode 1 (points/lines) skipped"), std::string::npos) << w.messages[0];
}

TEST(GltfImport, SeveralPrimitivesMakeOneObjectWithPerTriangleMaterials) {
    GltfBuilder b = quadScene();
    b.add("materials", {{"name", "red"}, {"pbrMetallicRoughness", {{"baseColorFactor", {1, 0, 0, 1}}}}});
    b.j["meshes"][0]["primitives"][0]["material"] = 0;
    b.j["meshes"][0]["primitives"].push_back({{"attributes", {{"POSITION", 0}}}, {"mode", 4}}); // no material, 1 tri... of 4 verts
    b.j["meshes"][0]["primitives"][1]["indices"] = b.addIndices(std::vector<std::uint8_t>{0, 1, 2});
    const Scene s = loadScene(b.writeGltf("multiprim.gltf"));
    ASSERT_EQ(s.objects.size(), 1u);
    EXPECT_EQ(s.objects[0].positions.size(), 8u);
    EXPECT_EQ(s.objects[0].triangles.back(), (Triangle{4, 5, 6}));
    EXPECT_EQ(s.objects[0].triangleMaterials, (std::vector<std::uint32_t>{0, 0, 1}));
    ASSERT_EQ(s.materials.size(), 2u); // + the default material
    EXPECT_EQ(s.materials[1].name, "default");
    expectNear(s.materials[0].baseColor, {1, 0, 0});
}

TEST(GltfImport, ByteStrideAndQuantizedPositions) {
    // Interleaved position + 3 padding floats: stride 24.
    std::vector<float> inter;
    for (const auto& p : quadPositions()) inter.insert(inter.end(), {p[0], p[1], p[2], 9, 9, 9});
    GltfBuilder b;
    const int view = b.addView(inter.data(), inter.size() * 4, 24);
    b.addNode({{"mesh", b.addMesh(b.addAccessor(view, 5126, 4, "VEC3"), -1, 6)}});
    // KHR_mesh_quantization: normalized u16.
    const std::vector<std::uint16_t> q = {0, 0, 0, 65535, 0, 0, 65535, 65535, 0};
    b.addNode({{"mesh", b.addMesh(b.addAccessor(b.addView(q.data(), q.size() * 2), 5123, 3, "VEC3", 0, true))}});
    b.setScene({0, 1});
    const Scene s = loadScene(b.writeGltf("stride.gltf"));
    ASSERT_EQ(s.objects.size(), 2u);
    EXPECT_EQ(s.objects[0].positions[2], (Vec3{1, 1, 0}));
    EXPECT_EQ(s.objects[1].positions[2], (Vec3{1, 1, 0}));
}

TEST(GltfImport, SparseAccessor) {
    GltfBuilder b;
    const auto quad = quadPositions();
    const int view = b.addView(quad.data(), quad.size() * 12);
    const std::vector<std::uint8_t> which = {2};
    const std::vector<float> value = {5, 6, 7};
    const int iv = b.addView(which.data(), 1), vv = b.addView(value.data(), 12);
    json acc = {{"bufferView", view}, {"componentType", 5126}, {"count", 4}, {"type", "VEC3"},
                {"sparse", {{"count", 1}, {"indices", {{"bufferView", iv}, {"componentType", 5121}}},
                            {"values", {{"bufferView", vv}}}}}};
    b.addNode({{"mesh", b.addMesh(b.add("accessors", acc), -1, 6)}});
    b.setScene({0});
    const Scene s = loadScene(b.writeGltf("sparse.gltf"));
    EXPECT_EQ(s.objects[0].positions[2], (Vec3{5, 6, 7}));
    EXPECT_EQ(s.objects[0].positions[1], (Vec3{1, 0, 0}));
}

TEST(GltfImport, GlbContainer) {
    const Scene s = loadScene(quadScene({{"name", "glb"}}).writeGlb("quad.glb"));
    ASSERT_EQ(s.objects.size(), 1u);
    EXPECT_EQ(s.objects[0].triangles.size(), 2u);
}

TEST(GltfImport, EmissiveStrengthTimesFactor) {
    GltfBuilder b = quadScene();
    b.add("materials", {{"name", "lamp"},
                        {"emissiveFactor", {1, 0.5, 0.25}},
                        {"doubleSided", true},
                        {"extensions", {{"KHR_materials_emissive_strength", {{"emissiveStrength", 8}}}}}});
    b.j["meshes"][0]["primitives"][0]["material"] = 0;
    const Scene s = loadScene(b.writeGltf("emissive.gltf"));
    expectNear(s.materials[0].emission, {8, 4, 2});
    EXPECT_TRUE(s.materials[0].doubleSided);
    EXPECT_TRUE(s.objects[0].isLight(s.materials));

    b.j["materials"][0]["extensions"]["KHR_materials_emissive_strength"]["emissiveStrength"] = "bright"; // wrong type
    const std::string msg = errorOf([&] { loadScene(b.writeGltf("emissive_bad.gltf")); });
    EXPECT_NE(msg.find("materials[0].extensions.KHR_materials_emissive_strength.emissiveStrength: must be a number"),
              std::string::npos)
        << msg;
}

TEST(GltfImport, EmissiveTextureAverageIsLinear) {
    // 2×2 sRGB texels: red, black, grey 128, blue.
    const std::vector<std::uint8_t> rgb = {255, 0, 0, 0, 0, 0, 128, 128, 128, 0, 0, 255};
    const auto png = encodePngRgb8(2, 2, rgb);
    GltfBuilder b = quadScene();
    b.add("images", {{"uri", "data:image/png;base64," + base64(png)}});
    b.add("textures", {{"source", 0}});
    b.add("materials", {{"emissiveFactor", {2, 2, 2}}, {"emissiveTexture", {{"index", 0}}}});
    b.j["meshes"][0]["primitives"][0]["material"] = 0;
    const Scene s = loadScene(b.writeGltf("emissive_texture.gltf"));
    const double g = srgbToLinear(128 / 255.0); // 0.2158605
    const Vec3 expected = Vec3{1 + g, g, g + 1} * (2.0 / 4.0);
    expectNear(s.materials[0].emission, expected, 1e-9);
}

TEST(GltfImport, DuplicateNamesGetDeterministicSuffixes) {
    GltfBuilder b;
    const int mesh = b.addMesh(b.addPositions(quadPositions()), -1, 6, -1, "Shade");
    b.addNode({{"name", "Lamp"}, {"mesh", mesh}});
    b.addNode({{"name", "Lamp"}, {"mesh", mesh}});   // duplicate → Lamp_2
    b.addNode({{"name", "Lamp/2"}, {"mesh", mesh}}); // sanitised to Lamp_2, taken → Lamp_2_2
    b.addNode({{"mesh", mesh}});                     // no node name → mesh name
    b.addNode({{"name", "Lamp"}, {"mesh", mesh}});   // → Lamp_3
    b.addNode({{"name", "caméra 1"}, {"mesh", mesh}}); // non-ASCII and space → '_' per byte
    b.setScene({0, 1, 2, 3, 4, 5});
    const Scene s = loadScene(b.writeGltf("names.gltf"));
    std::vector<std::string> names;
    for (const Object& o : s.objects) names.push_back(o.name);
    EXPECT_EQ(names, (std::vector<std::string>{"Lamp", "Lamp_2", "Lamp_2_2", "Shade", "Lamp_3", "cam__ra_1"}));
    EXPECT_EQ(s.objects[2].nodeName, "Lamp/2");
}

TEST(GltfImport, PerspectiveCameras) {
    GltfBuilder b = quadScene();
    b.add("cameras", {{"type", "perspective"}, {"name", "cam"},
                      {"perspective", {{"yfov", 0.5}, {"znear", 0.1}, {"zfar", 100}, {"aspectRatio", 1.5}}}});
    b.addNode({{"camera", 0}, {"translation", {0, 1, 5}}});
    b.j["scenes"][0]["nodes"].push_back(1);
    const Scene s = loadScene(b.writeGltf("camera.gltf"));
    ASSERT_EQ(s.cameras.size(), 1u);
    EXPECT_EQ(s.cameras[0].name, "cam");
    EXPECT_DOUBLE_EQ(s.cameras[0].yfov, 0.5);
    EXPECT_DOUBLE_EQ(s.cameras[0].aspectRatio, 1.5);
    expectNear(s.cameras[0].worldFromCamera.translation, {0, 1, 5});
}

TEST(GltfImport, MediumExtras) {
    GltfBuilder b = quadScene();
    b.j["scenes"][0]["extras"] = {{"haze", {{"medium", {{"sigma_t", 0.2}, {"sigma_s", 0.1}, {"g", 0.3}}}}}};
    const Scene s = loadScene(b.writeGltf("medium.gltf"));
    ASSERT_TRUE(s.medium.sigmaT && s.medium.sigmaS && s.medium.g);
    EXPECT_DOUBLE_EQ(*s.medium.sigmaT, 0.2);
    EXPECT_DOUBLE_EQ(*s.medium.sigmaS, 0.1);
    EXPECT_DOUBLE_EQ(*s.medium.g, 0.3);

    b.j["scenes"][0]["extras"]["haze"]["medium"]["sigma_t"] = "thick"; // wrong type
    std::string msg = errorOf([&] { loadScene(b.writeGltf("medium_bad.gltf")); });
    EXPECT_NE(msg.find("medium_bad.gltf: scene.extras.haze.medium.sigma_t: must be a number"), std::string::npos) << msg;

    b.j["scenes"][0]["extras"]["haze"]["medium"] = {{"g", 0.3}, {"sigma", 1}}; // unknown key
    msg = errorOf([&] { loadScene(b.writeGltf("medium_key.gltf")); });
    EXPECT_NE(msg.find("scene.extras.haze.medium.sigma: unknown key"), std::string::npos) << msg;

    b.j["scenes"][0]["extras"]["haze"] = 3; // not an object
    msg = errorOf([&] { loadScene(b.writeGltf("medium_haze.gltf")); });
    EXPECT_NE(msg.find("scene.extras.haze: must be an object"), std::string::npos) << msg;
}

TEST(GltfImport, IndexOutOfRange) {
    GltfBuilder b;
    const int pos = b.addPositions(quadPositions());
    // index 7 with only 4 vertices
    b.addNode({{"name", "T"}, {"mesh", b.addMesh(pos, b.addIndices(std::vector<std::uint16_t>{0, 1, 7}), 4, -1, "Table")}});
    b.setScene({0});
    const std::string msg = errorOf([&] { loadScene(b.writeGltf("badindex.gltf")); });
    EXPECT_NE(msg.find("badindex.gltf: node \"T\" mesh \"Table\" primitive 0: index 7 out of range (4 vertices)"),
              std::string::npos)
        << msg;
}

TEST(GltfImport, ShortBuffer) {
    GltfBuilder b = quadScene();
    b.j["accessors"][0]["count"] = 5; // positions accessor claims 5 vertices, the view holds 4
    std::string msg = errorOf([&] { loadScene(b.writeGltf("short.gltf")); });
    EXPECT_NE(msg.find("POSITION: accessor 0: 5 elements of 12 bytes"), std::string::npos) << msg;
    EXPECT_NE(msg.find("exceed bufferView 0 (48 bytes)"), std::string::npos) << msg;

    GltfBuilder huge = quadScene();
    huge.j["accessors"][0]["count"] = 1000000000; // a lying count must not make the importer allocate
    msg = errorOf([&] { loadScene(huge.writeGltf("hugecount.gltf")); });
    EXPECT_NE(msg.find("hugecount.gltf: node 0 mesh \"Quad\" primitive 0: POSITION: accessor 0: 1000000000 elements"),
              std::string::npos)
        << msg;

    GltfBuilder c = quadScene();
    c.j["bufferViews"][1]["byteLength"] = 4096; // view runs past the end of the buffer
    msg = errorOf([&] { loadScene(c.writeGltf("shortview.gltf")); });
    EXPECT_NE(msg.find("bufferView 1: byteOffset 48 + byteLength 4096 exceeds buffer 0"), std::string::npos) << msg;
}

TEST(GltfImport, NonFiniteVertex) {
    GltfBuilder b;
    auto p = quadPositions();
    p[2][1] = std::numeric_limits<float>::quiet_NaN(); // NaN vertex
    b.addNode({{"name", "N"}, {"mesh", b.addMesh(b.addPositions(p), -1, 6, -1, "M")}});
    b.setScene({0});
    const std::string msg = errorOf([&] { loadScene(b.writeGltf("nan.gltf")); });
    EXPECT_NE(msg.find("nan.gltf: node \"N\" mesh \"M\" primitive 0: vertex 2 position is not finite"),
              std::string::npos)
        << msg;
}

TEST(GltfImport, EmptyMeshAndNoObjects) {
    GltfBuilder b;
    // only two vertices in a TRIANGLES primitive: no triangles
    b.addNode({{"mesh", b.addMesh(b.addPositions({{0, 0, 0}, {1, 0, 0}}), -1, 5, -1, "Empty")}});
    b.setScene({0});
    std::string msg = errorOf([&] { loadScene(b.writeGltf("empty.gltf")); });
    EXPECT_NE(msg.find("empty.gltf: node 0 mesh \"Empty\": no triangles (empty mesh)"), std::string::npos) << msg;

    GltfBuilder c;
    c.addNode({{"name", "lonely"}}); // a node without a mesh
    c.setScene({0});
    msg = errorOf([&] { loadScene(c.writeGltf("noobjects.gltf")); });
    EXPECT_NE(msg.find("noobjects.gltf: no objects (no mesh nodes in scene 0)"), std::string::npos) << msg;
}

TEST(GltfImport, NoScenesUsesRootNodes) {
    GltfBuilder b = quadScene({{"children", {1}}});
    b.addNode({{"mesh", 0}, {"translation", {0, 0, 1}}});
    b.j.erase("scenes");
    const Scene s = loadScene(b.writeGltf("noscenes.gltf"));
    ASSERT_EQ(s.objects.size(), 2u);
    EXPECT_EQ(s.objects[1].worldFromObject.translation, (Vec3{0, 0, 1}));
}

TEST(GltfImport, CycleIsAnError) {
    GltfBuilder b = quadScene({{"children", {1}}});
    b.addNode({{"children", {0}}}); // node 1 → node 0 → node 1
    const std::string msg = errorOf([&] { loadScene(b.writeGltf("cycle.gltf")); });
    EXPECT_NE(msg.find("reached twice"), std::string::npos) << msg;
}

TEST(GltfImport, MissingFileAndBrokenJson) {
    std::string msg = errorOf([] { loadScene("/nonexistent/dir/scene.gltf"); });
    EXPECT_EQ(msg, "/nonexistent/dir/scene.gltf: cannot open file (No such file or directory)");
    const std::string path = writeFile("broken.gltf", "{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [");
    msg = errorOf([&] { loadScene(path); });
    EXPECT_NE(msg.find("broken.gltf"), std::string::npos) << msg;
}

TEST(GltfImport, DamagedFilesGiveErrorsNotCrashes) {
    // Truncations and byte flips of a real GLB: each either loads or throws
    // haze::Error naming the file (never anything else, never a crash).
    std::ifstream in(kShared + "/tinygltf/good/box01.glb", std::ios::binary);
    const std::string good((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    ASSERT_GT(good.size(), 1000u);
    std::vector<std::string> variants;
    for (std::size_t n = 0; n < good.size(); n += 13) variants.push_back(good.substr(0, n)); // truncated
    std::mt19937 rng(2024);
    for (int k = 0; k < 300; ++k) { // one to three random bytes changed
        std::string s = good;
        for (int j = 0; j <= k % 3; ++j) s[rng() % s.size()] = char(rng() & 0xff);
        variants.push_back(s);
    }
    int loaded = 0, failed = 0;
    for (std::size_t i = 0; i < variants.size(); ++i) {
        const std::string path = writeFile("damaged.glb", variants[i]);
        try {
            loadScene(path);
            ++loaded;
        } catch (const haze::Error& e) {
            ++failed;
            EXPECT_NE(std::string(e.what()).find("damaged.glb"), std::string::npos) << e.what();
        } catch (const std::exception& e) {
            ADD_FAILURE() << "variant " << i << ": not a haze::Error: " << e.what();
        }
    }
    std::cout << "  damaged variants: " << loaded << " loaded, " << failed << " rejected\n";
    EXPECT_GT(failed, 0);
}

TEST(GltfImport, CompressedGeometryIsRefused) {
    GltfBuilder b = quadScene();
    b.j["extensionsUsed"] = {"KHR_draco_mesh_compression"};
    b.j["extensionsRequired"] = {"KHR_draco_mesh_compression"}; // geometry we cannot decode
    const std::string msg = errorOf([&] { loadScene(b.writeGltf("draco.gltf")); });
    EXPECT_NE(msg.find("draco.gltf: required extension KHR_draco_mesh_compression is not supported"), std::string::npos)
        << msg;
}
