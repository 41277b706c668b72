// Occluder proxies fitted to closed meshes (haze/scene/proxy_fit.h): the
// pieces each kind of solid gets, against its closed-form shape and volume,
// the example table's five boxes, and the reasons when none fits.

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "bake_fixtures.h"
#include "haze/bake/bake.h"
#include "haze/format/field_io.h"
#include "haze/scene/proxy_fit.h"
#include "haze/scene/repair.h"

namespace haze::scene {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Volumes here are sums of O(10²) tetrahedra of O(1) coordinates: their
// relative rounding is ~10²·2⁻⁵³ ≈ 1e-14; 1e-12 bounds it with margin.
constexpr double kRounding = 1e-12;

using Method = OccluderProxy::Method;

// A box of half extents h about `centre`, axes the columns of `rotation`, 8 shared vertices, outward CCW.
void addBox(Object& o, const Vec3& centre, const Vec3& h, const Mat3& rotation = Mat3::identity()) {
    const auto base = std::uint32_t(o.positions.size());
    for (int i = 0; i < 8; ++i) {
        const Vec3 local((i & 1 ? 1 : -1) * h.x, (i & 2 ? 1 : -1) * h.y, (i & 4 ? 1 : -1) * h.z);
        o.positions.push_back(centre + rotation * local);
    }
    // Faces as corner bits, CCW seen from outside.
    const int quads[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
    for (const auto& q : quads) {
        o.triangles.push_back({base + q[0], base + q[1], base + q[2]});
        o.triangles.push_back({base + q[0], base + q[2], base + q[3]});
    }
    o.triangleMaterials.resize(o.triangles.size(), 0);
}

double signedVolume(const Object& o) {
    double v = 0;
    for (const Triangle& t : o.triangles)
        v += dot(o.positions[t[0]], cross(o.positions[t[1]], o.positions[t[2]])) / 6;
    return v;
}

double boxVolume(const OccluderProxy::Box& b) { return 8 * b.halfExtents.x * b.halfExtents.y * b.halfExtents.z; }

// Vertices and faces of a closed mesh given as polygons (fans), vertices shared.
Object polyhedron(const std::vector<Vec3>& vertices, const std::vector<std::vector<std::uint32_t>>& faces) {
    Object o;
    o.positions = vertices;
    for (const auto& f : faces)
        for (std::size_t i = 1; i + 1 < f.size(); ++i) o.triangles.push_back({f[0], f[i], f[i + 1]});
    for (Triangle& t : o.triangles) { // orient outward (the solids here are star-shaped about their centroid)
        Vec3 c;
        for (const Vec3& v : vertices) c += v / double(vertices.size());
        const Vec3 a = o.positions[t[0]], b = o.positions[t[1]], d = o.positions[t[2]];
        if (dot(cross(b - a, d - a), a - c) < 0) std::swap(t[1], t[2]);
    }
    o.triangleMaterials.assign(o.triangles.size(), 0);
    return o;
}

// The surface of a union of unit cells (x, y, z integer corners), faces between cells left out; shared vertices.
Object voxels(const std::vector<std::array<int, 3>>& cells) {
    Object o;
    std::map<std::array<int, 3>, std::uint32_t> index;
    auto vertex = [&](int x, int y, int z) {
        const auto [it, inserted] = index.emplace(std::array<int, 3>{x, y, z}, std::uint32_t(o.positions.size()));
        if (inserted) o.positions.push_back(Vec3(x, y, z));
        return it->second;
    };
    auto filled = [&](int x, int y, int z) {
        return std::find(cells.begin(), cells.end(), std::array<int, 3>{x, y, z}) != cells.end();
    };
    for (const auto& c : cells)
        for (int axis = 0; axis < 3; ++axis)
            for (int s : {-1, 1}) {
                std::array<int, 3> n = c;
                n[axis] += s;
                if (filled(n[0], n[1], n[2])) continue;
                const int u = (axis + 1) % 3, w = (axis + 2) % 3;
                std::array<std::array<int, 3>, 4> q;
                for (int k = 0; k < 4; ++k) {
                    q[k] = c;
                    q[k][axis] += s > 0 ? 1 : 0;
                    q[k][u] += (k == 1 || k == 2) ? 1 : 0;
                    q[k][w] += (k >= 2) ? 1 : 0;
                }
                std::uint32_t id[4];
                for (int k = 0; k < 4; ++k) id[k] = vertex(q[k][0], q[k][1], q[k][2]);
                // (u, w) winds CCW about +axis; flip for the −axis face.
                if (s > 0) {
                    o.triangles.push_back({id[0], id[1], id[2]});
                    o.triangles.push_back({id[0], id[2], id[3]});
                } else {
                    o.triangles.push_back({id[0], id[2], id[1]});
                    o.triangles.push_back({id[0], id[3], id[2]});
                }
            }
    o.triangleMaterials.assign(o.triangles.size(), 0);
    return o;
}

Mat3 rotation(const Vec3& axis, double angle) {
    const Vec3 k = normalize(axis);
    const double c = std::cos(angle), s = std::sin(angle);
    Mat3 r;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            const double cr = (i == j) ? 0 : ((i + 1) % 3 == j ? -1 : 1) * k[3 - i - j];
            r.m[i][j] = c * (i == j) + (1 - c) * k[i] * k[j] + s * cr;
        }
    return r;
}

// A torus (R = 1, r = 0.3) of nu × nv quads, wound outward.
Object torusMesh(int nu, int nv) {
    Object torus;
    for (int i = 0; i < nu; ++i)
        for (int j = 0; j < nv; ++j) {
            const double u = 2 * kPi * i / nu, w = 2 * kPi * j / nv;
            torus.positions.push_back(
                Vec3((1 + 0.3 * std::cos(w)) * std::cos(u), 0.3 * std::sin(w), (1 + 0.3 * std::cos(w)) * std::sin(u)));
        }
    auto at = [&](int i, int j) { return std::uint32_t((i % nu) * nv + (j % nv)); };
    for (int i = 0; i < nu; ++i)
        for (int j = 0; j < nv; ++j) {
            torus.triangles.push_back({at(i, j), at(i, j + 1), at(i + 1, j)});
            torus.triangles.push_back({at(i + 1, j), at(i, j + 1), at(i + 1, j + 1)});
        }
    if (signedVolume(torus) < 0)
        for (Triangle& t : torus.triangles) std::swap(t[1], t[2]);
    torus.triangleMaterials.assign(torus.triangles.size(), 0);
    return torus;
}

TEST(OccluderProxyFit, AUnitCubeIsItsBox) {
    Object o;
    addBox(o, {0, 0, 0}, {0.5, 0.5, 0.5});
    const OccluderProxy p = fitOccluderProxy(o);
    ASSERT_EQ(p.method, Method::Box) << p.reason;
    ASSERT_EQ(p.boxes.size(), 1u);
    const auto& b = p.boxes[0];
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(b.halfExtents[i], 0.5, 1e-15) << i;
    EXPECT_NEAR(length(b.centre), 0, 1e-15);
    EXPECT_LE(p.fitError, kRounding);
}

TEST(OccluderProxyFit, ARotatedBoxIsFoundWithItsRotation) {
    Object o;
    const Mat3 r = rotation({1, 2, 3}, 0.7);
    const Vec3 h(0.3, 0.5, 0.8), centre(1, -2, 0.5);
    addBox(o, centre, h, r);
    const OccluderProxy p = fitOccluderProxy(o);
    ASSERT_EQ(p.method, Method::Box) << p.reason;
    const auto& b = p.boxes[0];
    EXPECT_NEAR(length(b.centre - centre), 0, 1e-12);
    // Each fitted axis is one of the rotation's columns up to sign, with that column's half extent.
    for (int i = 0; i < 3; ++i) {
        int match = -1;
        for (int j = 0; j < 3; ++j) {
            const Vec3 column(r.m[0][j], r.m[1][j], r.m[2][j]);
            if (std::abs(std::abs(dot(b.axes[i], column)) - 1) <= 1e-12) match = j;
        }
        ASSERT_GE(match, 0) << "axis " << i << " = (" << b.axes[i].x << ", " << b.axes[i].y << ", " << b.axes[i].z << ")";
        EXPECT_NEAR(b.halfExtents[i], h[match], 1e-12) << i;
    }
    EXPECT_LE(p.fitError, kRounding);
}

TEST(OccluderProxyFit, AUvSphereIsASphereWithinItsTessellationBound) {
    const double r = 0.7;
    const int lat = 32, lon = 64;
    std::vector<Vec3> v;
    for (int i = 0; i <= lat; ++i)
        for (int j = 0; j < lon; ++j) {
            if ((i == 0 || i == lat) && j > 0) continue; // one vertex per pole
            const double th = kPi * i / lat, ph = 2 * kPi * j / lon;
            v.push_back(Vec3(r * std::sin(th) * std::cos(ph), r * std::cos(th), r * std::sin(th) * std::sin(ph)));
        }
    auto at = [&](int i, int j) -> std::uint32_t {
        if (i == 0) return 0;
        if (i == lat) return std::uint32_t(v.size() - 1);
        return std::uint32_t(1 + (i - 1) * lon + (j % lon));
    };
    Object o;
    o.positions = v;
    for (int i = 0; i < lat; ++i)
        for (int j = 0; j < lon; ++j) {
            if (i > 0) o.triangles.push_back({at(i, j), at(i + 1, j), at(i, j + 1)});
            if (i + 1 < lat) o.triangles.push_back({at(i, j + 1), at(i + 1, j), at(i + 1, j + 1)});
        }
    for (Triangle& t : o.triangles) {
        const Vec3 a = o.positions[t[0]], b = o.positions[t[1]], c = o.positions[t[2]];
        if (dot(cross(b - a, c - a), a + b + c) < 0) std::swap(t[1], t[2]);
    }
    o.triangleMaterials.assign(o.triangles.size(), 0);
    const OccluderProxy p = fitOccluderProxy(o);
    ASSERT_EQ(p.method, Method::Sphere) << p.reason;
    // Symmetric about the origin: the volume centroid is 0 and every vertex is at r, to rounding.
    EXPECT_NEAR(length(p.spheres[0].centre), 0, 1e-14);
    EXPECT_NEAR(p.spheres[0].radius, r, 1e-14);
    // Every face lies in the hull of the cap of angular radius β (its longest
    // edge's angle) about one of its vertices, so at distance ≥ r·cos β from
    // the centre: the mesh holds the ball of that radius and its volume V is
    // ≥ (4/3)π(r cos β)³. β ≤ the cell's diagonal √((π/lat)² + (2π/lon)²).
    const double beta = std::hypot(kPi / lat, 2 * kPi / lon);
    const double bound = 1 / std::pow(std::cos(beta), 3) - 1;
    const double volume = signedVolume(o);
    EXPECT_NEAR(p.fitError, 4.0 / 3.0 * kPi * r * r * r / volume - 1, kRounding);
    EXPECT_GT(p.fitError, 0);
    EXPECT_LE(p.fitError, bound);
}

void expectPlanes(const OccluderProxy& p, const std::vector<Vec3>& normals, double offset) {
    ASSERT_EQ(p.method, Method::Hull) << p.reason;
    ASSERT_EQ(p.hulls.size(), 1u);
    const auto& h = p.hulls[0];
    ASSERT_EQ(h.normals.size(), normals.size());
    for (const Vec3& n : normals) {
        bool found = false;
        for (std::size_t i = 0; i < h.normals.size(); ++i)
            if (length(h.normals[i] - n) <= 1e-12) {
                found = true;
                EXPECT_NEAR(h.offsets[i], offset, 1e-12);
            }
        EXPECT_TRUE(found) << "plane (" << n.x << ", " << n.y << ", " << n.z << ") missing";
    }
    EXPECT_LE(p.fitError, kRounding);
}

TEST(OccluderProxyFit, ATetrahedronAndAnOctahedronAreHullsOfTheirFacePlanes) {
    // Regular tetrahedron on alternate cube corners: the face opposite v has normal −v/√3 at distance 1/√3.
    const std::vector<Vec3> tv = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
    const Object tet = polyhedron(tv, {{0, 1, 2}, {0, 1, 3}, {0, 2, 3}, {1, 2, 3}});
    std::vector<Vec3> tn;
    for (const Vec3& v : tv) tn.push_back(-v / std::sqrt(3.0));
    expectPlanes(fitOccluderProxy(tet), tn, 1 / std::sqrt(3.0));
    // Octahedron ±e_i: faces (±1, ±1, ±1)/√3 at distance 1/√3.
    const std::vector<Vec3> ov = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
    std::vector<std::vector<std::uint32_t>> faces;
    std::vector<Vec3> on;
    for (std::uint32_t x : {0u, 1u})
        for (std::uint32_t y : {2u, 3u})
            for (std::uint32_t z : {4u, 5u}) {
                faces.push_back({x, y, z});
                on.push_back((ov[x] + ov[y] + ov[z]) / std::sqrt(3.0));
            }
    expectPlanes(fitOccluderProxy(polyhedron(ov, faces)), on, 1 / std::sqrt(3.0));
}

// The pieces are boxes that each hold their part of the solid, so their
// union holds it; when their volumes add up to its volume they tile it exactly.
void expectTilingBoxes(const OccluderProxy& p, std::size_t count, double volume, double tolerance) {
    ASSERT_EQ(p.method, Method::Decomposition) << p.reason;
    EXPECT_EQ(p.boxes.size(), count);
    EXPECT_TRUE(p.spheres.empty());
    EXPECT_TRUE(p.hulls.empty());
    double sum = 0;
    for (const auto& b : p.boxes) sum += boxVolume(b);
    EXPECT_NEAR(sum, volume, tolerance * volume);
    EXPECT_LE(p.fitError, tolerance);
}

TEST(OccluderProxyFit, AnLShapedSolidIsCutIntoTwoBoxes) {
    // One closed mesh: three unit cells in an L, height 1 (volume 3).
    const Object l = voxels({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}});
    ASSERT_NEAR(signedVolume(l), 3, kRounding);
    const OccluderProxy p = fitOccluderProxy(l);
    expectTilingBoxes(p, 2, 3, kRounding);
    std::vector<double> volumes;
    for (const auto& b : p.boxes) volumes.push_back(boxVolume(b));
    std::sort(volumes.begin(), volumes.end());
    EXPECT_NEAR(volumes[0], 1, kRounding);
    EXPECT_NEAR(volumes[1], 2, kRounding);
    // Two separate boxes touching along a face are two components: two boxes.
    Object two;
    addBox(two, {0.5, 0.5, 0.5}, {0.5, 0.5, 0.5});
    addBox(two, {1.5, 0.5, 1}, {0.5, 0.5, 1});
    expectTilingBoxes(fitOccluderProxy(two), 2, 3, kRounding);
}

