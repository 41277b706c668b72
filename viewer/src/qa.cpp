#include "haze/view/qa.h"

#include "metrics_json.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include <nlohmann/json.hpp>

#include "haze/format/atomic_file.h"
#include "haze/format/error.h"
#include "haze/format/version.h"

namespace haze::view {

namespace {

using Json = nlohmann::ordered_json;

/// Viridis (matplotlib, CC0) sampled at 9 evenly spaced points, sRGB 8-bit:
/// perceptually uniform and readable by colour-blind viewers.
constexpr std::array<std::array<int, 3>, 9> kViridis = {{{68, 1, 84},
                                                         {71, 44, 122},
                                                         {59, 81, 139},
                                                         {44, 113, 142},
                                                         {33, 144, 141},
                                                         {39, 173, 129},
                                                         {92, 200, 99},
                                                         {170, 220, 50},
                                                         {253, 231, 37}}};

/// Viridis at t ∈ [0, 1], sRGB in [0, 1].
std::array<double, 3> viridis(double t) {
    t = std::clamp(std::isfinite(t) ? t : 0.0, 0.0, 1.0) * double(kViridis.size() - 1);
    const std::size_t i = std::min(std::size_t(t), kViridis.size() - 2);
    const double f = t - double(i);
    std::array<double, 3> out{};
    for (int c = 0; c < 3; ++c)
        out[std::size_t(c)] = ((1 - f) * kViridis[i][std::size_t(c)] + f * kViridis[i + 1][std::size_t(c)]) / 255.0;
    return out;
}

/// writePng() sRGB-encodes linear values, so a display colour is passed as its
/// linear equivalent.
float srgbToLinear(double s) {
    return float(s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4));
}

std::string htmlEscape(const std::string& text) {
    std::string out;
    for (const char c : text) {
        switch (c) {
        case '&': out += "&amp;"; break;
        case '<': out += "&lt;"; break;
        case '>': out += "&gt;"; break;
        case '"': out += "&quot;"; break;
        case '\'': out += "&#39;"; break;
        default: out += c;
        }
    }
    return out;
}

std::string base64(const std::string& bytes) {
    static const char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    out.reserve((bytes.size() + 2) / 3 * 4);
    std::size_t i = 0;
    for (; i + 2 < bytes.size(); i += 3) {
        const unsigned v = (unsigned char)bytes[i] << 16 | (unsigned char)bytes[i + 1] << 8 | (unsigned char)bytes[i + 2];
        out += kAlphabet[v >> 18 & 63];
        out += kAlphabet[v >> 12 & 63];
        out += kAlphabet[v >> 6 & 63];
        out += kAlphabet[v & 63];
    }
    if (i < bytes.size()) {
        const bool two = i + 1 < bytes.size();
        const unsigned v = (unsigned char)bytes[i] << 16 | (two ? (unsigned char)bytes[i + 1] << 8 : 0u);
        out += kAlphabet[v >> 18 & 63];
        out += kAlphabet[v >> 12 & 63];
        out += two ? kAlphabet[v >> 6 & 63] : '=';
        out += '=';
    }
    return out;
}

std::string readBinaryFile(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error(path + ": cannot read back for embedding in report.html");
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

/// The layer shown in the PNG previews: `combined`, else the gate layer.
const Layer& previewLayer(const Image& image, const std::string& gateLayer, const std::string& name) {
    if (const Layer* layer = image.find("combined")) return *layer;
    if (const Layer* layer = image.find(gateLayer)) return *layer;
    throw Error(name + ": no \"combined\" or \"" + gateLayer + "\" layer to preview");
}

/// EV that maps the 99th percentile of the layer's per-pixel maximum to 0.8.
double autoExposure(const Layer& layer) {
    std::vector<float> peaks;
    const auto channels = std::size_t(layer.channels);
    for (std::size_t p = 0; p + channels <= layer.pixels.size(); p += channels) {
        float peak = 0;
        for (std::size_t c = 0; c < channels; ++c)
            if (std::isfinite(layer.pixels[p + c])) peak = std::max(peak, layer.pixels[p + c]);
        if (peak > 0) peaks.push_back(peak);
    }
    if (peaks.empty()) return 0.0;
    const std::size_t k = std::min(peaks.size() - 1, std::size_t(0.99 * double(peaks.size())));
    std::nth_element(peaks.begin(), peaks.begin() + std::ptrdiff_t(k), peaks.end());
    return std::log2(0.8 / double(peaks[k]));
}

/// |a−b| of the gate layer averaged over channels, divided by its maximum, as
/// viridis. Returns the maximum (the legend's top value).
double falseColourDiff(const Layer& diff, int width, int height, Layer& out) {
    const std::size_t pixelCount = std::size_t(width) * std::size_t(height);
    const auto channels = std::size_t(diff.channels);
    std::vector<double> magnitude(pixelCount, 0.0);
    double maximum = 0;
    for (std::size_t p = 0; p < pixelCount; ++p) {
        double sum = 0;
        for (std::size_t c = 0; c < channels; ++c) sum += diff.pixels[p * channels + c];
        magnitude[p] = sum / double(channels);
        maximum = std::max(maximum, magnitude[p]);
    }
    out.name = "diff";
    out.channels = 3;
    out.pixels.assign(pixelCount * 3, 0.0f);
    for (std::size_t p = 0; p < pixelCount; ++p) {
        const auto rgb = viridis(maximum > 0 ? magnitude[p] / maximum : 0.0);
        for (std::size_t c = 0; c < 3; ++c) out.pixels[p * 3 + c] = srgbToLinear(rgb[c]);
    }
    return maximum;
}


Json reportDocument(const QaResult& result, const QaSettings& settings, const QaProvenance& provenance,
                    double exposureEv, double diffMaximum) {
    Json doc;
    doc["generator"] = std::string("haze-view ") + kHazeVersion;
    doc["schema_version"] = kJsonSchemaVersion;
    doc["verdict"] = result.passed ? "pass" : "fail";
    Json gate;
    gate["layer"] = result.gateLayer;
    gate["metric"] = "relative_rmse";
    gate["value"] = jsonFigure(result.gateValue);
    gate["threshold"] = result.threshold;
    doc["gate"] = std::move(gate);
    doc["failures"] = result.failures;
    doc["scene"] = provenance.scenePath.empty() ? Json(nullptr) : Json(provenance.scenePath);
    doc["fields_dir"] = provenance.fieldsDir.empty() ? Json(nullptr) : Json(provenance.fieldsDir);
    doc["width"] = result.comparison.width;
    doc["height"] = result.comparison.height;
    if (provenance.render) {
        const RenderSettings& r = *provenance.render;
        Json render;
        render["camera"] = r.camera;
        render["width"] = r.width;
        render["height"] = r.height;
        render["planes"] = r.planes;
        render["lattice_width"] = r.latticeWidth;
        render["lattice_height"] = r.latticeHeight;
        render["spp"] = r.spp;
        render["seed"] = r.seed;
        render["allow_sigma_mismatch"] = r.allowSigmaMismatch;
        doc["render"] = std::move(render);
        if (provenance.inScatter)
            doc["in_scatter"] = {{"method", *provenance.inScatter == InScatterMethod::Proxy ? "fields" : "fields-sh"},
                                 {"plain_sh_lights", provenance.inScatterNotes}};
    } else {
        doc["render"] = nullptr;
    }
    if (provenance.medium) {
        Json medium;
        medium["sigma_t"] = provenance.medium->sigmaT;
        medium["sigma_s"] = provenance.medium->sigmaS;
        medium["g"] = provenance.medium->g;
        doc["medium"] = std::move(medium);
    } else {
        doc["medium"] = nullptr;
    }
    Json timings;
    timings["fields_seconds"] = provenance.fieldsSeconds >= 0 ? Json(provenance.fieldsSeconds) : Json(nullptr);
    timings["reference_seconds"] = provenance.referenceSeconds >= 0 ? Json(provenance.referenceSeconds) : Json(nullptr);
    doc["timings"] = std::move(timings);
    doc["epsilon"] = settings.epsilon;
    doc["exposure_ev"] = exposureEv;
    doc["diff_scale_max"] = jsonFigure(diffMaximum);
    Json files;
    files["fields_exr"] = "fields.exr";
    files["reference_exr"] = "reference.exr";
    files["fields_png"] = "fields.png";
    files["reference_png"] = "reference.png";
    files["diff_png"] = "diff.png";
    files["html"] = "report.html";
    doc["files"] = std::move(files);
    Json layers = Json::array();
    for (const LayerMetrics& m : result.comparison.layers) layers.push_back(layerMetricsJson(m));
    doc["layers"] = std::move(layers);
    return doc;
}

std::string viridisGradientCss() {
    std::string css = "linear-gradient(to right";
    for (std::size_t i = 0; i < kViridis.size(); ++i) {
        char stop[64];
        std::snprintf(stop, sizeof stop, ", rgb(%d,%d,%d) %.1f%%", kViridis[i][0], kViridis[i][1], kViridis[i][2],
                      100.0 * double(i) / double(kViridis.size() - 1));
        css += stop;
    }
    return css + ")";
}

std::string figureCell(const std::string& layer, const char* metric, double value) {
    return "<td class=\"figure\" data-layer=\"" + htmlEscape(layer) + "\" data-metric=\"" + metric + "\">" +
           htmlEscape(formatFigure(value)) + "</td>";
}

std::string reportHtml(const QaResult& result, const QaSettings& settings, const QaProvenance& provenance,
                       double exposureEv, double diffMaximum, const std::string& fieldsPng,
                       const std::string& referencePng, const std::string& diffPng) {
    const std::string verdict = result.passed ? "PASS" : "FAIL";
    std::ostringstream h;
    h << "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
      << "<title>haze QA " << verdict << (provenance.scenePath.empty() ? "" : " — " + htmlEscape(provenance.scenePath))
      << "</title>\n<style>\n"
      << "body{font-family:sans-serif;margin:1.5em;color:#222;background:#fafafa}\n"
      << ".verdict{display:inline-block;padding:.2em .7em;border-radius:.3em;color:#fff;font-weight:bold}\n"
      << ".pass{background:#2e7d32}.fail{background:#c62828}\n"
      << ".images{display:flex;flex-wrap:wrap;gap:1em}\n"
      << "figure{margin:0}figcaption{font-size:.9em;color:#555}\n"
      << "img{width:384px;max-width:100%;image-rendering:pixelated;border:1px solid #ccc;background:#000}\n"
      << ".legend{width:384px;max-width:100%;height:14px;background:" << viridisGradientCss() << "}\n"
      << ".legend-labels{width:384px;max-width:100%;display:flex;justify-content:space-between;font-size:.85em}\n"
      << "table{border-collapse:collapse;margin-top:1em}td,th{border:1px solid #ccc;padding:.25em .6em;"
      << "text-align:right}th{background:#eee}td:first-child{text-align:left}tr.gate{background:#fff8e1}\n"
      << "</style>\n</head>\n<body>\n";
    h << "<h1>haze QA: fields vs reference</h1>\n";
    h << "<p><span id=\"qa-verdict\" class=\"verdict " << (result.passed ? "pass" : "fail") << "\">" << verdict
      << "</span> relative RMSE of layer <b>" << htmlEscape(result.gateLayer) << "</b> = <span id=\"qa-gate-value\">"
      << htmlEscape(formatFigure(result.gateValue)) << "</span>, threshold <span id=\"qa-threshold\">"
      << htmlEscape(formatFigure(result.threshold)) << "</span> (fails when above).</p>\n";
    if (!result.failures.empty()) {
        h << "<ul id=\"qa-failures\">\n";
        for (const std::string& failure : result.failures) h << "<li>" << htmlEscape(failure) << "</li>\n";
        h << "</ul>\n";
    }
    h << "<p>";
    if (!provenance.scenePath.empty()) h << "Scene <code>" << htmlEscape(provenance.scenePath) << "</code>. ";
    if (!provenance.fieldsDir.empty()) h << "Fields <code>" << htmlEscape(provenance.fieldsDir) << "</code>. ";
    h << result.comparison.width << "&times;" << result.comparison.height << " pixels. ";
    if (provenance.render)
        h << provenance.render->planes << " planes, lattice " << provenance.render->latticeWidth << "&times;"
          << provenance.render->latticeHeight << "; reference " << provenance.render->spp << " spp, seed "
          << provenance.render->seed << ". ";
    if (provenance.medium)
        h << "Medium &sigma;<sub>t</sub> = " << formatFigure(provenance.medium->sigmaT) << "/m, &sigma;<sub>s</sub> = "
          << formatFigure(provenance.medium->sigmaS) << "/m, g = " << formatFigure(provenance.medium->g) << ". ";
    if (provenance.fieldsSeconds >= 0) h << "Fields render " << formatFigure(provenance.fieldsSeconds) << " s. ";
    if (provenance.referenceSeconds >= 0)
        h << "Reference render " << formatFigure(provenance.referenceSeconds) << " s. ";
    if (provenance.inScatter)
        h << "In-scatter: "
          << (*provenance.inScatter == InScatterMethod::Proxy ? "each light's phase lobe over its proxy"
                                                             : "the plain SH product (fields-sh)")
          << ". ";
    h << "</p>\n";
    if (!provenance.inScatterNotes.empty()) {
        h << "<ul id=\"qa-in-scatter-notes\">\n";
        for (const std::string& line : provenance.inScatterNotes) h << "<li>" << htmlEscape(line) << "</li>\n";
        h << "</ul>\n";
    }

    char exposure[64];
    std::snprintf(exposure, sizeof exposure, "%+.2f", exposureEv);
    h << "<div class=\"images\">\n"
      << "<figure><img id=\"img-fields\" alt=\"fields render\" src=\"data:image/png;base64," << fieldsPng
      << "\"><figcaption>Fields method (fields.png), exposure " << exposure << " EV</figcaption></figure>\n"
      << "<figure><img id=\"img-reference\" alt=\"reference render\" src=\"data:image/png;base64," << referencePng
      << "\"><figcaption>Reference (reference.png), exposure " << exposure << " EV</figcaption></figure>\n"
      << "<figure><img id=\"img-diff\" alt=\"difference\" src=\"data:image/png;base64," << diffPng
      << "\"><figcaption>|fields &minus; reference| of layer " << htmlEscape(result.gateLayer)
      << ", mean over channels, divided by its maximum (diff.png)</figcaption>"
      << "<div class=\"legend\"></div><div class=\"legend-labels\"><span>0</span><span id=\"qa-diff-max\">"
      << htmlEscape(formatFigure(diffMaximum)) << "</span></div></figure>\n</div>\n";

    h << "<table id=\"qa-figures\">\n<tr><th>layer</th><th>channels</th><th>pixels</th><th>RMSE</th>"
      << "<th>relative RMSE</th><th>mean relative error</th><th>PSNR (dB)</th><th>max abs error</th>"
      << "<th>reference RMS</th><th>reference peak</th><th>non-finite</th></tr>\n";
    for (const LayerMetrics& m : result.comparison.layers) {
        h << "<tr" << (m.name == result.gateLayer ? " class=\"gate\"" : "") << "><td>"
          << htmlEscape(m.name.empty() ? "(default)" : m.name) << "</td><td>" << m.channels << "</td><td>" << m.pixels
          << "</td>" << figureCell(m.name, "rmse", m.rmse) << figureCell(m.name, "relative_rmse", m.relativeRmse)
          << figureCell(m.name, "mean_relative_error", m.meanRelativeError)
          << figureCell(m.name, "psnr_db", m.psnrDb) << figureCell(m.name, "max_abs_error", m.maxAbsError)
          << figureCell(m.name, "reference_rms", m.referenceRms)
          << figureCell(m.name, "reference_peak", m.referencePeak) << "<td>" << m.nonFinite << "</td></tr>\n";
    }
    h << "</table>\n";
    h << "<p>Relative RMSE = RMSE / RMS(reference); mean relative error = mean |a&minus;b| / max(|b|, "
      << htmlEscape(formatFigure(settings.epsilon)) << "); PSNR against the reference's peak. "
      << "Files beside this page: fields.exr, reference.exr, report.json.</p>\n";
    // Lets a headless browser (the test) confirm that every embedded image
    // decoded: the counts land in data attributes once the page has loaded.
    h << "<div id=\"qa-images-loaded\" data-loaded=\"0\" data-total=\"0\"></div>\n"
      << "<script>\nwindow.addEventListener('load', function () {\n"
      << "  var images = document.images, loaded = 0;\n"
      << "  for (var i = 0; i < images.length; ++i)\n"
      << "    if (images[i].complete && images[i].naturalWidth > 0 && images[i].naturalHeight > 0) ++loaded;\n"
      << "  var status = document.getElementById('qa-images-loaded');\n"
      << "  status.setAttribute('data-loaded', String(loaded));\n"
      << "  status.setAttribute('data-total', String(images.length));\n"
      << "  status.textContent = loaded + ' of ' + images.length + ' images loaded';\n"
      << "});\n</script>\n</body>\n</html>\n";
    return h.str();
}

} // namespace

QaResult evaluateQa(const Image& fields, const Image& reference, const QaSettings& settings) {
    if (!(settings.maxRelativeError > 0) || !std::isfinite(settings.maxRelativeError))
        throw Error("qa: --max-rel-error must be a positive number, got " + formatFigure(settings.maxRelativeError));
    if (!fields.find(settings.gateLayer) || !reference.find(settings.gateLayer))
        throw Error(std::string("qa: gate layer \"") + settings.gateLayer + "\" is missing from the " +
                    (!fields.find(settings.gateLayer) ? "fields" : "reference") + " image");
    CompareOptions options;
    options.epsilon = settings.epsilon;
    options.computeDiff = true;
    for (const Layer& layer : reference.layers)
        if (fields.find(layer.name)) options.layers.push_back(layer.name);

    QaResult result;
    result.comparison = compareImages(fields, reference, options, "fields image", "reference image");
    result.gateLayer = settings.gateLayer;
    result.threshold = settings.maxRelativeError;
    const LayerMetrics& gate = *result.comparison.find(settings.gateLayer);
    result.gateValue = gate.relativeRmse;
    if (!(gate.relativeRmse <= settings.maxRelativeError))
        result.failures.push_back("relative RMSE of layer \"" + gate.name + "\" is " + formatFigure(gate.relativeRmse) +
                                  ", above the threshold " + formatFigure(settings.maxRelativeError));
    if (gate.nonFinite > 0)
        result.failures.push_back("layer \"" + gate.name + "\" has " + std::to_string(gate.nonFinite) +
                                  " non-finite samples (NaN or infinity)");
    result.passed = result.failures.empty();
    return result;
}

std::string qaReportJson(const QaResult& result, const QaSettings& settings, const QaProvenance& provenance,
                         double exposureEv) {
    double diffMaximum = 0;
    if (const Layer* diff = result.comparison.diff.find(result.gateLayer)) {
        Layer colour;
        diffMaximum = falseColourDiff(*diff, result.comparison.width, result.comparison.height, colour);
    }
    return reportDocument(result, settings, provenance, exposureEv, diffMaximum).dump(2) + "\n";
}

void writeQaReport(const std::string& dir, const Image& fields, const Image& reference, const QaResult& result,
                   const QaSettings& settings, const QaProvenance& provenance) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec || !std::filesystem::is_directory(dir, ec))
        throw Error(dir + ": cannot create the report folder" + (ec ? ": " + ec.message() : std::string()));
    const std::string base = (std::filesystem::path(dir) / "").string();

    const Layer& fieldsPreview = previewLayer(fields, result.gateLayer, "fields image");
    const Layer& referencePreview = previewLayer(reference, result.gateLayer, "reference image");
    const double exposureEv = settings.exposureEv ? *settings.exposureEv : autoExposure(referencePreview);
    const Layer* diff = result.comparison.diff.find(result.gateLayer);
    if (!diff) throw Error("qa: the comparison holds no difference of layer \"" + result.gateLayer + "\"");
    Layer diffColour;
    const double diffMaximum = falseColourDiff(*diff, result.comparison.width, result.comparison.height, diffColour);

    writeExr(fields, base + "fields.exr", settings.halfExr);
    writeExr(reference, base + "reference.exr", settings.halfExr);
    writePng(fieldsPreview, fields.width, fields.height, exposureEv, base + "fields.png");
    writePng(referencePreview, reference.width, reference.height, exposureEv, base + "reference.png");
    writePng(diffColour, result.comparison.width, result.comparison.height, 0.0, base + "diff.png");
    writeTextFileAtomically(base + "report.json",
                            reportDocument(result, settings, provenance, exposureEv, diffMaximum).dump(2) + "\n");
    writeTextFileAtomically(base + "report.html",
                            reportHtml(result, settings, provenance, exposureEv, diffMaximum,
                                       base64(readBinaryFile(base + "fields.png")),
                                       base64(readBinaryFile(base + "reference.png")),
                                       base64(readBinaryFile(base + "diff.png"))));
}

