// The bake parameters declared once (haze/bake/parameters.h): haze-bake's
// flags, the job manifest, checkParameters() and the JSON Schema must all
// accept exactly the ranges of the table, which come from format's limits.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <set>
#include <string>

#include <nlohmann/json.hpp>

#include "haze/bake/job_manifest.h"
#include "haze/bake/parameters.h"
#include "haze/format/error.h"
#include "haze/format/field.h"
#include "haze/format/sh.h"
#include "test_util.h"

namespace haze::bake {
namespace {

using Type = BakeParameterSpec::Type;

std::string exact(double v) { return test::formatExact(v); }

/// Values just outside [lo, hi]: the next integer, or 1e-9 relative (at
/// least 1e-9 absolute) beyond, printed exactly.
double below(const BakeParameterSpec& s) {
    return s.type == Type::Integer ? s.lo - 1 : s.lo - std::max(std::abs(s.lo), 1.0) * 1e-9;
}
double above(const BakeParameterSpec& s) {
    return s.type == Type::Integer ? s.hi + 1 : s.hi + std::max(std::abs(s.hi), 1.0) * 1e-9;
}

TEST(BakeParameters, LayoutLimitsComeFromTheFormat) {
    EXPECT_EQ(findBakeParameter("n_shells")->lo, kMinShells);
    EXPECT_EQ(findBakeParameter("n_shells")->hi, kMaxShells);
    EXPECT_EQ(findBakeParameter("n_theta")->hi, kMaxTheta);
    EXPECT_EQ(findBakeParameter("n_phi")->hi, kMaxPhi);
    EXPECT_EQ(findBakeParameter("sh_order")->lo, sh::kMinOrder);
    EXPECT_EQ(findBakeParameter("sh_order")->hi, sh::kMaxOrder);
}

// Every flag of the table against haze-bake: the range's ends parse (the run
// then fails on the missing scene, exit 1), one step beyond is a usage error
// (exit 2) naming the flag.
TEST(BakeParameters, EveryCliLimitEqualsTheTable) {
    const std::filesystem::path dir = test::freshDir("parameters", "cli");
    const std::string head = test::shellQuote(HAZE_BAKE_EXE) + " /nonexistent/scene.gltf -o " +
                             test::shellQuote((dir / "out").string()) + " -q ";
    int checked = 0;
    for (const BakeParameterSpec& spec : bakeParameterSpecs()) {
        if (!spec.flag || spec.type == Type::Boolean || spec.type == Type::Choice) continue;
        std::vector<double> inside = {spec.lo, spec.hi}, outside = {below(spec), above(spec)};
        if (spec.minNonZero > 0) {
            inside.push_back(spec.minNonZero);
            outside.push_back(spec.minNonZero - 1);
        }
        for (double v : inside) {
            const test::CommandResult r = test::runCommand(head + spec.flag + "=" + exact(v), dir);
            EXPECT_EQ(r.exitCode, 1) << spec.flag << " " << exact(v) << " must be accepted: " << r.err;
        }
        for (double v : outside) {
            const test::CommandResult r = test::runCommand(head + spec.flag + "=" + exact(v), dir);
            EXPECT_EQ(r.exitCode, 2) << spec.flag << " " << exact(v) << " must be refused: " << r.err;
            EXPECT_NE(r.err.find(std::string(spec.flag) + ": must be " + spec.rangeText()), std::string::npos)
                << r.err;
        }
        ++checked;
    }
    EXPECT_EQ(checked, 12); // every numeric parameter has a flag
}

// A choice's flag takes exactly the table's names (exit 2 naming the flag
// otherwise), and the manifest the same names, in one wording.
TEST(BakeParameters, ChoicesEqualTheTable) {
    const std::filesystem::path dir = test::freshDir("parameters", "choices");
    const std::string head = test::shellQuote(HAZE_BAKE_EXE) + " /nonexistent/scene.gltf -o " +
                             test::shellQuote((dir / "out").string()) + " -q ";
    int checked = 0;
    for (const BakeParameterSpec& spec : bakeParameterSpecs()) {
        if (spec.type != Type::Choice) continue;
        ASSERT_NE(spec.flag, nullptr) << spec.key;
        ASSERT_FALSE(spec.choices.empty()) << spec.key;
        for (std::size_t i = 0; i < spec.choices.size(); ++i) {
            const std::string& name = spec.choices[i];
            const test::CommandResult r = test::runCommand(head + spec.flag + " " + name, dir);
            EXPECT_EQ(r.exitCode, 1) << spec.flag << " " << name << " must be accepted: " << r.err;
            BakeParameters p;
            ASSERT_TRUE(spec.assignChoice(p, name)) << name;
            EXPECT_EQ(spec.getChoice(p), int(i)) << name;
            const std::string text = R"({"schema_version": 1, "jobs": [{"scene": "a.gltf", ")" + std::string(spec.key) +
                                     "\": \"" + name + "\"}]}";
            EXPECT_NO_THROW(parseJobManifest(text, "jobs.json")) << spec.key << " = " << name;
        }
        const test::CommandResult bad = test::runCommand(head + spec.flag + " no-such-choice", dir);
        EXPECT_EQ(bad.exitCode, 2) << bad.err;
        EXPECT_NE(bad.err.find(spec.flag), std::string::npos) << bad.err;
        for (const char* value : {"\"no-such-choice\"", "1"}) {
            const std::string text = R"({"schema_version": 1, "jobs": [{"scene": "a.gltf", ")" + std::string(spec.key) +
                                     "\": " + value + "}]}";
            try {
                parseJobManifest(text, "jobs.json");
                ADD_FAILURE() << spec.key << " = " << value << " was accepted";
            } catch (const Error& e) {
                EXPECT_EQ(std::string(e.what()), std::string("jobs.json: jobs[0].") + spec.key + ": must be " +
                                                     spec.choicesText() + " (got " + value + ")");
            }
        }
        ++checked;
    }
    EXPECT_EQ(checked, 1); // estimator
    EXPECT_EQ(findBakeParameter("estimator")->defaultChoice(), "auto");
}

