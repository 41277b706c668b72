#include "bench_report.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "haze/format/error.h"

namespace haze::bench {

std::string formatNumber(double v, int significant) {
    if (!std::isfinite(v)) return v > 0 ? "inf" : (v < 0 ? "-inf" : "n/a");
    std::ostringstream s;
    const double a = std::abs(v);
    if (a != 0 && (a >= 1e7 || a < 1e-3)) {
        s.precision(significant - 1);
        s << std::scientific << v;
    } else {
        const int digits = a == 0 ? 0 : int(std::floor(std::log10(a))) + 1;
        s.precision(std::max(0, significant - std::max(digits, 0)));
        s << std::fixed << v;
    }
    return s.str();
}

std::string Table::markdown() const {
    std::ostringstream s;
    if (!title.empty()) s << "**" << title << "**\n\n";
    s << "|";
    for (const std::string& c : columns) s << " " << c << " |";
    s << "\n|";
    for (std::size_t i = 0; i < columns.size(); ++i) s << (i == 0 ? "---|" : "---:|");
    s << "\n";
    for (const auto& row : rows) {
        s << "|";
        for (const std::string& c : row) s << " " << c << " |";
        s << "\n";
    }
    if (!note.empty()) s << "\n" << note << "\n";
    return s.str();
}

std::string Plot::svg() const {
    const double w = 560, h = 360, left = 70, right = 150, top = 36, bottom = 50;
    const double pw = w - left - right, ph = h - top - bottom;
    auto tx = [&](double v) { return logX ? std::log10(v) : v; };
    auto ty = [&](double v) { return logY ? std::log10(std::max(v, 1e-300)) : v; };
    double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    for (double v : x) x0 = std::min(x0, tx(v)), x1 = std::max(x1, tx(v));
    for (const Series& s : series)
        for (double v : s.y)
            if (std::isfinite(v) && (!logY || v > 0)) y0 = std::min(y0, ty(v)), y1 = std::max(y1, ty(v));
    if (!(x1 > x0)) x1 = x0 + 1;
    if (!(y1 > y0)) y1 = y0 + 1;
    const double padY = 0.08 * (y1 - y0);
    y0 -= padY, y1 += padY;
    auto px = [&](double v) { return left + (tx(v) - x0) / (x1 - x0) * pw; };
    auto py = [&](double v) { return top + ph - (ty(v) - y0) / (y1 - y0) * ph; };
    static const char* kColours[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b"};
    std::ostringstream s;
    s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w << "\" height=\"" << h
      << "\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
    s << "<text x=\"" << w / 2 << "\" y=\"20\" text-anchor=\"middle\" font-size=\"14\">" << title << "</text>\n";
    s << "<rect x=\"" << left << "\" y=\"" << top << "\" width=\"" << pw << "\" height=\"" << ph
      << "\" fill=\"none\" stroke=\"black\"/>\n";
    for (double v : x)
        s << "<line x1=\"" << px(v) << "\" x2=\"" << px(v) << "\" y1=\"" << top + ph << "\" y2=\"" << top + ph + 5
          << "\" stroke=\"black\"/><text x=\"" << px(v) << "\" y=\"" << top + ph + 18 << "\" text-anchor=\"middle\">"
          << formatNumber(v) << "</text>\n";
    for (int t = 0; t <= 4; ++t) {
        const double yv = y0 + (y1 - y0) * t / 4;
        const double value = logY ? std::pow(10, yv) : yv;
        const double yy = top + ph - ph * t / 4;
        s << "<line x1=\"" << left - 5 << "\" x2=\"" << left << "\" y1=\"" << yy << "\" y2=\"" << yy
          << "\" stroke=\"black\"/><text x=\"" << left - 8 << "\" y=\"" << yy + 4 << "\" text-anchor=\"end\">"
          << formatNumber(value) << "</text>\n";
    }
    s << "<text x=\"" << left + pw / 2 << "\" y=\"" << h - 12 << "\" text-anchor=\"middle\">" << xLabel
      << (logX ? " (log)" : "") << "</text>\n";
    s << "<text transform=\"translate(16," << top + ph / 2 << ") rotate(-90)\" text-anchor=\"middle\">" << yLabel
      << (logY ? " (log)" : "") << "</text>\n";
    for (std::size_t i = 0; i < series.size(); ++i) {
        const char* colour = kColours[i % 6];
        std::ostringstream path;
        bool first = true;
        for (std::size_t k = 0; k < x.size() && k < series[i].y.size(); ++k) {
            const double v = series[i].y[k];
            if (!std::isfinite(v) || (logY && v <= 0)) continue;
            path << (first ? "M" : " L") << px(x[k]) << "," << py(v);
            s << "<circle cx=\"" << px(x[k]) << "\" cy=\"" << py(v) << "\" r=\"3\" fill=\"" << colour << "\"/>\n";
            first = false;
        }
        s << "<path d=\"" << path.str() << "\" fill=\"none\" stroke=\"" << colour << "\" stroke-width=\"2\"/>\n";
        const double ly = top + 14 + 18 * double(i);
        s << "<line x1=\"" << left + pw + 12 << "\" x2=\"" << left + pw + 32 << "\" y1=\"" << ly << "\" y2=\"" << ly
          << "\" stroke=\"" << colour << "\" stroke-width=\"2\"/><text x=\"" << left + pw + 36 << "\" y=\"" << ly + 4
          << "\">" << series[i].name << "</text>\n";
    }
    s << "</svg>\n";
    return s.str();
}

void writeText(const std::string& path, const std::string& text) {
    std::ofstream out(path, std::ios::binary);
    out << text;
    if (!out) throw Error(path + ": cannot write");
}

} // namespace haze::bench
