// Light and occluder proxies (format/SPEC.md §6.9): their metadata encoding,
// rules, and the version a writer writes with them.

#include <gtest/gtest.h>

#include <filesystem>

#include "format/field_fixtures.h"
#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/format/proxy.h"
#include "haze/format/version.h"
#include "test_util.h"

namespace haze {
namespace {

namespace fs = std::filesystem;
using test::errorOf;
using testing::makeField;
using testing::wiggle;

LightProxy quadLight() {
    LightProxy p;
    p.shape = LightProxy::Shape::Polygons;
    p.polygons = {{{-0.5, 0, -0.25}, {-0.5, 0, 0.25}, {0.5, 0, 0.25}, {0.5, 0, -0.25}}}; // CCW seen from −Y
    p.fitError = 0.001953125;
    return p;
}

OccluderProxy tableProxy() {
    OccluderProxy p;
    p.method = OccluderProxy::Method::Decomposition;
    OccluderProxy::Box top{{0, 0.75, 0}, {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, {0.6, 0.025, 0.4}};
    p.boxes.push_back(top);
    p.spheres.push_back({{0, 0.3, 0}, 0.1});
    OccluderProxy::Hull tetra;
    const double k = 1 / std::sqrt(3.0);
    tetra.normals = {{k, k, k}, {-k, -k, k}, {-k, k, -k}, {k, -k, -k}};
    tetra.offsets = {0.2, 0.2, 0.2, 0.2};
    p.hulls.push_back(tetra);
    p.fitError = 0.0625;
    return p;
}

TEST(Proxy, EncodingRoundTripsEveryShapeExactly) {
    LightProxy sphere;
    sphere.shape = LightProxy::Shape::Sphere;
    sphere.centre = {0.1, 2.5, -1.0 / 3.0};
    sphere.radius = 0.4;
    sphere.fitError = 1e-3;
    LightProxy none;
    none.reason = "not planar, not a sphere, not convex";
    for (const LightProxy& p : {quadLight(), sphere, none}) {
        const std::string text = encodeLightProxy(p);
        const LightProxy back = decodeLightProxy(text, "test");
        EXPECT_EQ(encodeLightProxy(back), text); // equal values, equal bytes
        EXPECT_EQ(back.shape, p.shape);
        EXPECT_EQ(back.polygons.size(), p.polygons.size());
        EXPECT_EQ(back.centre, p.centre); // shortest round-trip numbers: exact
        EXPECT_EQ(back.reason, p.reason);
    }
    EXPECT_EQ(encodeLightProxy(quadLight()),
              R"({"fit_error":0.001953125,"polygons":[[[-0.5,0.0,-0.25],[-0.5,0.0,0.25],[0.5,0.0,0.25],[0.5,0.0,-0.25]]],)"
              R"("shape":"polygons","two_sided":false})");
    const OccluderProxy table = tableProxy();
    const OccluderProxy back = decodeOccluderProxy(encodeOccluderProxy(table), "test");
    EXPECT_EQ(encodeOccluderProxy(back), encodeOccluderProxy(table));
    ASSERT_EQ(back.hulls.size(), 1u);
    EXPECT_EQ(back.hulls[0].normals[1], table.hulls[0].normals[1]);
    EXPECT_EQ(describe(table), "decomposition (1 box, 1 sphere, 1 hull), fit error 0.0625");
    EXPECT_EQ(describe(quadLight()), "polygons (1 polygon, 4 vertices, one-sided), fit error 0.00195");
}

TEST(Proxy, BadValuesAreRefusedNamingWhatIsWrong) {
    const std::string c = "x.srf.vdb: metadata haze:light_proxy";
    EXPECT_EQ(errorOf([&] { decodeLightProxy("[1,2]", c); }), c + ": expected a JSON object");
    EXPECT_EQ(errorOf([&] { decodeLightProxy(R"({"shape":"cone"})", c); }),
              c + ": unknown shape \"cone\" (expected polygons, sphere or none)");
    EXPECT_EQ(errorOf([&] { decodeLightProxy(R"({"shape":"none","reason":"x","colour":1})", c); }),
              c + ": unknown member \"colour\"");
    EXPECT_EQ(errorOf([&] { decodeLightProxy(R"({"shape":"sphere","centre":[0,0,0],"radius":-1,"fit_error":0})", c); }),
              c + ": sphere radius -1 is not > 0");
    // A concave (bow-tie) quadrilateral is no convex polygon.
    LightProxy bowTie = quadLight();
    std::swap(bowTie.polygons[0][1], bowTie.polygons[0][2]);
    EXPECT_NE(errorOf([&] { decodeLightProxy(encodeLightProxy(bowTie), c); }).find(c + ": polygon 0: "),
              std::string::npos);
    LightProxy many = quadLight();
    for (int i = 0; i < kMaxLightProxyPolygons; ++i) many.polygons.push_back(many.polygons[0]);
    EXPECT_EQ(errorOf([&] { decodeLightProxy(encodeLightProxy(many), c); }), c + ": 9 polygons (expected 1..8)");
    OccluderProxy skew = tableProxy();
    skew.boxes[0].axes[1] = {0.1, 1, 0};
    const std::string o = "x.oof.vdb: metadata haze:occluder_proxy";
    EXPECT_EQ(errorOf([&] { decodeOccluderProxy(encodeOccluderProxy(skew), o); }),
              o + ": box 0: axes are not orthonormal");
    OccluderProxy oneBox;
    oneBox.method = OccluderProxy::Method::Box;
    oneBox.boxes = tableProxy().boxes;
    oneBox.spheres = tableProxy().spheres;
    EXPECT_EQ(errorOf([&] { decodeOccluderProxy(encodeOccluderProxy(oneBox), o); }),
              o + ": method \"box\" must have exactly one such piece");
}

// SPEC §8: a field with a proxy is x.1, without one x.0 (bytes of earlier builds).
TEST(Proxy, WriterWritesMinorOneExactlyWithAProxy) {
    const fs::path dir = test::freshDir("proxy", "versions");
    Field srf = makeField(FieldKind::SourceRadiance, 2, 3, 2, 4, wiggle);
    Field oof = makeField(FieldKind::ObjectOcclusion, 2, 3, 2, 4, wiggle);
    auto version = [&](const Field& f, const char* name, bool scalar) {
        const std::string path = (dir / name).string();
        FieldWriteOptions options;
        options.scalarSrf = scalar;
        writeField(f, path, options);
        const FieldFileInfo info = readFieldInfo(path);
        return std::to_string(info.versionMajor) + "." + std::to_string(info.versionMinor);
    };
    EXPECT_EQ(version(srf, "plain.srf.vdb", true), "1.0");
    EXPECT_EQ(version(oof, "plain.oof.vdb", true), "1.0");
    srf.metadata.lightProxy = quadLight();
    oof.metadata.occluderProxy = tableProxy();
    EXPECT_EQ(version(srf, "proxy.srf.vdb", true), "1.1");
    EXPECT_EQ(version(oof, "proxy.oof.vdb", true), "1.1");
    const Field back = readField((dir / "proxy.oof.vdb").string());
    ASSERT_TRUE(back.metadata.occluderProxy);
    EXPECT_EQ(encodeOccluderProxy(*back.metadata.occluderProxy), encodeOccluderProxy(tableProxy()));
    // A one-colour light stored as colour × scalar: 2.1 with a proxy, 2.0 without.
    Field mono = makeField(FieldKind::SourceRadiance, 2, 3, 2, 4, [](int i, int j, int k, int, int n) {
        return wiggle(i, j, k, 1, n);
    });
    mono.metadata.srfColour = std::array<float, 3>{1.f, 1.f, 1.f};
    EXPECT_EQ(version(mono, "mono.srf.vdb", true), "2.0");
    mono.metadata.lightProxy = quadLight();
    EXPECT_EQ(version(mono, "mono-proxy.srf.vdb", true), "2.1");
    // A proxy of the wrong kind is a validation issue, and the writer refuses it.
    Field wrong = makeField(FieldKind::ObjectOcclusion, 2, 3, 2, 4, wiggle);
    wrong.metadata.lightProxy = quadLight();
    const std::vector<ValidationIssue> issues = validate(wrong);
    ASSERT_EQ(issues.size(), 1u);
    EXPECT_EQ(issues[0].where, "metadata haze:light_proxy");
    EXPECT_EQ(issues[0].message, "applies to SRFs only");
    EXPECT_NE(errorOf([&] { writeField(wrong, (dir / "wrong.oof.vdb").string()); }), "");
    EXPECT_FALSE(fs::exists(dir / "wrong.oof.vdb"));
}

} // namespace
} // namespace haze
