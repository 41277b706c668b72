#pragma once
// Helpers shared by the viewer tests: temporary folders and running tools.

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include <sys/wait.h>
#include <unistd.h>

#include "test_util.h"

namespace haze::test {

/// An empty folder under the system temp dir, unique to this process.
inline std::filesystem::path freshTestDir(const std::string& name) {
    const std::filesystem::path dir =
        std::filesystem::temp_directory_path() / ("haze_viewer_test_" + name + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    return dir;
}

/// Validates the JSON file `document` against `schema` with Debian's
/// python3-jsonschema; returns "" when valid, else the validator's message.
inline std::string validateJsonSchema(const std::filesystem::path& document, const std::filesystem::path& schema,
                                      const std::filesystem::path& dir) {
    const std::string script =
        "import json, sys, jsonschema\n"
        "schema = json.load(open(sys.argv[2]))\n"
        "jsonschema.Draft7Validator.check_schema(schema)\n"
        "jsonschema.Draft7Validator(schema).validate(json.load(open(sys.argv[1])))\n"
        "print('valid')\n";
    const std::filesystem::path scriptPath = dir / "validate.py";
    std::ofstream(scriptPath) << script;
    const CommandResult r = runCommand("/usr/bin/python3 " + shellQuote(scriptPath.string()) + " " +
                                           shellQuote(document.string()) + " " + shellQuote(schema.string()),
                                       dir);
    if (r.exitCode == 0 && r.out.find("valid") != std::string::npos) return "";
    return "exit " + std::to_string(r.exitCode) + ": " + r.err + r.out;
}

} // namespace haze::test
