// Single-mesh formats through CGAL's soup readers, loadScene() dispatch, and
// meshHash().

#include "haze/scene/scene.h"
#include "scene_test_util.h"

using namespace haze;
using namespace haze::scene;
using namespace haze::scene::test;

namespace {

// A unit square as one quad (OBJ/OFF/PLY fan-triangulate it) — CCW from +z.
const char* kObj = "# quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
const char* kOff = "OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
const char* kPly =
    "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
    "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
const char* kStl =
    "solid quad\n"
    "facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 1 1 0\nendloop\nendfacet\n"
    "facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\n"
    "endsolid quad\n";

void expectQuad(const Scene& s, const std::string& name) {
    ASSERT_EQ(s.objects.size(), 1u);
    const Object& o = s.objects[0];
    EXPECT_EQ(o.name, name);
    EXPECT_EQ(o.nodeIndex, -1);
    EXPECT_TRUE(o.worldFromObject == Affine{});
    ASSERT_EQ(o.triangles.size(), 2u);
    EXPECT_EQ(o.triangleMaterials, (std::vector<std::uint32_t>{0, 0}));
    ASSERT_EQ(s.materials.size(), 1u);
    EXPECT_FALSE(s.materials[0].isEmissive());
    double area = 0;
    for (const Triangle& t : o.triangles) {
        const Vec3 n = cross(o.positions[t[1]] - o.positions[t[0]], o.positions[t[2]] - o.positions[t[0]]);
        EXPECT_GT(n.z, 0); // winding kept
        area += 0.5 * length(n);
    }
    EXPECT_DOUBLE_EQ(area, 1.0);
}

} // namespace

TEST(MeshImport, Obj) { expectQuad(loadScene(writeFile("quad.obj", kObj)), "quad"); }
TEST(MeshImport, Off) { expectQuad(loadScene(writeFile("quad.off", kOff)), "quad"); }
TEST(MeshImport, Ply) { expectQuad(loadScene(writeFile("quad.ply", kPly)), "quad"); }
TEST(MeshImport, Stl) { expectQuad(loadScene(writeFile("quad.stl", kStl)), "quad"); }

TEST(MeshImport, ExtensionIsCaseInsensitiveAndNameIsSanitised) {
    expectQuad(loadScene(writeFile("my quad #1.OBJ", kObj)), "my_quad__1");
}

TEST(MeshImport, Errors) {
    std::string msg = errorOf([] { loadScene("/nonexistent/mesh.obj"); });
    EXPECT_EQ(msg, "/nonexistent/mesh.obj: cannot open file (No such file or directory)");

    msg = errorOf([] { loadScene(writeFile("mesh.xyz", "hello")); });
    EXPECT_NE(msg.find("mesh.xyz: unsupported file type \".xyz\""), std::string::npos) << msg;

    // index 9 of 4 vertices
    msg = errorOf([] { loadScene(writeFile("badindex.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 9\n")); });
    EXPECT_NE(msg.find("badindex.off"), std::string::npos) << msg;

    // no faces at all
    msg = errorOf([] { loadScene(writeFile("nofaces.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n")); });
    EXPECT_NE(msg.find("nofaces.obj"), std::string::npos) << msg;

    // a non-finite coordinate
    msg = errorOf([] { loadScene(writeFile("nan.off", "OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n")); });
    EXPECT_NE(msg.find("nan.off"), std::string::npos) << msg;

    // garbage
    msg = errorOf([] { loadScene(writeFile("garbage.ply", "this is not a ply file\n")); });
    EXPECT_NE(msg.find("garbage.ply: cannot read mesh"), std::string::npos) << msg;
}

TEST(MeshHash, DependsOnGeometryAndEmissionNotOnTransformOrName) {
    Scene s = loadScene(writeFile("hash.obj", kObj));
    Object o = s.objects[0];
    const std::string h0 = meshHash(o, s.materials);
    EXPECT_EQ(h0.size(), 64u);
    EXPECT_EQ(h0, meshHash(o, s.materials)); // deterministic

    Object moved = o;
    moved.worldFromObject.translation = {1, 2, 3};
    moved.name = "renamed";
    EXPECT_EQ(meshHash(moved, s.materials), h0);

    Object bent = o;
    bent.positions[2].z = 1e-9;
    EXPECT_NE(meshHash(bent, s.materials), h0);

    Object rewound = o;
    std::swap(rewound.triangles[0][1], rewound.triangles[0][2]);
    EXPECT_NE(meshHash(rewound, s.materials), h0);

    std::vector<Material> lit = s.materials;
    lit[0].emission = {1, 1, 1};
    EXPECT_NE(meshHash(o, lit), h0);
    std::vector<Material> sided = s.materials;
    sided[0].doubleSided = true;
    EXPECT_NE(meshHash(o, sided), h0);
    std::vector<Material> tinted = s.materials;
    tinted[0].baseColor = {0.1, 0.2, 0.3}; // albedo does not enter the hash (the bake does not use it)
    EXPECT_EQ(meshHash(o, tinted), h0);
}