TEST(OccluderProxyFit, TheExampleTableIsItsTopAndFourLegs) {
    const Scene scene = loadScene(std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf");
    std::map<std::string, Object> objects;
    for (Object o : scene.objects) {
        repairObject(o, "table");
        objects[o.name] = o;
    }
    const auto start = std::chrono::steady_clock::now();
    const OccluderProxy p = fitOccluderProxy(objects.at("Table"));
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("table: %s in %.2f ms\n", describe(p).c_str(), seconds * 1e3);
    // make_scene.py: a top 1.2 × 0.05 × 0.8 m and four legs 0.05 × 0.725 × 0.05 m.
    // The glTF stores float32 positions: each extent is off by at most two
    // float32 roundings of coordinates ≤ 0.8 (2·2⁻²⁵ ≈ 6e-8 m), relative
    // ≤ 6e-8/0.05 per extent of the smallest, 3.6e-6 over three: 1e-5.
    const double volume = 1.2 * 0.05 * 0.8 + 4 * 0.05 * 0.725 * 0.05;
    expectTilingBoxes(p, 5, volume, 1e-5);
    EXPECT_LE(p.fitError, kRounding); // the boxes and the mesh share the same float32 corners
    int tops = 0, legs = 0;
    for (const auto& b : p.boxes) {
        std::array<double, 3> e = {b.halfExtents.x, b.halfExtents.y, b.halfExtents.z};
        std::sort(e.begin(), e.end());
        if (std::abs(e[0] - 0.025) < 1e-6 && std::abs(e[1] - 0.4) < 1e-6 && std::abs(e[2] - 0.6) < 1e-6) ++tops;
        if (std::abs(e[0] - 0.025) < 1e-6 && std::abs(e[1] - 0.025) < 1e-6 && std::abs(e[2] - 0.3625) < 1e-6) ++legs;
    }
    EXPECT_EQ(tops, 1);
    EXPECT_EQ(legs, 4);
    // The floor and the light are open quads: no volume to stand for.
    for (const char* name : {"Floor", "AreaLight"}) {
        const OccluderProxy open = fitOccluderProxy(objects.at(name));
        EXPECT_EQ(open.method, Method::None) << name;
        EXPECT_NE(open.reason.find("not closed"), std::string::npos) << open.reason;
    }
}

TEST(OccluderProxyFit, WhatNeedsTooManyPiecesOrIsNotClosedIsSaidWhy) {
    // Nine separate cubes need nine pieces.
    Object nine;
    for (int i = 0; i < 9; ++i) addBox(nine, {2.0 * i, 0, 0}, {0.5, 0.5, 0.5});
    const OccluderProxy many = fitOccluderProxy(nine);
    EXPECT_EQ(many.method, Method::None);
    EXPECT_NE(many.reason.find("needs more than 8 convex pieces"), std::string::npos) << many.reason;
    // A torus (R = 1, r = 0.3): no piece fits its hole and its ring needs more than 8.
    const int nu = 24, nv = 12;
    const Object torus = torusMesh(nu, nv);
    const auto start = std::chrono::steady_clock::now();
    const OccluderProxy ring = fitOccluderProxy(torus);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("torus %dx%d: %s in %.2f ms\n", nu, nv, describe(ring).c_str(), seconds * 1e3);
    EXPECT_EQ(ring.method, Method::None);
    EXPECT_FALSE(ring.reason.empty());
    // A torus with more triangles than decomposition is tried for, and a
    // mesh above the whole fit's limit: said, not attempted.
    const Object fine = torusMesh(48, 24); // 2304 triangles
    const OccluderProxy fineRing = fitOccluderProxy(fine);
    EXPECT_EQ(fineRing.method, Method::None);
    EXPECT_NE(fineRing.reason.find("decomposition is tried up to 1000 triangles, it has 2304"), std::string::npos)
        << fineRing.reason;
    Object big;
    for (int i = 0; i < 1700; ++i) addBox(big, {2.0 * i, 0, 0}, {0.5, 0.5, 0.5}); // 20400 triangles
    const OccluderProxy bigFit = fitOccluderProxy(big);
    EXPECT_EQ(bigFit.method, Method::None);
    EXPECT_EQ(bigFit.reason, "20400 triangles, more than 20000: no proxy fitted");
    // A cube without its top: open.
    Object open;
    addBox(open, {0, 0, 0}, {0.5, 0.5, 0.5});
    open.triangles.resize(10);
    open.triangleMaterials.resize(10);
    const OccluderProxy hole = fitOccluderProxy(open);
    EXPECT_EQ(hole.method, Method::None);
    EXPECT_EQ(hole.reason, "not closed (4 open or inconsistently wound edges)");
    // A cube turned inside out encloses negative volume.
    Object inward;
    addBox(inward, {0, 0, 0}, {0.5, 0.5, 0.5});
    for (Triangle& t : inward.triangles) std::swap(t[1], t[2]);
    const OccluderProxy inside = fitOccluderProxy(inward);
    EXPECT_EQ(inside.method, Method::None);
    EXPECT_NE(inside.reason.find("encloses no volume"), std::string::npos) << inside.reason;
}

TEST(OccluderProxyFit, IsDeterministic) {
    const Object l = voxels({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}});
    EXPECT_EQ(encodeOccluderProxy(fitOccluderProxy(l)), encodeOccluderProxy(fitOccluderProxy(l)));
}

