// repairObject(): each fixture labels the defects it builds, and the report
// must count exactly those.

#include <algorithm>
#include <set>

#include "haze/scene/repair.h"
#include "scene_test_util.h"

using namespace haze;
using namespace haze::scene;
using namespace haze::scene::test;

namespace {

/// Unit cube [0,1]³, vertex i at (i&1, (i>>1)&1, (i>>2)&1), CCW outward triangles.
Object cube(Vec3 offset = {}, double size = 1) {
    Object o;
    o.name = "cube";
    for (int i = 0; i < 8; ++i) o.positions.push_back(offset + Vec3(i & 1, (i >> 1) & 1, (i >> 2) & 1) * size);
    o.triangles = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6}, {0, 1, 5}, {0, 5, 4},
                   {2, 6, 7}, {2, 7, 3}, {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
    for (std::uint32_t t = 0; t < o.triangles.size(); ++t) o.triangleMaterials.push_back(t);
    return o;
}

Object append(Object a, const Object& b) {
    const auto base = std::uint32_t(a.positions.size());
    a.positions.insert(a.positions.end(), b.positions.begin(), b.positions.end());
    for (std::size_t t = 0; t < b.triangles.size(); ++t) {
        a.triangles.push_back({b.triangles[t][0] + base, b.triangles[t][1] + base, b.triangles[t][2] + base});
        a.triangleMaterials.push_back(b.triangleMaterials[t] + 100);
    }
    return a;
}

double signedVolume(const Object& o) {
    double v = 0;
    for (const Triangle& t : o.triangles) v += dot(o.positions[t[0]], cross(o.positions[t[1]], o.positions[t[2]]));
    return v / 6;
}

/// The set of corner positions of a triangle, to compare faces across re-indexing.
std::set<std::array<double, 3>> cornerSet(const Object& o, const Triangle& t) {
    std::set<std::array<double, 3>> s;
    for (std::uint32_t i : t) s.insert({o.positions[i].x, o.positions[i].y, o.positions[i].z});
    return s;
}

/// Every output triangle still carries the material (here: the input index)
/// of the input triangle with the same corners.
void expectMaterialsFollowFaces(const Object& in, const Object& out) {
    ASSERT_EQ(out.triangleMaterials.size(), out.triangles.size());
    for (std::size_t f = 0; f < out.triangles.size(); ++f) {
        const std::uint32_t m = out.triangleMaterials[f];
        const auto it = std::find(in.triangleMaterials.begin(), in.triangleMaterials.end(), m);
        ASSERT_NE(it, in.triangleMaterials.end());
        EXPECT_EQ(cornerSet(out, out.triangles[f]), cornerSet(in, in.triangles[std::size_t(it - in.triangleMaterials.begin())]))
            << "face " << f;
    }
}

void expectAllZero(const RepairReport& r) {
    EXPECT_EQ(r.mergedVertices, 0);
    EXPECT_EQ(r.removedDegenerateFaces, 0);
    EXPECT_EQ(r.removedDuplicateFaces, 0);
    EXPECT_EQ(r.flippedFaces, 0);
    EXPECT_EQ(r.nonManifoldEdges, 0);
    EXPECT_EQ(r.boundaryEdges, 0);
    EXPECT_EQ(r.holes, 0);
    EXPECT_EQ(r.selfIntersections, 0);
    EXPECT_FALSE(r.orientationChanged);
    EXPECT_FALSE(r.anyChange());
}

} // namespace

TEST(Repair, CleanCubeIsUnchanged) {
    const Object in = cube();
    Object o = in;
    const RepairReport r = repairObject(o, "test");
    expectAllZero(r);
    EXPECT_TRUE(r.closed);
    EXPECT_TRUE(r.selfIntersectionsTested);
    EXPECT_EQ(o.triangles, in.triangles);
    EXPECT_EQ(o.positions, in.positions);
    EXPECT_EQ(o.triangleMaterials, in.triangleMaterials);
    EXPECT_NEAR(signedVolume(o), 1.0, 1e-12);
}

TEST(Repair, SoupDefectsAreCountedExactly) {
    Object in = cube();
    in.name = "soup";
    // duplicate point: vertex 8 repeats vertex 0, vertex 9 repeats vertex 7
    in.positions.push_back(in.positions[0]);
    in.positions.push_back(in.positions[7]);
    in.triangles[8] = {8, 4, 6};  // was {0, 4, 6}
    in.triangles[11] = {1, 9, 5}; // was {1, 7, 5}
    // flipped face ×2: reverse two of the cube's triangles
    in.triangles[0] = {0, 3, 2};
    in.triangles[6] = {2, 7, 6};
    // degenerate face: a repeated index
    in.triangles.push_back({0, 0, 1});
    in.triangleMaterials.push_back(50);
    // degenerate face: zero area (vertex 10 on the edge 0–1)
    in.positions.push_back({0.5, 0, 0});
    in.triangles.push_back({0, 10, 1});
    in.triangleMaterials.push_back(51);
    // duplicate face: triangle 2 again, rotated
    in.triangles.push_back({5, 7, 4});
    in.triangleMaterials.push_back(52);
    // duplicate face: triangle 3 again, reversed
    in.triangles.push_back({6, 7, 4});
    in.triangleMaterials.push_back(53);

    Object o = in;
    const RepairReport r = repairObject(o, "soup.obj");
    EXPECT_EQ(r.mergedVertices, 2);
    EXPECT_EQ(r.removedDegenerateFaces, 2);
    EXPECT_EQ(r.removedDuplicateFaces, 2);
    EXPECT_EQ(r.flippedFaces, 2);
    EXPECT_TRUE(r.orientationChanged);
    EXPECT_EQ(r.nonManifoldEdges, 0);
    EXPECT_EQ(r.boundaryEdges, 0);
    EXPECT_EQ(r.holes, 0);
    EXPECT_EQ(r.selfIntersections, 0);
    EXPECT_TRUE(r.closed);
    EXPECT_TRUE(r.anyChange());
    ASSERT_EQ(o.triangles.size(), 12u);
    EXPECT_NEAR(signedVolume(o), 1.0, 1e-12);
    EXPECT_EQ(o.triangleMaterials, (std::vector<std::uint32_t>{0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11}));
    expectMaterialsFollowFaces(in, o);

    // Same input, same output.
    Object again = in;
    repairObject(again, "soup.obj");
    EXPECT_EQ(again.triangles, o.triangles);
    EXPECT_EQ(again.positions, o.positions);
}

