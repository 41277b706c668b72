#pragma once
// What every haze tool's command line shares (header-only, CLI11): the
// parse-or-exit step with the documented exit codes, and range checks that
// name the flag. Included by baker/tools and viewer/src only, the two places
// that link CLI11.

#include <functional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace haze::cli {

constexpr int kExitOk = 0, kExitFailure = 1, kExitUsage = 2;

/// Parses argv into `app`. False when the command ends here: --help or
/// --version printed (exitCode 0), or a usage error printed (exitCode 2).
inline bool parse(CLI::App& app, int argc, char** argv, int& exitCode) {
    try {
        app.parse(argc, argv);
        return true;
    } catch (const CLI::ParseError& e) {
        exitCode = app.exit(e) == 0 ? kExitOk : kExitUsage;
        return false;
    }
}

/// An option that takes one of `choices` (shown with its default in --help).
inline CLI::Option* addChoice(CLI::App& app, const std::string& flags, std::string& value,
                              const std::vector<std::string>& choices, const std::string& help) {
    return app.add_option(flags, value, help)->capture_default_str()->check(CLI::IsMember(choices));
}

/// A check of a numeric option: `problem(value)` is empty when the value is
/// allowed, else the reason ("must be 2..1024 (got 5000)"), which CLI11
/// prints after the flag's name. `description` (the range) shows in --help.
inline CLI::Validator numberCheck(std::function<std::string(double)> problem, const std::string& description) {
    return CLI::Validator(
        [problem = std::move(problem)](std::string& text) -> std::string {
            double value = 0;
            if (!CLI::detail::lexical_cast(text, value)) return "\"" + text + "\" is not a number";
            return problem(value);
        },
        description);
}

} // namespace haze::cli
