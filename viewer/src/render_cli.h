#pragma once
// The option set that `haze-view render` and `haze-view qa` share, added to
// a CLI11 app from the table of haze/view/render_options.h (internal: CLI11
// stays out of the public headers).

#include <string>

#include <CLI/CLI.hpp>

#include "haze_cli.h"

#include "haze/view/render.h"

namespace haze::view::detail {

/// -f/--fields DIR (required when `fieldsRequired`), every row of
/// renderOptions() and --lattice WxH (both lattice sizes at once). A bad
/// value is a usage error naming the flag.
void addRenderOptions(CLI::App& app, RenderSettings& settings, std::string& fieldsDir, bool fieldsRequired);

} // namespace haze::view::detail