// The bake writes the fitted proxy into every OOF (format 1.1) and names it
// in the manifest; with proxies off, OOFs are 1.0 without one.
void checkExampleBake(bool proxies) {
    const Scene scene = loadScene(std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf");
    bake::BakeParameters p;
    p.nShells = 2;
    p.nTheta = 4;
    p.nPhi = 4;
    p.raysPerSample = 64;
    p.proxies = proxies;
    const std::string dir = test::freshDirectory(std::string("occluder-proxy-bake-") + (proxies ? "on" : "off"));
    const bake::BakeReport report = bake::bake(scene, p, dir);
    std::ifstream in(report.manifestPath);
    const nlohmann::json manifest = nlohmann::json::parse(in);
    std::map<std::string, Object> repaired;
    for (Object o : scene.objects) {
        repairObject(o, "table");
        repaired[o.name] = o;
    }
    int oofs = 0;
    for (const bake::AssetRecord& a : report.jobs.at(0).assets) {
        if (a.kind != FieldKind::ObjectOcclusion) continue;
        ++oofs;
        const FieldFileInfo info = readFieldInfo(a.path);
        const std::optional<OccluderProxy>& stored = info.header.metadata.occluderProxy;
        const std::string path = std::filesystem::path(a.path).filename().string();
        nlohmann::json record;
        for (const auto& r : manifest.at("jobs").at(0).at("assets"))
            if (std::filesystem::path(r.at("path").get<std::string>()).filename() == path) record = r;
        ASSERT_FALSE(record.is_null()) << path << " missing from the manifest";
        EXPECT_EQ(info.versionMajor, 1) << path;
        if (!proxies) {
            EXPECT_EQ(info.versionMinor, 0) << path;
            EXPECT_FALSE(stored) << path;
            EXPECT_FALSE(record.contains("proxy")) << path;
            continue;
        }
        EXPECT_EQ(info.versionMinor, 1) << path;
        ASSERT_TRUE(stored) << path;
        const OccluderProxy fitted = fitOccluderProxy(repaired.at(a.objectName));
        EXPECT_EQ(encodeOccluderProxy(*stored), encodeOccluderProxy(fitted)) << path;
        EXPECT_EQ(record.value("proxy", ""), describe(fitted)) << path;
        EXPECT_EQ(a.proxyMissing, fitted.method == OccluderProxy::Method::None) << path;
        if (a.objectName == "Table") {
            EXPECT_EQ(stored->method, OccluderProxy::Method::Decomposition);
            EXPECT_EQ(stored->boxes.size(), 5u);
        }
    }
    EXPECT_EQ(oofs, 3); // floor, table and the light (an occluder of other lights)
}

TEST(OccluderProxyBake, ExampleOofsCarryTheirProxyInFormat11) { checkExampleBake(true); }
TEST(OccluderProxyBake, WithoutProxiesOofsAreFormat10) { checkExampleBake(false); }

} // namespace
} // namespace haze::scene
