// Batch baking (issue 6): job manifests, cache skips, shards, --jobs,
// resuming after SIGKILL.
#include <gtest/gtest.h>

#include "test_util.h"

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "bake_fixtures.h"
#include "haze/bake/bake.h"
#include "haze/bake/job_manifest.h"
#include "haze/format/error.h"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

std::string readText(const fs::path& path) { return haze::test::slurp(path); }

struct BakeRun {
    int exitCode = -1;
    std::string out, err;
    std::vector<Json> events() const {
        std::vector<Json> list;
        std::istringstream lines(out);
        std::string line;
        while (std::getline(lines, line))
            if (!line.empty()) list.push_back(Json::parse(line));
        return list;
    }
    int count(const std::string& event) const {
        int n = 0;
        for (const Json& e : events()) n += e["event"] == event;
        return n;
    }
};

BakeRun runBake(const std::string& arguments) {
    // CTest runs test cases as parallel processes: one capture file each.
    const std::string stem = fs::temp_directory_path().string() + "/haze-batch-" + std::to_string(::getpid());
    const std::string command = std::string(HAZE_BAKE_EXE) + " " + arguments + " >" + stem + ".out 2>" + stem + ".err";
    const int status = std::system(command.c_str());
    BakeRun r;
    r.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = readText(stem + ".out");
    r.err = readText(stem + ".err");
    return r;
}

/// A private copy of examples/batch and examples/table, so tests can edit scenes.
fs::path copyExamples(const std::string& name) {
    const fs::path root = haze::test::freshDirectory("batch-" + name);
    for (const char* folder : {"batch", "table"})
        fs::copy(fs::path(HAZE_SOURCE_DIR) / "examples" / folder, root / folder, fs::copy_options::recursive);
    return root;
}

/// Every .vdb under `folder`, relative path → bytes.
std::map<std::string, std::string> assets(const fs::path& folder) {
    std::map<std::string, std::string> files;
    for (const auto& entry : fs::recursive_directory_iterator(folder))
        if (entry.path().extension() == ".vdb") files[fs::relative(entry.path(), folder).string()] = readText(entry.path());
    return files;
}

std::vector<std::string> temporaries(const fs::path& folder) {
    std::vector<std::string> found;
    for (const auto& entry : fs::recursive_directory_iterator(folder))
        if (entry.path().filename().string().find(".tmp-") != std::string::npos) found.push_back(entry.path().string());
    return found;
}

void expectSameAssets(const std::map<std::string, std::string>& a, const std::map<std::string, std::string>& b) {
    ASSERT_EQ(a.size(), b.size());
    for (const auto& [name, bytes] : a) {
        ASSERT_TRUE(b.count(name)) << name << " missing";
        EXPECT_TRUE(bytes == b.at(name)) << name << " differs";
    }
}

TEST(JobManifest, ParsesDefaultsOverridesAndRelativePaths) {
    const auto jobs = haze::bake::parseJobManifest(
        R"({"schema_version": 1, "defaults": {"n_shells": 8, "sigma_t": 0.2},
            "jobs": [{"scene": "a/lamp.gltf"}, {"scene": "/abs/b.obj", "name": "bee", "sh_order": 6, "only": ["X"]}]})",
        "/work/jobs/jobs.json", "/out");
    ASSERT_EQ(jobs.size(), 2u);
    EXPECT_EQ(jobs[0].name, "lamp");
    EXPECT_EQ(jobs[0].scenePath, "/work/jobs/a/lamp.gltf");
    EXPECT_EQ(jobs[0].outputDirectory, "/out/lamp");
    EXPECT_EQ(jobs[0].parameters.nShells, 8);
    EXPECT_EQ(jobs[0].parameters.shOrder, 4);
    EXPECT_EQ(*jobs[0].parameters.sigmaT, 0.2);
    EXPECT_EQ(jobs[1].name, "bee");
    EXPECT_EQ(jobs[1].scenePath, "/abs/b.obj");
    EXPECT_EQ(jobs[1].parameters.shOrder, 6);
    EXPECT_EQ(jobs[1].parameters.nShells, 8);
    EXPECT_EQ(jobs[1].parameters.only, std::vector<std::string>{"X"});
}