QaRun renderAndEvaluateQa(const scene::Scene& scene, const std::string& fieldsDir, const RenderSettings& render,
                          const QaSettings& settings, const RenderCallbacks& callbacks) {
    using Clock = std::chrono::steady_clock;
    QaRun run;
    run.provenance.scenePath = scene.sourcePath;
    run.provenance.fieldsDir = fieldsDir;
    run.provenance.render = render;
    run.provenance.medium = resolveMedium(scene, render);

    RenderSettings fieldsSettings = render;
    fieldsSettings.method = RenderMethod::Fields;
    auto start = Clock::now();
    const FieldSet fields = loadFieldSet(scene, fieldsDir, fieldsSettings, callbacks);
    run.provenance.inScatter = fieldsSettings.inScatter;
    run.provenance.inScatterNotes = inScatterNotes(fields, fieldsSettings, *run.provenance.medium);
    for (const std::string& line : run.provenance.inScatterNotes)
        if (callbacks.log) callbacks.log(line);
    run.fields = renderFields(scene, fields, fieldsSettings, callbacks);
    run.provenance.fieldsSeconds = std::chrono::duration<double>(Clock::now() - start).count();

    RenderSettings referenceSettings = render;
    referenceSettings.method = RenderMethod::Reference;
    start = Clock::now();
    run.reference = view::render(scene, fieldsDir, referenceSettings, callbacks);
    run.provenance.referenceSeconds = std::chrono::duration<double>(Clock::now() - start).count();

    run.result = evaluateQa(run.fields, run.reference, settings);
    return run;
}

} // namespace haze::view
