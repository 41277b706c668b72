#include "haze/bake/job_manifest.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "haze/bake/parameters.h"
#include "haze/format/error.h"

namespace haze::bake {
namespace {

using Json = nlohmann::json;

[[noreturn]] void fail(const std::string& where, const std::string& what) { throw Error(where + ": " + what); }

void checkRange(const BakeParameterSpec& spec, double value, const std::string& where) {
    if (const std::string problem = spec.problem(value); !problem.empty()) fail(where + "." + spec.key, problem);
}

void applyParameters(const Json& object, BakeParameters& p, const std::string& where,
                     const std::set<std::string>& otherKeys) {
    for (const auto& [key, value] : object.items()) {
        if (otherKeys.count(key)) continue;
        const BakeParameterSpec* spec = findBakeParameter(key);
        if (!spec) {
            std::string known;
            for (const BakeParameterSpec& s : bakeParameterSpecs()) known += std::string(known.empty() ? "" : ", ") + s.key;
            for (const std::string& k : otherKeys) known += ", " + k;
            fail(where + "." + key, "unknown key (known: " + known + ")");
        }
        const std::string at = where + "." + key;
        switch (spec->type) {
        case BakeParameterSpec::Type::Boolean:
            if (!value.is_boolean()) fail(at, "must be true or false");
            p.*(spec->boolean) = value.get<bool>();
            break;
        case BakeParameterSpec::Type::Integer:
            if (!value.is_number_integer()) fail(at, "must be an integer");
            checkRange(*spec, value.get<double>(), where);
            p.*(spec->integer) = value.get<int>();
            break;
        case BakeParameterSpec::Type::Number:
            if (!value.is_number()) fail(at, "must be a number");
            checkRange(*spec, value.get<double>(), where);
            p.*(spec->number) = value.get<double>();
            break;
        case BakeParameterSpec::Type::Choice:
            if (!value.is_string() || !spec->assignChoice(p, value.get<std::string>()))
                fail(at, "must be " + spec->choicesText() + " (got " + value.dump() + ")");
            break;
        case BakeParameterSpec::Type::OptionalNumber:
            if (value.is_null()) {
                (p.*(spec->optional)).reset();
                break;
            }
            if (!value.is_number()) fail(at, "must be a number or null");
            checkRange(*spec, value.get<double>(), where);
            p.*(spec->optional) = value.get<double>();
            break;
        }
    }
}

bool validJobName(const std::string& name) {
    if (name.empty() || name == "." || name == "..") return false;
    for (char c : name)
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.')) return false;
    return true;
}

} // namespace

void checkParameters(const BakeParameters& p, const std::string& where) {
    for (const BakeParameterSpec& spec : bakeParameterSpecs()) {
        switch (spec.type) {
        case BakeParameterSpec::Type::Integer: checkRange(spec, p.*(spec.integer), where); break;
        case BakeParameterSpec::Type::Number: checkRange(spec, p.*(spec.number), where); break;
        case BakeParameterSpec::Type::OptionalNumber:
            if (p.*(spec.optional)) checkRange(spec, *(p.*(spec.optional)), where);
            break;
        case BakeParameterSpec::Type::Boolean:
        case BakeParameterSpec::Type::Choice: break;
        }
    }
    if (const auto conflict = parameterConflict(p, [](const BakeParameterSpec& s) { return std::string(s.key); }))
        fail(where + "." + conflict->spec->key, conflict->problem);
}

std::vector<BakeJob> parseJobManifest(const std::string& jsonText, const std::string& path,
                                      const std::string& outputRoot) {
    Json root;
    try {
        root = Json::parse(jsonText);
    } catch (const Json::exception& e) {
        // Syntax errors and numbers out of double's range (found by fuzzing:
        // "1e3307" throws out_of_range, not parse_error); the message carries
        // the byte offset.
        fail(path, std::string("not valid JSON (") + e.what() + ")");
    }
    if (!root.is_object()) fail(path, "the manifest must be a JSON object");
    for (const auto& [key, value] : root.items())
        if (key != "schema_version" && key != "defaults" && key != "jobs")
            fail(path + ": " + key, "unknown key (known: schema_version, defaults, jobs)");
    if (!root.contains("schema_version")) fail(path + ": schema_version", "missing (must be 1)");
    if (!root["schema_version"].is_number_integer() || root["schema_version"].get<long long>() != 1)
        fail(path + ": schema_version", "must be 1 (got " + root["schema_version"].dump() + ")");

    BakeParameters defaults;
    if (root.contains("defaults")) {
        if (!root["defaults"].is_object()) fail(path + ": defaults", "must be an object");
        applyParameters(root["defaults"], defaults, path + ": defaults", {});
    }
    if (!root.contains("jobs") || !root["jobs"].is_array()) fail(path + ": jobs", "must be an array of jobs");
    if (root["jobs"].empty()) fail(path + ": jobs", "is empty");

    const std::filesystem::path base = std::filesystem::path(path).parent_path();
    std::vector<BakeJob> jobs;
    std::map<std::string, std::size_t> names;
    for (std::size_t index = 0; index < root["jobs"].size(); ++index) {
        const Json& item = root["jobs"][index];
        const std::string where = path + ": jobs[" + std::to_string(index) + "]";
        if (!item.is_object()) fail(where, "must be an object");
        if (!item.contains("scene") || !item["scene"].is_string() || item["scene"].get<std::string>().empty())
            fail(where + ".scene", "missing (a scene path, relative to the manifest)");
        BakeJob job;
        job.where = where;
        const std::filesystem::path scene = item["scene"].get<std::string>();
        job.scenePath = (scene.is_absolute() ? scene : base / scene).lexically_normal().string();
        job.name = scene.stem().string();
        if (item.contains("name")) {
            if (!item["name"].is_string()) fail(where + ".name", "must be a string");
            job.name = item["name"].get<std::string>();
        }
        if (!validJobName(job.name))
            fail(where + ".name", "\"" + job.name + "\" is not a valid folder name (letters, digits, '_', '-', '.')");
        if (auto [it, inserted] = names.emplace(job.name, index); !inserted)
            fail(where + ".name", "duplicate job name \"" + job.name + "\" (also jobs[" + std::to_string(it->second) +
                                      "]); set \"name\" to tell them apart");
        job.parameters = defaults;
        if (item.contains("only")) {
            const Json& only = item["only"];
            if (!only.is_array()) fail(where + ".only", "must be an array of object names");
            job.parameters.only.clear();
            for (std::size_t k = 0; k < only.size(); ++k) {
                if (!only[k].is_string()) fail(where + ".only[" + std::to_string(k) + "]", "must be a string");
                job.parameters.only.push_back(only[k].get<std::string>());
            }
        }
        applyParameters(item, job.parameters, where, {"scene", "name", "only"});
        checkParameters(job.parameters, where);
        job.outputDirectory = (std::filesystem::path(outputRoot) / job.name).string();
        jobs.push_back(std::move(job));
    }
    return jobs;
}

std::vector<BakeJob> loadJobManifest(const std::string& path, const std::string& outputRoot) {
    std::ifstream in(path, std::ios::binary);
    if (!in) fail(path, "cannot open job manifest (" + std::string(std::strerror(errno)) + ")");
    std::stringstream text;
    text << in.rdbuf();
    return parseJobManifest(text.str(), path, outputRoot);
}

} // namespace haze::bake