TEST(JobManifest, ErrorsNameTheJsonPath) {
    auto expectError = [](const std::string& text, const std::string& message) {
        try {
            haze::bake::parseJobManifest(text, "jobs.json");
            ADD_FAILURE() << "no error, expected: " << message;
        } catch (const haze::Error& e) {
            EXPECT_EQ(std::string(e.what()), message);
        }
    };
    const std::string head = R"({"schema_version": 1, "jobs": [{"scene": "a.gltf"}, {"scene": "b.gltf", )";
    expectError(head + R"("sh_order": 9}]})", "jobs.json: jobs[1].sh_order: must be 1..8 (got 9)");
    expectError(head + R"("sh_order": 4.5}]})", "jobs.json: jobs[1].sh_order: must be an integer");
    expectError(head + R"("shells": 4}]})",
                "jobs.json: jobs[1].shells: unknown key (known: sigma_t, n_shells, n_theta, n_phi, sh_order, "
                "rays_per_sample, r_min, r_max, srf_cutoff, noise_target, estimator, seed, repair, half, storage_tolerance, "
                "scalar_srf, proxies, name, only, scene)");
    expectError(head + R"("name": "a"}]})",
                "jobs.json: jobs[1].name: duplicate job name \"a\" (also jobs[0]); set \"name\" to tell them apart");
    expectError(head + R"("repair": 1}]})", "jobs.json: jobs[1].repair: must be true or false");
    expectError(head + R"("estimator": "fast"}]})",
                "jobs.json: jobs[1].estimator: must be \"auto\", \"quadrature\" or \"monte-carlo\" (got \"fast\")");
    expectError(head + R"("estimator": "quadrature", "rays_per_sample": 64}]})",
                "jobs.json: jobs[1].rays_per_sample: must be 0 with estimator quadrature (its settings follow "
                "noise_target; got 64)");
    expectError(head + R"("r_min": 2, "r_max": 1}]})",
                "jobs.json: jobs[1].r_min: must be smaller than r_max (got 2 and 1)");
    expectError(R"({"schema_version": 1, "jobs": [{"name": "x"}]})",
                "jobs.json: jobs[0].scene: missing (a scene path, relative to the manifest)");
    expectError(R"({"schema_version": 2, "jobs": []})", "jobs.json: schema_version: must be 1 (got 2)");
    expectError(R"({"schema_version": 1, "defaults": {"n_phi": 0}, "jobs": [{"scene": "a"}]})",
                "jobs.json: defaults.n_phi: must be 1..2048 (got 0)");
    expectError(R"({"schema_version": 1, "jobs": [], "extra": 1})",
                "jobs.json: extra: unknown key (known: schema_version, defaults, jobs)");
    // Found by the bake_manifest fuzzer: a number beyond double's range.
    for (const char* text : {"1e3307", R"({"schema_version": 1e3307})"}) {
        try {
            haze::bake::parseJobManifest(text, "jobs.json");
            ADD_FAILURE() << "accepted " << text;
        } catch (const haze::Error& e) {
            EXPECT_EQ(std::string(e.what()).rfind("jobs.json: not valid JSON (", 0), 0u) << e.what();
        }
    }
    try {
        haze::bake::parseJobManifest("{not json", "jobs.json");
        ADD_FAILURE() << "broken JSON accepted";
    } catch (const haze::Error& e) {
        EXPECT_EQ(std::string(e.what()).rfind("jobs.json: not valid JSON (", 0), 0u) << e.what();
    }
}

TEST(Shards, EveryItemExactlyOnceAndBalanced) {
    std::vector<double> costs;
    for (int i = 0; i < 37; ++i) costs.push_back(1 + (i * 7919 % 13)); // mixed sizes, deterministic
    for (int n : {1, 2, 3, 5, 8, 40}) {
        const std::vector<int> shard = haze::bake::assignShards(costs, n);
        ASSERT_EQ(shard.size(), costs.size());
        std::vector<double> load(n, 0.0);
        for (std::size_t i = 0; i < costs.size(); ++i) {
            ASSERT_GE(shard[i], 0);
            ASSERT_LT(shard[i], n);
            load[shard[i]] += costs[i];
        }
        // Longest-processing-time-first: no shard exceeds another by more than the largest item.
        const double spread = *std::max_element(load.begin(), load.end()) - *std::min_element(load.begin(), load.end());
        EXPECT_LE(spread, *std::max_element(costs.begin(), costs.end())) << n << " shards";
        EXPECT_EQ(shard, haze::bake::assignShards(costs, n)) << "not deterministic";
    }
}