TEST(Repair, InwardCubeIsFlippedOutward) {
    Object in = cube();
    for (Triangle& t : in.triangles) std::swap(t[1], t[2]); // every face inward
    Object o = in;
    const RepairReport r = repairObject(o, "test");
    EXPECT_EQ(r.flippedFaces, 12);
    EXPECT_TRUE(r.orientationChanged);
    EXPECT_TRUE(r.closed);
    EXPECT_GT(signedVolume(o), 0);
    EXPECT_NEAR(signedVolume(o), 1.0, 1e-12);
    expectMaterialsFollowFaces(in, o);
}

TEST(Repair, CavityKeepsItsInwardShell) {
    // An outward cube around an inward, smaller cube: a hollow solid. The
    // inner shell must stay inward (it bounds the cavity).
    Object inner = cube({0.25, 0.25, 0.25}, 0.5);
    for (Triangle& t : inner.triangles) std::swap(t[1], t[2]);
    const Object in = append(cube(), inner);
    Object o = in;
    const RepairReport r = repairObject(o, "test");
    EXPECT_EQ(r.flippedFaces, 0);
    EXPECT_EQ(o.triangles, in.triangles);
    EXPECT_NEAR(signedVolume(o), 1.0 - 0.125, 1e-12);
}

TEST(Repair, OpenMeshReportsHoles) {
    Object in = cube();
    // hole: drop the top face (triangles 2, 3)
    in.triangles.erase(in.triangles.begin() + 2, in.triangles.begin() + 4);
    in.triangleMaterials.erase(in.triangleMaterials.begin() + 2, in.triangleMaterials.begin() + 4);
    Object o = in;
    RepairReport r = repairObject(o, "test");
    EXPECT_EQ(r.holes, 1);
    EXPECT_EQ(r.boundaryEdges, 4);
    EXPECT_FALSE(r.closed);
    EXPECT_EQ(r.flippedFaces, 0);
    EXPECT_EQ(o.triangles, in.triangles);

    // second hole: drop the bottom face too (triangles 0, 1)
    in.triangles.erase(in.triangles.begin(), in.triangles.begin() + 2);
    in.triangleMaterials.erase(in.triangleMaterials.begin(), in.triangleMaterials.begin() + 2);
    o = in;
    r = repairObject(o, "test");
    EXPECT_EQ(r.holes, 2);
    EXPECT_EQ(r.boundaryEdges, 8);
}

TEST(Repair, OpenMeshKeepsTheMajorityOrientation) {
    Object in = cube();
    in.triangles.erase(in.triangles.begin() + 2, in.triangles.begin() + 4); // open top
    in.triangleMaterials.erase(in.triangleMaterials.begin() + 2, in.triangleMaterials.begin() + 4);
    std::swap(in.triangles[0][1], in.triangles[0][2]); // one flipped face of ten
    Object o = in;
    const RepairReport r = repairObject(o, "test");
    EXPECT_EQ(r.flippedFaces, 1);
    expectMaterialsFollowFaces(in, o);
}

TEST(Repair, IntersectingCubesReportSelfIntersections) {
    const Object in = append(cube(), cube({0.5, 0.5, 0.5}));
    Object o = in;
    const RepairReport r = repairObject(o, "test");
    EXPECT_TRUE(r.selfIntersectionsTested);
    EXPECT_GT(r.selfIntersections, 0);
    EXPECT_TRUE(r.closed);
    EXPECT_EQ(r.flippedFaces, 0);
    EXPECT_EQ(o.triangles.size(), 24u);
    std::cout << "  intersecting pairs: " << r.selfIntersections << "\n";
}

TEST(Repair, NonManifoldEdgeIsDetectedWithoutCrashing) {
    Object in;
    in.name = "fin";
    // three triangles on the edge 0–1 (a non-manifold "book")
    in.positions = {{0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {0.5, -1, 0}, {0.5, 0, 1}};
    in.triangles = {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}};
    in.triangleMaterials = {7, 8, 9};
    Object o = in;
    const RepairReport r = repairObject(o, "test");
    EXPECT_EQ(r.nonManifoldEdges, 1);
    EXPECT_FALSE(r.closed);
    EXPECT_EQ(o.triangles.size(), 3u);
    for (const Triangle& t : o.triangles)
        for (std::uint32_t i : t) EXPECT_LT(i, o.positions.size());
    expectMaterialsFollowFaces(in, o);
    std::cout << "  notes: \"" << r.notes << "\", boundary edges " << r.boundaryEdges << "\n";
}

TEST(Repair, NothingLeftThrows) {
    Object o;
    o.name = "flat";
    o.positions = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
    o.triangles = {{0, 1, 2}}; // degenerate: collinear
    o.triangleMaterials = {0};
    const std::string msg = errorOf([&] { repairObject(o, "flat.obj"); });
    EXPECT_NE(msg.find("flat.obj: object \"flat\": no triangles left"), std::string::npos) << msg;
}