// The rules between parameters: one wording, naming manifest keys in the
// manifest and flags on the command line (a usage error there).
TEST(BakeParameters, ConflictsNameBothParameters) {
    const std::filesystem::path dir = test::freshDir("parameters", "conflicts");
    const std::string head = test::shellQuote(HAZE_BAKE_EXE) + " /nonexistent/scene.gltf -o " +
                             test::shellQuote((dir / "out").string()) + " -q ";
    const test::CommandResult rays = test::runCommand(head + "--estimator quadrature --rays 256", dir);
    EXPECT_EQ(rays.exitCode, 2) << rays.err;
    EXPECT_NE(rays.err.find("--rays: must be 0 with --estimator quadrature (its settings follow --noise-target; got 256)"),
              std::string::npos)
        << rays.err;
    EXPECT_EQ(test::runCommand(head + "--estimator monte-carlo --rays 256", dir).exitCode, 1);
    const test::CommandResult radii = test::runCommand(head + "--r-min 2 --r-max 1", dir);
    EXPECT_EQ(radii.exitCode, 2) << radii.err;
    EXPECT_NE(radii.err.find("--r-min: must be smaller than --r-max (got 2 and 1)"), std::string::npos) << radii.err;
    try {
        parseJobManifest(R"({"schema_version": 1, "jobs": [{"scene": "a.gltf", "estimator": "quadrature",
                             "rays_per_sample": 64}]})",
                         "jobs.json");
        ADD_FAILURE() << "quadrature with 64 rays was accepted";
    } catch (const Error& e) {
        EXPECT_EQ(std::string(e.what()), "jobs.json: jobs[0].rays_per_sample: must be 0 with estimator quadrature (its "
                                         "settings follow noise_target; got 64)");
    }
}

