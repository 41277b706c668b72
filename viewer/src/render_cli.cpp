#include "render_cli.h"

#include "haze/view/render_options.h"

namespace haze::view::detail {
namespace {

CLI::Validator rangeCheck(const RenderOption& option) {
    return cli::numberCheck([&option](double v) { return option.problem(v); }, option.rangeText());
}

/// "WxH" into two lattice sizes checked like --lattice-width/--lattice-height.
void addLatticeOption(CLI::App& app, RenderSettings& settings) {
    const RenderOption *widthOption = nullptr, *heightOption = nullptr;
    for (const RenderOption& o : renderOptions()) {
        if (o.integer == &RenderSettings::latticeWidth) widthOption = &o;
        if (o.integer == &RenderSettings::latticeHeight) heightOption = &o;
    }
    app.add_option_function<std::string>(
           "--lattice",
           [&settings](const std::string& text) {
               const std::size_t x = text.find('x');
               settings.latticeWidth = std::stoi(text.substr(0, x));
               settings.latticeHeight = std::stoi(text.substr(x + 1));
           },
           "fields: lattice points per plane, WxH (default: " + std::to_string(settings.latticeWidth) + "x" +
               std::to_string(settings.latticeHeight) + ")")
        ->check(CLI::Validator(
            [widthOption, heightOption](std::string& text) -> std::string {
                const std::size_t x = text.find('x');
                if (x == std::string::npos) return "\"" + text + "\" is not WxH";
                std::string w = text.substr(0, x), h = text.substr(x + 1);
                double wv = 0, hv = 0;
                if (!CLI::detail::lexical_cast(w, wv) || !CLI::detail::lexical_cast(h, hv))
                    return "\"" + text + "\" is not WxH";
                std::string problem = widthOption->problem(wv);
                if (problem.empty()) problem = heightOption->problem(hv);
                return problem.empty() ? "" : "lattice " + problem;
            },
            "WxH"));
}

} // namespace

void addRenderOptions(CLI::App& app, RenderSettings& settings, std::string& fieldsDir, bool fieldsRequired) {
    CLI::Option* fields = app.add_option("-f,--fields", fieldsDir,
                                         "folder of <object>.srf.vdb / <object>.oof.vdb assets" +
                                             std::string(fieldsRequired ? "" : " (required for --method fields)"));
    if (fieldsRequired) fields->required();
    using Type = RenderOption::Type;
    for (const RenderOption& o : renderOptions()) {
        const std::string help = o.help;
        switch (o.type) {
        case Type::Integer:
            app.add_option(o.flags, settings.*(o.integer), help)->capture_default_str()->check(rangeCheck(o));
            break;
        case Type::Unsigned:
            app.add_option(o.flags, settings.*(o.unsignedInteger), help)->capture_default_str();
            break;
        case Type::Number:
            app.add_option_function<double>(
                   o.flags, [&settings, &o](double v) { settings.*(o.number) = v; }, help)
                ->check(rangeCheck(o));
            break;
        case Type::Text: app.add_option(o.flags, settings.*(o.text), help); break;
        case Type::Flag: app.add_flag(o.flags, settings.*(o.flag), help); break;
        case Type::Gibibytes:
            app.add_option_function<double>(
                   o.flags,
                   [&settings, &o](double gib) { settings.*(o.unsignedInteger) = std::uint64_t(gib * 1073741824.0); },
                   help)
                ->check(rangeCheck(o));
            break;
        }
    }
    addLatticeOption(app, settings);
}

} // namespace haze::view::detail
