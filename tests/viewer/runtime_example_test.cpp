// examples/runtime/haze_runtime_example.cpp links haze::format alone: its
// in-scattered radiance for a lamp and an occluder equals the viewer's
// FieldSet (which matches the same assets to a scene and evaluates them with
// the same haze::FieldEvaluator), point for point.

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <vector>

#include "analytic_fields.h"
#include "haze/format/field_io.h"
#include "haze/view/render.h"
#include "viewer_test_util.h"

namespace haze::view {
namespace {

TEST(RuntimeExample, InScatteringEqualsTheViewers) {
    const std::filesystem::path dir = test::freshTestDir("runtime_example");
    constexpr double kSigmaT = 0.25, kSigmaS = 0.2, kG = 0.6;
    scene::Scene s = test::baseScene({5, 4, 3});
    s.objects.push_back(test::uvSphere("Lamp", 0.4, 24, 48, 1, test::translation({0, 2.5, 0})));
    s.objects.push_back(test::uvSphere("Ball", 0.4, 24, 48, 0, test::translation({0.1, 1.4, 0})));
    std::vector<NamedField> fields;
    test::LayoutSpec spec;
    spec.rMax = 8;
    fields.push_back({"Lamp.srf.vdb", test::makeSphereField(FieldKind::SourceRadiance, s, 0, 0.4, kSigmaT, 4, spec)});
    fields.push_back({"Lamp.oof.vdb", test::makeSphereField(FieldKind::ObjectOcclusion, s, 0, 0.4, 0, 4, spec)});
    fields.push_back({"Ball.oof.vdb", test::makeSphereField(FieldKind::ObjectOcclusion, s, 1, 0.4, 0, 4, spec)});
    std::string files;
    for (const NamedField& f : fields) {
        writeField(f.field, (dir / f.path).string());
        files += " " + test::shellQuote((dir / f.path).string());
    }
    FieldSet::Options options;
    options.sigmaT = kSigmaT;
    const FieldSet set = FieldSet::fromFields(s, fields, options);

    // Points in the ball's shadow, beside it, above the lamp and far away,
    // each with its own view direction.
    std::vector<Vec3> points, views;
    for (double x = -1.5; x <= 1.5; x += 0.75)
        for (double y = -0.5; y <= 4.0; y += 0.9)
            for (double z : {-0.6, 0.0, 0.45}) {
                points.emplace_back(x, y, z);
                views.push_back(normalize(Vec3(0.2 * x - 0.1, -0.3, -1)));
            }
    {
        std::ofstream in(dir / "points.txt");
        in.precision(17);
        for (std::size_t p = 0; p < points.size(); ++p)
            in << points[p].x << ' ' << points[p].y << ' ' << points[p].z << ' ' << views[p].x << ' ' << views[p].y
               << ' ' << views[p].z << '\n';
    }
    const test::CommandResult r = test::runCommand(std::string(HAZE_RUNTIME_EXAMPLE_EXE) + " --sigma-s 0.2 --g 0.6" +
                                                       files + " < " + test::shellQuote((dir / "points.txt").string()),
                                                   dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    EXPECT_NE(r.err.find("2 objects, 1 lights, L = 4"), std::string::npos) << r.err;
    std::istringstream out(r.out);
    int lit = 0;
    for (std::size_t p = 0; p < points.size(); ++p) {
        Vec3 runtime;
        ASSERT_TRUE(out >> runtime.x >> runtime.y >> runtime.z) << "line " << p << " missing:\n" << r.out;
        const Vec3 viewer = set.evaluator().inScattering(points[p], views[p], kSigmaS, kG);
        for (int c = 0; c < 3; ++c) EXPECT_EQ(runtime[c], viewer[c]) << "point " << p << " channel " << c;
        lit += viewer.x > 0;
    }
    EXPECT_GT(lit, int(points.size()) / 2) << "most points see the lamp";
    // A missing OOF is refused by name.
    const test::CommandResult bad = test::runCommand(
        std::string(HAZE_RUNTIME_EXAMPLE_EXE) + " " + test::shellQuote((dir / "Lamp.srf.vdb").string()) + " </dev/null", dir);
    EXPECT_EQ(bad.exitCode, 1);
    EXPECT_EQ(bad.err, "haze-runtime-example: object \"Lamp\": no OOF among the assets given\n");
}

} // namespace
} // namespace haze::view
