#pragma once
/// \file commands.h
/// The `haze-view` subcommand table. Each subcommand is one entry point
/// `int run<Name>(int argc, char** argv)` declared in its own header
/// (info.h, slice.h, compare.h, render.h, qa.h) and implemented in its own
/// `viewer/src/<name>_command.cpp`; the tool's main only dispatches.
///
/// Entry-point contract: argv[0] is the subcommand name and the options
/// follow; the function prints its own output, returns the exit code
/// (0 success, 1 failure of the input or the check, 2 usage error) and may
/// let haze::Error escape, which main reports as one line on stderr with
/// exit code 1.

namespace haze::view {

/// One subcommand: its name on the command line, a one-line summary for
/// `haze-view --help`, and its entry point.
struct Command {
    const char* name;
    const char* summary;
    int (*run)(int argc, char** argv);
};

} // namespace haze::view