TEST(Batch, BakesSkipsAndRebakesOnlyWhatChanged) {
    const fs::path root = copyExamples("incremental");
    const std::string manifest = (root / "batch" / "jobs.json").string();
    const fs::path out = root / "out";

    const BakeRun first = runBake("--manifest " + manifest + " -o " + out.string() + " --json -q");
    ASSERT_EQ(first.exitCode, 0) << first.err;
    const int assetCount = first.count("asset_written");
    EXPECT_GE(assetCount, 10);
    EXPECT_EQ(first.count("job_started"), 6);
    EXPECT_EQ(first.count("asset_skipped"), 0);
    const auto baked = assets(out);
    EXPECT_EQ(int(baked.size()), assetCount);
    std::map<std::string, fs::file_time_type> times;
    for (const auto& [name, bytes] : baked) times[name] = fs::last_write_time(out / name);

    const Json written = Json::parse(readText(out / "manifest.json"));
    const std::string validate = "/usr/bin/python3 -c \"import json,sys,jsonschema; "
                                 "jsonschema.validate(json.load(open(sys.argv[1])), json.load(open(sys.argv[2])))\" ";
    EXPECT_EQ(std::system((validate + (out / "manifest.json").string() + " " + HAZE_SOURCE_DIR +
                           "/schemas/bake-manifest.schema.json").c_str()), 0);
    EXPECT_EQ(std::system((validate + manifest + " " + HAZE_SOURCE_DIR + "/schemas/bake-jobs.schema.json").c_str()), 0);
    EXPECT_EQ(written["jobs"].size(), 6u);

    // Unchanged inputs: everything is skipped and no file is touched.
    const BakeRun second = runBake("--manifest " + manifest + " -o " + out.string() + " --json -q");
    ASSERT_EQ(second.exitCode, 0) << second.err;
    EXPECT_EQ(second.count("asset_skipped"), assetCount);
    EXPECT_EQ(second.count("asset_written"), 0);
    for (const auto& [name, bytes] : assets(out)) {
        EXPECT_TRUE(bytes == baked.at(name)) << name;
        EXPECT_EQ(fs::last_write_time(out / name), times.at(name)) << name << " was rewritten";
    }

    // A changed parameter rebakes only the job it touches.
    Json jobs = Json::parse(readText(manifest));
    jobs["jobs"][2]["sh_order"] = 3; // lamp
    std::ofstream(manifest) << jobs.dump(2);
    const BakeRun third = runBake("--manifest " + manifest + " -o " + out.string() + " --json -q");
    ASSERT_EQ(third.exitCode, 0) << third.err;
    for (const Json& e : third.events()) {
        if (e["event"] == "asset_written") {
            EXPECT_EQ(e["job"], "lamp") << e.dump();
        }
        if (e["event"] == "asset_skipped") {
            EXPECT_NE(e["job"], "lamp") << e.dump();
        }
    }
    EXPECT_EQ(third.count("asset_written"), 3); // Lamp SRF + OOF, Crate OOF

    // A changed mesh rebakes only that object's assets.
    const fs::path crate = root / "batch" / "scenes" / "crate.obj";
    std::string obj = readText(crate);
    obj.replace(obj.find("v -0.5 0 -0.5"), 13, "v -0.6 0 -0.5");
    std::ofstream(crate) << obj;
    const BakeRun fourth = runBake("--manifest " + manifest + " -o " + out.string() + " --json -q");
    ASSERT_EQ(fourth.exitCode, 0) << fourth.err;
    EXPECT_EQ(fourth.count("asset_written"), 1);
    for (const Json& e : fourth.events()) {
        if (e["event"] == "asset_written") {
            EXPECT_EQ(e["job"], "crate") << e.dump();
        }
    }

    // --force rebakes everything, to the same bytes.
    const BakeRun forced = runBake("--manifest " + manifest + " -o " + out.string() + " --json -q --force");
    ASSERT_EQ(forced.exitCode, 0) << forced.err;
    EXPECT_EQ(forced.count("asset_written"), assetCount);
    EXPECT_TRUE(temporaries(out).empty());
}

TEST(Batch, ShardsTogetherEqualOneRunAndJobsDoNotChangeBytes) {
    const fs::path root = copyExamples("shards");
    const std::string manifest = (root / "batch" / "jobs.json").string();
    const BakeRun whole = runBake("--manifest " + manifest + " -o " + (root / "whole").string() + " -q --jobs 1");
    ASSERT_EQ(whole.exitCode, 0) << whole.err;
    const auto reference = assets(root / "whole");

    const BakeRun parallel = runBake("--manifest " + manifest + " -o " + (root / "jobs2").string() + " -q --jobs 2");
    ASSERT_EQ(parallel.exitCode, 0) << parallel.err;
    expectSameAssets(reference, assets(root / "jobs2"));

    // The documented xargs -P example, three shards at once.
    const std::string command = "bash " + (root / "batch" / "xargs.sh").string() + " " + HAZE_BAKE_EXE + " " +
                                (root / "sharded").string() + " 3";
    ASSERT_EQ(std::system(command.c_str()), 0);
    expectSameAssets(reference, assets(root / "sharded"));
    std::set<std::string> covered;
    int listed = 0;
    for (int i = 0; i < 3; ++i) {
        const Json m = Json::parse(readText(root / "sharded" / ("manifest.shard-" + std::to_string(i) + "-of-3.json")));
        EXPECT_EQ(m["shard"]["index"], i);
        for (const Json& job : m["jobs"])
            for (const Json& a : job["assets"]) {
                covered.insert(job["name"].get<std::string>() + "/" + a["path"].get<std::string>());
                ++listed;
            }
    }
    EXPECT_EQ(listed, int(reference.size())) << "an asset was baked by two shards";
    EXPECT_EQ(covered.size(), reference.size());
}

