// CPUs and memory this process may use (resources.h): the affinity mask and
// the cgroup limits, v2 and v1, read from /proc and the cgroup mounts.
#include "haze/format/resources.h"

#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <vector>

namespace haze {
namespace {

std::string readText(const std::string& path) {
    std::ifstream in(path);
    std::ostringstream text;
    text << in.rdbuf();
    return in ? text.str() : std::string();
}

/// First whitespace-separated words of a file; empty when unreadable.
std::vector<std::string> readWords(const std::string& path) {
    std::istringstream in(readText(path));
    std::vector<std::string> words;
    for (std::string w; in >> w;) words.push_back(w);
    return words;
}

std::optional<double> parseNumber(const std::string& text) {
    char* end = nullptr;
    const double v = std::strtod(text.c_str(), &end);
    if (text.empty() || *end != '\0' || !std::isfinite(v)) return std::nullopt;
    return v;
}

/// A cgroup hierarchy mounted at `mountPoint` whose root is `mountRoot`.
struct Mount {
    std::string mountPoint, mountRoot;
    bool v2 = false;
    bool cpu = false, memory = false; // v1 controllers on this mount
};

std::vector<Mount> cgroupMounts(const std::string& mountInfo) {
    // mountinfo: id parent major:minor root mount-point options [optional…] - fstype source super-options
    std::vector<Mount> mounts;
    std::istringstream lines(mountInfo);
    for (std::string line; std::getline(lines, line);) {
        std::istringstream fields(line);
        std::vector<std::string> f;
        for (std::string w; fields >> w;) f.push_back(w);
        const auto dash = std::find(f.begin(), f.end(), "-");
        if (f.size() < 5 || dash == f.end() || dash + 1 == f.end()) continue;
        Mount m{f[4], f[3]};
        const std::string type = *(dash + 1);
        if (type == "cgroup2") {
            m.v2 = true;
        } else if (type == "cgroup" && f.end() - dash > 3) {
            std::istringstream options(*(dash + 3));
            for (std::string o; std::getline(options, o, ',');) {
                m.cpu = m.cpu || o == "cpu";
                m.memory = m.memory || o == "memory";
            }
            if (!m.cpu && !m.memory) continue;
        } else {
            continue;
        }
        mounts.push_back(m);
    }
    return mounts;
}

/// The folders from the process's cgroup up to the mount point (innermost
/// first): a limit set on any ancestor applies too.
std::vector<std::string> cgroupFolders(const Mount& mount, std::string path) {
    if (mount.mountRoot != "/" && path.rfind(mount.mountRoot, 0) == 0) path = path.substr(mount.mountRoot.size());
    std::vector<std::string> folders;
    for (;;) {
        while (path.size() > 1 && path.back() == '/') path.pop_back();
        folders.push_back(mount.mountPoint + (path == "/" ? "" : path));
        if (path.empty() || path == "/") break;
        const std::size_t slash = path.rfind('/');
        path = slash == 0 || slash == std::string::npos ? "/" : path.substr(0, slash);
    }
    return folders;
}

void tighten(std::optional<double>& limit, double value) {
    if (value > 0 && (!limit || value < *limit)) limit = value;
}

void readV2(const Mount& mount, const std::string& path, CgroupLimits& out) {
    std::optional<double> memory;
    for (const std::string& folder : cgroupFolders(mount, path)) {
        const std::vector<std::string> cpu = readWords(folder + "/cpu.max"); // "max 100000" or "50000 100000"
        if (cpu.size() == 2 && cpu[0] != "max") {
            const auto quota = parseNumber(cpu[0]), period = parseNumber(cpu[1]);
            if (quota && period && *period > 0) tighten(out.cpus, *quota / *period);
        }
        const std::vector<std::string> mem = readWords(folder + "/memory.max"); // "max" or bytes
        if (mem.size() == 1 && mem[0] != "max")
            if (const auto bytes = parseNumber(mem[0])) tighten(memory, *bytes);
    }
    if (memory && (!out.memoryBytes || *memory < double(*out.memoryBytes))) out.memoryBytes = std::uint64_t(*memory);
}

void readV1(const Mount& mount, const std::string& path, CgroupLimits& out) {
    // v1 reports "no limit" as a huge number (PAGE_COUNTER_MAX pages) or −1.
    constexpr double kNoLimit = double(std::uint64_t(1) << 62);
    std::optional<double> memory;
    for (const std::string& folder : cgroupFolders(mount, path)) {
        if (mount.cpu) {
            const std::vector<std::string> quota = readWords(folder + "/cpu.cfs_quota_us"),
                                           period = readWords(folder + "/cpu.cfs_period_us");
            if (quota.size() == 1 && period.size() == 1) {
                const auto q = parseNumber(quota[0]), p = parseNumber(period[0]);
                if (q && p && *q > 0 && *p > 0) tighten(out.cpus, *q / *p);
            }
        }
        if (mount.memory) {
            const std::vector<std::string> mem = readWords(folder + "/memory.limit_in_bytes");
            if (mem.size() == 1)
                if (const auto bytes = parseNumber(mem[0]); bytes && *bytes < kNoLimit) tighten(memory, *bytes);
        }
    }
    if (memory && (!out.memoryBytes || *memory < double(*out.memoryBytes))) out.memoryBytes = std::uint64_t(*memory);
}

std::string trimmedLine(std::string text) {
    while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
    return text;
}

} // namespace

CgroupLimits readCgroupLimits(const std::string& procSelfCgroup, const std::string& mountInfo) {
    CgroupLimits out;
    const std::vector<Mount> mounts = cgroupMounts(mountInfo);
    // /proc/self/cgroup: "hierarchy-id:controllers:path"; v2 is "0::path".
    std::istringstream lines(procSelfCgroup);
    for (std::string line; std::getline(lines, line);) {
        const std::size_t a = line.find(':'), b = a == std::string::npos ? a : line.find(':', a + 1);
        if (b == std::string::npos) continue;
        const std::string controllers = line.substr(a + 1, b - a - 1), path = trimmedLine(line.substr(b + 1));
        std::istringstream names(controllers);
        bool cpu = false, memory = false;
        for (std::string n; std::getline(names, n, ',');) {
            cpu = cpu || n == "cpu";
            memory = memory || n == "memory";
        }
        for (const Mount& mount : mounts) {
            if (controllers.empty() && line.compare(0, 2, "0:") == 0 && mount.v2) readV2(mount, path, out);
            if (!mount.v2 && ((cpu && mount.cpu) || (memory && mount.memory))) readV1(mount, path, out);
        }
    }
    return out;
}

CgroupLimits processCgroupLimits() {
    return readCgroupLimits(readText("/proc/self/cgroup"), readText("/proc/self/mountinfo"));
}

int availableCpus() {
    int cpus = 0;
    cpu_set_t set;
    CPU_ZERO(&set);
    if (sched_getaffinity(0, sizeof set, &set) == 0) cpus = CPU_COUNT(&set);
    if (cpus <= 0) cpus = int(std::max(1L, ::sysconf(_SC_NPROCESSORS_ONLN)));
    if (const auto quota = processCgroupLimits().cpus) cpus = std::min(cpus, std::max(1, int(std::ceil(*quota - 1e-9))));
    return std::max(1, cpus);
}

std::uint64_t availableMemoryBytes() {
    const long pages = ::sysconf(_SC_PHYS_PAGES), pageSize = ::sysconf(_SC_PAGE_SIZE);
    std::uint64_t bytes = pages > 0 && pageSize > 0 ? std::uint64_t(pages) * std::uint64_t(pageSize) : std::uint64_t(8) << 30;
    if (const auto limit = processCgroupLimits().memoryBytes) bytes = std::min(bytes, *limit);
    return bytes;
}

std::uint64_t memoryBudget(std::uint64_t requestedBytes) {
    return requestedBytes ? requestedBytes : availableMemoryBytes() / 2;
}

std::string formatGiB(std::uint64_t bytes) {
    char text[32];
    std::snprintf(text, sizeof text, "%.2f GiB", double(bytes) / 1073741824.0);
    return text;
}

} // namespace haze
