// haze-bench: the paper's configuration on the example scene and the scaling
// sweeps (bench/README.md). Prints one markdown table; writes table.md,
// results.json and SVG plots to the output folder.

#include <CLI/CLI.hpp>

#include <clocale>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <thread>

#include "bench_runs.h"
#include "bench_scenes.h"
#include "haze/format/error.h"
#include "haze/format/parallel.h"
#include "haze/format/version.h"

namespace {

std::string firstLineWith(const std::string& path, const std::string& key) {
    std::ifstream in(path);
    for (std::string line; std::getline(in, line);)
        if (line.rfind(key, 0) == 0) {
            const std::size_t colon = line.find(':');
            return colon == std::string::npos ? line : line.substr(colon + 2);
        }
    return "unknown";
}

std::string readAll(const std::string& path) {
    std::ifstream in(path);
    std::string s;
    std::getline(in, s);
    return s;
}

} // namespace

int main(int argc, char** argv) {
    std::setlocale(LC_ALL, "C");
    CLI::App app{"haze-bench: the paper's configuration (32 shells, 32 x 32 directions, L = 4, 32 sample planes) on "
                 "the example scene, and scaling sweeps. Prints a markdown table; writes table.md, results.json and "
                 "SVG plots to the output folder.\n\nExamples:\n  haze-bench -o out/bench\n  haze-bench --quick -o /tmp/b"};
    std::string scenePath = "examples/table/scene.gltf", outputDir = "out/bench";
    int threads = 0;
    bool quick = false, noScaling = false;
    app.add_option("scene", scenePath, "the example scene (default: examples/table/scene.gltf)");
    app.add_option("-o,--output", outputDir, "output folder (default: out/bench)");
    app.add_option("-j,--threads", threads, "threads, 0: the CPUs this process may use (default: 0)")->check(CLI::Range(0, 4096));
    app.add_flag("--quick", quick, "small sweeps and few frames: a smoke test, not the table");
    app.add_flag("--no-scaling", noScaling, "skip the scaling sweeps");
    bool bakeOnly = false;
    app.add_flag("--bake-only", bakeOnly, "only the paper configuration's bake (no render, no sweeps)");
    std::string frameOnlyDir;
    app.add_option("--frame-only", frameOnlyDir,
                   "only time fields frames with the assets already baked in DIR (no bake, no reference)");
    bool renderOnly = false;
    app.add_flag("--render-only", renderOnly,
                 "only the paper render (fields with light proxies and fields-sh, reference at equal error) with the "
                 "assets a previous run baked into OUTPUT/fields (no bake, no sweeps)");
    app.set_version_flag("-V,--version", haze::versionText("haze-bench"));
    CLI11_PARSE(app, argc, argv);
    threads = haze::resolveThreadCount(threads);

    try {
        std::filesystem::create_directories(outputDir);
        const haze::bench::RunConfig config{scenePath, outputDir, threads, quick};
        const double t0 = haze::bench::nowSeconds();
        std::vector<std::pair<std::string, haze::bench::Section>> sections;
        if (!frameOnlyDir.empty()) {
            sections.push_back({"frame", haze::bench::frameOnly(config, frameOnlyDir)});
        } else if (renderOnly) {
            if (!std::filesystem::is_directory(outputDir + "/fields"))
                throw haze::Error("haze-bench --render-only: " + outputDir +
                                  "/fields holds no assets; run haze-bench (or --bake-only) with -o " + outputDir +
                                  " first");
            std::cerr << "haze-bench: paper render...\n";
            sections.push_back({"paper_render", haze::bench::paperRender(config)});
        } else {
            std::cerr << "haze-bench: paper bake...\n";
            sections.push_back({"paper_bake", haze::bench::paperBake(config)});
            if (!bakeOnly) {
                std::cerr << "haze-bench: paper render...\n";
                sections.push_back({"paper_render", haze::bench::paperRender(config)});
            }
        }
        if (!noScaling && !bakeOnly && !renderOnly && frameOnlyDir.empty()) {
            std::cerr << "haze-bench: scaling sweeps...\n";
            sections.push_back({"scaling", haze::bench::scaling(config)});
        }
        const double total = haze::bench::nowSeconds() - t0;

        char date[64];
        const std::time_t now = std::time(nullptr);
        std::strftime(date, sizeof date, "%Y-%m-%d %H:%M UTC", std::gmtime(&now));
        const std::string cpu = firstLineWith("/proc/cpuinfo", "model name");
        const std::string load = readAll("/proc/loadavg");
        std::string md = "## haze-bench, " + std::string(date) + "\n\nMachine: " + cpu + ", " +
                         std::to_string(std::thread::hardware_concurrency()) + " logical CPUs, " +
                         std::to_string(threads) + " threads used; load average at the end: " + load +
                         "; run time " + haze::bench::formatNumber(total) + " s.\n\n";
        nlohmann::json j = {{"generator", std::string("haze-bench ") + haze::kHazeVersion},
                            {"schema_version", "1.0"},
                            {"date", date},
                            {"machine", {{"cpu", cpu}, {"logical_cpus", std::thread::hardware_concurrency()}, {"load_average", load}}},
                            {"threads", threads},
                            {"quick", quick},
                            {"run_seconds", total}};
        for (auto& [name, section] : sections) {
            for (const haze::bench::Table& t : section.tables) md += t.markdown() + "\n";
            for (const auto& [file, plot] : section.plots) {
                haze::bench::writeText(outputDir + "/" + file, plot.svg());
                md += "![" + plot.title + "](" + file + ")\n\n";
            }
            j[name] = section.json;
        }
        haze::bench::writeText(outputDir + "/table.md", md);
        haze::bench::writeText(outputDir + "/results.json", j.dump(2) + "\n");
        std::cout << md;
        return 0;
    } catch (const std::exception& e) {
        std::cerr << "haze-bench: " << e.what() << "\n";
        return 1;
    }
}
