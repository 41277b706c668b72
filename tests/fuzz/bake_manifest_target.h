#pragma once
/// \file bake_manifest_target.h
/// One fuzz input for the bake job manifest (`haze-bake --manifest JOBS.json`):
/// the bytes as the manifest's text, parsed with haze::bake::parseJobManifest().
/// Pure parsing: no file is read or written.

#include <filesystem>
#include <set>

#include "fuzz/fuzz_support.h"
#include "haze/bake/job_manifest.h"

namespace haze::fuzz {

/// Throws ContractViolation when parseJobManifest() breaks its contract (see
/// fuzz_support.h; the message must name the manifest) or accepts jobs the
/// bake cannot trust: parameters outside their ranges, an empty or path-like
/// job name, duplicate names, an output folder outside the output root.
inline void checkJobManifest(const std::string& text) {
    const std::string path = "fuzz/jobs.json";
    try {
        const std::vector<bake::BakeJob> jobs = bake::parseJobManifest(text, path, "out");
        require(!jobs.empty(), "parseJobManifest accepted a manifest without jobs");
        std::set<std::string> names;
        for (const bake::BakeJob& job : jobs) {
            require(!job.name.empty() && job.name != "." && job.name != ".." && job.name.find('/') == std::string::npos,
                    "job name \"" + job.name + "\" is not a safe folder name");
            require(names.insert(job.name).second, "duplicate job name \"" + job.name + "\" accepted");
            require(std::filesystem::path(job.outputDirectory).parent_path() == "out",
                    "job output folder " + job.outputDirectory + " is not directly under the output root");
            require(!job.scenePath.empty(), "job \"" + job.name + "\" has no scene");
            try {
                bake::checkParameters(job.parameters, job.where);
            } catch (const Error& e) {
                throw ContractViolation(std::string("parseJobManifest accepted parameters checkParameters refuses: ") + e.what());
            }
        }
    } catch (const Error& e) {
        requireNamesFile(e, path);
    }
}

inline int fuzzBakeManifest(const std::uint8_t* data, std::size_t size) {
    return runOrAbort([&] { checkJobManifest(std::string(reinterpret_cast<const char*>(data), size)); });
}

} // namespace haze::fuzz