// The manifest refuses the same values, naming the JSON path.
TEST(BakeParameters, ManifestLimitsEqualTheTable) {
    for (const BakeParameterSpec& spec : bakeParameterSpecs()) {
        if (spec.type == Type::Boolean || spec.type == Type::Choice) continue;
        for (double v : {below(spec), above(spec)}) {
            const std::string text = R"({"schema_version": 1, "jobs": [{"scene": "a.gltf", ")" + std::string(spec.key) +
                                     "\": " + exact(v) + "}]}";
            try {
                parseJobManifest(text, "jobs.json");
                ADD_FAILURE() << spec.key << " = " << exact(v) << " was accepted";
            } catch (const Error& e) {
                EXPECT_EQ(std::string(e.what()).rfind(std::string("jobs.json: jobs[0].") + spec.key + ": must be ", 0), 0u)
                    << e.what();
            }
        }
        for (double v : {spec.lo, spec.hi}) {
            const std::string text = R"({"schema_version": 1, "jobs": [{"scene": "a.gltf", ")" + std::string(spec.key) +
                                     "\": " + exact(v) + "}]}";
            EXPECT_NO_THROW(parseJobManifest(text, "jobs.json")) << spec.key << " = " << exact(v);
        }
    }
}

// schemas/bake-jobs.schema.json states the table: the same keys, types,
// ranges and defaults, for the defaults object and for every job.
TEST(BakeParameters, SchemaAgreesWithTheTable) {
    const nlohmann::json schema =
        nlohmann::json::parse(test::slurp(std::string(HAZE_SOURCE_DIR) + "/schemas/bake-jobs.schema.json"));
    const nlohmann::json& properties = schema["definitions"]["parameterProperties"];
    std::set<std::string> keys;
    for (const BakeParameterSpec& spec : bakeParameterSpecs()) {
        keys.insert(spec.key);
        ASSERT_TRUE(properties.contains(spec.key)) << spec.key;
        const nlohmann::json& p = properties[spec.key];
        for (const char* object : {"parameters", "job"})
            EXPECT_EQ(schema["definitions"][object]["properties"][spec.key]["$ref"],
                      "#/definitions/parameterProperties/" + std::string(spec.key))
                << object << "." << spec.key;
        if (spec.type == Type::Choice) {
            EXPECT_EQ(p["enum"], nlohmann::json(spec.choices)) << spec.key;
            EXPECT_EQ(p["default"], spec.defaultChoice()) << spec.key;
            EXPECT_FALSE(p.contains("type")) << spec.key;
            continue;
        }
        const nlohmann::json type = spec.type == Type::Integer          ? nlohmann::json("integer")
                                    : spec.type == Type::Number         ? nlohmann::json("number")
                                    : spec.type == Type::Boolean        ? nlohmann::json("boolean")
                                                                        : nlohmann::json({"number", "null"});
        EXPECT_EQ(p["type"], type) << spec.key;
        if (spec.type != Type::Boolean) {
            EXPECT_EQ(p["minimum"].get<double>(), spec.lo) << spec.key;
            EXPECT_EQ(p["maximum"].get<double>(), spec.hi) << spec.key;
        }
        if (spec.minNonZero > 0) {
            EXPECT_EQ(p["anyOf"], nlohmann::json::parse(R"([{"const": 0}, {"minimum": )" + exact(spec.minNonZero) + "}]"))
                << spec.key;
        } else {
            EXPECT_FALSE(p.contains("anyOf")) << spec.key;
        }
        const std::optional<double> fallback = spec.defaultValue();
        if (spec.type == Type::OptionalNumber) {
            EXPECT_FALSE(p.contains("default")) << spec.key << ": an unset optional has no default";
        } else {
            ASSERT_TRUE(p.contains("default")) << spec.key;
            EXPECT_EQ(spec.type == Type::Boolean ? double(p["default"].get<bool>()) : p["default"].get<double>(), *fallback)
                << spec.key;
        }
    }
    std::set<std::string> inSchema, inParameters, inJob;
    for (const auto& [key, value] : properties.items()) inSchema.insert(key);
    for (const auto& [key, value] : schema["definitions"]["parameters"]["properties"].items()) inParameters.insert(key);
    for (const auto& [key, value] : schema["definitions"]["job"]["properties"].items()) inJob.insert(key);
    EXPECT_EQ(inSchema, keys);
    EXPECT_EQ(inParameters, keys);
    for (const char* own : {"scene", "name", "only"}) inJob.erase(own);
    EXPECT_EQ(inJob, keys);
}

} // namespace
} // namespace haze::bake
