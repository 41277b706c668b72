#pragma once
// Output of haze-bench: markdown tables, one JSON document, SVG line plots.

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace haze::bench {

/// A small table: a title, column names, rows of already formatted cells.
struct Table {
    std::string title;
    std::vector<std::string> columns;
    std::vector<std::vector<std::string>> rows;
    std::string note; ///< printed under the table
    std::string markdown() const;
};

/// One line plot (x against one or more y series), written as a standalone
/// SVG with log–log or linear axes, ticks and a legend.
struct Plot {
    std::string title, xLabel, yLabel;
    bool logX = true, logY = true;
    std::vector<double> x;
    struct Series {
        std::string name;
        std::vector<double> y;
    };
    std::vector<Series> series;
    std::string svg() const;
};

std::string formatNumber(double v, int significant = 3);
void writeText(const std::string& path, const std::string& text);

} // namespace haze::bench