TEST(Batch, KilledBakeResumesToTheSameFiles) {
    const fs::path root = copyExamples("kill");
    Json jobs = Json::parse(readText(root / "batch" / "jobs.json"));
    jobs["defaults"]["rays_per_sample"] = 4096; // a few seconds of work to interrupt
    jobs["jobs"] = {jobs["jobs"][0], jobs["jobs"][2]}; // table and lamp
    const std::string manifest = (root / "batch" / "slow.json").string();
    std::ofstream(manifest) << jobs.dump(2);

    const BakeRun uninterrupted = runBake("--manifest " + manifest + " -o " + (root / "whole").string() + " -q");
    ASSERT_EQ(uninterrupted.exitCode, 0) << uninterrupted.err;
    const auto reference = assets(root / "whole");
    ASSERT_EQ(reference.size(), 7u);

    const fs::path out = root / "killed";
    const std::string outText = out.string();
    std::vector<std::string> argv = {HAZE_BAKE_EXE, "--manifest", manifest, "-o", outText, "-q"};
    std::vector<char*> args;
    for (std::string& a : argv) args.push_back(a.data());
    args.push_back(nullptr);
    pid_t pid = 0;
    ASSERT_EQ(posix_spawn(&pid, HAZE_BAKE_EXE, nullptr, nullptr, args.data(), environ), 0);
    // Kill it once the first asset is complete and the next is under way.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    bool sawAsset = false;
    while (std::chrono::steady_clock::now() < deadline && !sawAsset) {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        if (fs::exists(out)) sawAsset = !assets(out).empty();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    ASSERT_EQ(::kill(pid, SIGKILL), 0);
    int status = 0;
    ::waitpid(pid, &status, 0);
    ASSERT_TRUE(sawAsset) << "the bake wrote nothing in 60 s";
    ASSERT_TRUE(WIFSIGNALED(status)) << "the bake finished before it could be killed";
    EXPECT_FALSE(fs::exists(out / "manifest.json")) << "the manifest must be written last";
    const auto partial = assets(out);
    EXPECT_LT(partial.size(), reference.size());
    for (const auto& [name, bytes] : partial) EXPECT_TRUE(bytes == reference.at(name)) << name << " is not complete";

    const BakeRun resumed = runBake("--manifest " + manifest + " -o " + outText + " -q --json");
    ASSERT_EQ(resumed.exitCode, 0) << resumed.err;
    EXPECT_EQ(resumed.count("asset_skipped"), int(partial.size()));
    expectSameAssets(reference, assets(out));
    EXPECT_TRUE(temporaries(out).empty()) << temporaries(out).front();
    EXPECT_TRUE(fs::exists(out / "manifest.json"));
}

TEST(Batch, AFailedJobDoesNotStopTheOthers) {
    const fs::path root = copyExamples("failing");
    Json jobs = Json::parse(readText(root / "batch" / "jobs.json"));
    jobs["jobs"] = {jobs["jobs"][4], {{"scene", "scenes/missing.gltf"}}, jobs["jobs"][5]};
    const std::string manifest = (root / "batch" / "failing.json").string();
    std::ofstream(manifest) << jobs.dump(2);
    const BakeRun r = runBake("--manifest " + manifest + " -o " + (root / "out").string() + " --json -q");
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_EQ(r.count("job_failed"), 1);
    EXPECT_EQ(r.count("asset_written"), 2); // crate and pillar
    EXPECT_NE(r.err.find("missing.gltf"), std::string::npos) << r.err;
    const Json m = Json::parse(readText(root / "out" / "manifest.json"));
    EXPECT_EQ(m["jobs"][1]["status"], "failed");
    EXPECT_EQ(m["jobs"][0]["status"], "ok");
}

} // namespace
