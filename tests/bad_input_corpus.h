#pragma once
/// \file bad_input_corpus.h
/// The bad-input corpus of tests/data/bad/: its table (expected.tsv) and how
/// a row is run. Shared by tests/baker/bad_input_corpus_test.cpp (haze-bake
/// rows) and tests/format/bad_asset_corpus_test.cpp (haze-view rows).
///
/// expected.tsv: one row per case, tab-separated, `#` starts a comment line:
///   file  invocation  exit-code  expected-error-substring
/// `invocation` starts with the tool (haze-bake or haze-view); `{file}` is the
/// corpus file's absolute path and `{out}` a fresh, empty output folder that
/// must still be empty afterwards. `{file}` may also appear in the message.

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "test_util.h"

namespace haze::test::corpus {

namespace fs = std::filesystem;

inline fs::path badDir() { return fs::path(HAZE_TEST_DATA_DIR) / "bad"; }

/// HAZE_REGENERATE_CORPUS=1 makes the generator tests rewrite the checked-in
/// files (tests/data/bad, tests/fuzz/corpus) instead of checking them.
inline bool regenerating() {
    const char* v = std::getenv("HAZE_REGENERATE_CORPUS");
    return v && std::string(v) == "1";
}

struct Row {
    int line = 0;
    std::string file, invocation, message;
    int exitCode = -1;
    std::string tool() const { return invocation.substr(0, invocation.find(' ')); }
};

inline std::vector<Row> readTable() {
    const fs::path path = badDir() / "expected.tsv";
    std::ifstream in(path);
    EXPECT_TRUE(in) << "cannot read " << path;
    std::vector<Row> rows;
    std::string line;
    for (int n = 1; std::getline(in, line); ++n) {
        if (line.empty() || line[0] == '#') continue;
        std::vector<std::string> cells;
        std::size_t start = 0;
        for (std::size_t tab; (tab = line.find('\t', start)) != std::string::npos; start = tab + 1)
            cells.push_back(line.substr(start, tab - start));
        cells.push_back(line.substr(start));
        if (cells.size() != 4) {
            ADD_FAILURE() << path << ":" << n << ": " << cells.size() << " cells, expected 4";
            continue;
        }
        Row r;
        r.line = n;
        r.file = cells[0];
        r.invocation = cells[1];
        r.exitCode = std::atoi(cells[2].c_str());
        r.message = cells[3];
        rows.push_back(r);
    }
    return rows;
}

inline std::string replaceAll(std::string s, const std::string& from, const std::string& to) {
    for (std::size_t at = 0; (at = s.find(from, at)) != std::string::npos; at += to.size()) s.replace(at, from.size(), to);
    return s;
}

using haze::test::slurp;

struct Outcome {
    int exitCode = -1;
    std::string err;
};

/// Runs `row` with `exe` in place of the tool name; `out` is the output folder.
inline Outcome run(const Row& row, const std::string& exe, const fs::path& out) {
    const std::string file = (badDir() / row.file).string();
    std::string command = replaceAll(replaceAll(row.invocation, "{file}", file), "{out}", out.string());
    command = exe + command.substr(row.tool().size());
    const fs::path errPath = out.parent_path() / (out.filename().string() + ".stderr");
    const int status = std::system((command + " >/dev/null 2>" + errPath.string()).c_str());
    Outcome o;
    o.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
    o.err = slurp(errPath);
    return o;
}

/// A fresh empty folder under the build tree for one row's output.
inline fs::path freshOutput(const std::string& tag) {
    const fs::path dir = fs::path(HAZE_BINARY_DIR) / "test-tmp" / "bad-input-corpus" / tag;
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
}

/// Runs every row of `tool`: exit code, the message, nothing written.
inline void checkRows(const std::string& tool, const std::string& exe) {
    int checked = 0;
    for (const Row& row : readTable()) {
        if (row.tool() != tool) continue;
        ++checked;
        const std::string tag = "line" + std::to_string(row.line);
        const fs::path out = freshOutput(tag);
        const Outcome o = run(row, exe, out);
        const std::string expected = replaceAll(row.message, "{file}", (badDir() / row.file).string());
        EXPECT_EQ(o.exitCode, row.exitCode) << "expected.tsv:" << row.line << " " << row.file << "\n  expected exit "
                                            << row.exitCode << ", got " << o.exitCode << "; stderr:\n" << o.err;
        EXPECT_NE(o.err.find(expected), std::string::npos)
            << "expected.tsv:" << row.line << " " << row.file << "\n  expected message: " << expected
            << "\n  actual stderr:    " << o.err;
        EXPECT_TRUE(fs::is_empty(out)) << "expected.tsv:" << row.line << " " << row.file
                                       << ": the failed run wrote into its output folder";
    }
    EXPECT_GT(checked, 0) << "no " << tool << " rows in expected.tsv";
}

} // namespace haze::test::corpus
