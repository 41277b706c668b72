// The render settings declared once (haze/view/render_options.h): `render`
// and `qa` take the same options with the table's ranges, the library
// (checkRenderSettings) bounds a RenderSettings the same way, a bad value is
// a usage error naming the flag, and --threads 0 follows the CPU affinity.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "haze/format/error.h"
#include "haze/view/render_options.h"
#include "viewer_test_util.h"

namespace haze::view {
namespace {

using Type = RenderOption::Type;

std::string exact(double v) { return test::formatExact(v); }

bool ranged(const RenderOption& o) { return o.type == Type::Integer || o.type == Type::Number || o.type == Type::Gibibytes; }

/// The values at and just beyond the ends of the range (an open end is
/// itself outside): the next integer, or 1e-9 relative (at least absolute).
void endValues(const RenderOption& o, std::vector<double>& inside, std::vector<double>& outside) {
    const double stepLo = o.type == Type::Integer ? 1 : std::max(std::abs(o.lo), 1.0) * 1e-9;
    const double stepHi = o.type == Type::Integer ? 1 : std::max(std::abs(o.hi), 1.0) * 1e-9;
    if (o.open) {
        inside = {o.lo + stepLo, o.hi - stepHi};
        outside = {o.lo, o.hi};
    } else {
        inside = {o.lo, o.hi};
        outside = {o.lo - stepLo, o.hi + stepHi};
    }
}

// Both subcommands, every ranged option: the ends parse (the run then fails
// on the missing scene, exit 1), beyond them exit 2 naming the flag.
TEST(RenderOptions, EveryCliLimitEqualsTheTableInRenderAndQa) {
    const std::filesystem::path dir = test::freshTestDir("render_options");
    const std::string exe = test::shellQuote(HAZE_VIEW_EXE);
    const std::string out = test::shellQuote((dir / "out").string());
    const std::string commands[] = {exe + " render /nonexistent/scene.gltf -o " + out + " -q ",
                                    exe + " qa /nonexistent/scene.gltf -f /nonexistent -o " + out + " -q "};
    for (const std::string& head : commands)
        for (const RenderOption& o : renderOptions()) {
            if (!ranged(o)) continue;
            const std::string flag = "--" + o.longName();
            std::vector<double> inside, outside;
            endValues(o, inside, outside);
            for (double v : inside) {
                const test::CommandResult r = test::runCommand(head + flag + "=" + exact(v), dir);
                EXPECT_EQ(r.exitCode, 1) << head << flag << "=" << exact(v) << " must be accepted: " << r.err;
            }
            for (double v : outside) {
                const test::CommandResult r = test::runCommand(head + flag + "=" + exact(v), dir);
                EXPECT_EQ(r.exitCode, 2) << head << flag << "=" << exact(v) << " must be refused: " << r.err;
                EXPECT_NE(r.err.find(flag + ": must be " + o.rangeText()), std::string::npos) << r.err;
            }
        }
}

TEST(RenderOptions, LibraryLimitsEqualTheTable) {
    for (const RenderOption& o : renderOptions()) {
        if (o.type != Type::Integer) continue;
        for (double v : {o.lo, o.hi}) {
            RenderSettings s;
            s.*(o.integer) = int(v);
            EXPECT_NO_THROW(checkRenderSettings(s)) << o.name << " = " << v;
        }
        for (double v : {o.lo - 1, o.hi + 1}) {
            RenderSettings s;
            s.*(o.integer) = int(v);
            try {
                checkRenderSettings(s);
                ADD_FAILURE() << o.name << " = " << v << " was accepted";
            } catch (const Error& e) {
                EXPECT_EQ(std::string(e.what()),
                          std::string("render: ") + o.name + " = " + std::to_string(int(v)) + " must be " + o.rangeText());
            }
        }
    }
}

// A bad value of a real render is a usage error naming the flag, not a
// failure blamed on the scene.
TEST(RenderOptions, BadFlagValuesExitTwoNamingTheFlag) {
    const std::filesystem::path dir = test::freshTestDir("render_bad_flags");
    const std::string head = test::shellQuote(HAZE_VIEW_EXE) + " render " +
                             test::shellQuote(std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf") +
                             " --method reference -o " + test::shellQuote((dir / "x.exr").string()) + " ";
    const std::pair<const char*, const char*> cases[] = {
        {"--g 1.5", "--g: must be (-1, 1) (got 1.5)"},
        {"--width abc", "--width: \"abc\" is not a number"},
        {"--lattice 64", "--lattice: \"64\" is not WxH"},
        {"--lattice 64x0", "--lattice: lattice must be 1..32768 (got 0)"},
        {"--spp 0", "--spp: must be 1..16777216 (got 0)"},
        {"--method rays", "--method"},
    };
    for (const auto& [arguments, message] : cases) {
        const test::CommandResult r = test::runCommand(head + arguments, dir);
        EXPECT_EQ(r.exitCode, 2) << arguments << ": " << r.err;
        EXPECT_NE(r.err.find(message), std::string::npos) << arguments << ": " << r.err;
        EXPECT_FALSE(std::filesystem::exists(dir / "x.exr"));
    }
}

// --threads 0 is the CPUs this process may use: under `taskset -c 0` one.
TEST(RenderOptions, ThreadsFollowTheCpuAffinity) {
    const std::filesystem::path dir = test::freshTestDir("render_affinity");
    const std::string render = test::shellQuote(HAZE_VIEW_EXE) + " render " +
                               test::shellQuote(std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf") +
                               " --method reference --spp 1 -W 8 -H 6 -v -o " +
                               test::shellQuote((dir / "x.exr").string());
    const test::CommandResult one = test::runCommand("taskset -c 0 " + render, dir);
    ASSERT_EQ(one.exitCode, 0) << one.err;
    EXPECT_NE(one.err.find("threads: 1,"), std::string::npos) << one.err;
    const test::CommandResult two = test::runCommand("taskset -c 0 " + render + " --threads 2", dir);
    ASSERT_EQ(two.exitCode, 0) << two.err;
    EXPECT_NE(two.err.find("threads: 2,"), std::string::npos) << two.err; // an explicit count is honoured
}

// HAZE_ISA forces a kernel level (isa.h), which -v names; an unknown level is
// refused with the variable's value, exit 1.
TEST(RenderOptions, HazeIsaForcesTheKernelLevel) {
    const std::filesystem::path dir = test::freshTestDir("render_isa");
    const std::string render = test::shellQuote(HAZE_VIEW_EXE) + " render " +
                               test::shellQuote(std::string(HAZE_SOURCE_DIR) + "/examples/table/scene.gltf") +
                               " --method reference --spp 1 -W 8 -H 6 -v -o " +
                               test::shellQuote((dir / "x.exr").string());
    const test::CommandResult baseline = test::runCommand("HAZE_ISA=baseline " + render, dir);
    ASSERT_EQ(baseline.exitCode, 0) << baseline.err;
    EXPECT_NE(baseline.err.find("kernels: baseline\n"), std::string::npos) << baseline.err;
    const test::CommandResult bogus = test::runCommand("HAZE_ISA=avx9 " + render, dir);
    EXPECT_EQ(bogus.exitCode, 1);
    EXPECT_NE(bogus.err.find("HAZE_ISA=avx9: unknown ISA level \"avx9\" (levels: baseline, x86-64-v3, x86-64-v4)"),
              std::string::npos)
        << bogus.err;
}

} // namespace
} // namespace haze::view
