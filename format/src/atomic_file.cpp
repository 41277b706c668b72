#include "haze/format/atomic_file.h"

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <random>

#include <fcntl.h>
#include <unistd.h>

#include "haze/format/error.h"

namespace haze {
namespace {

std::string errnoText(int code) { return std::strerror(code); }

/// fsync() the file so the rename never publishes a name whose data is still
/// only in the page cache (a crash would leave an empty asset).
void syncFile(const std::string& path, const std::string& target) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) throw Error(target + ": cannot reopen temporary file " + path + ": " + errnoText(errno));
    const int rc = ::fsync(fd);
    const int code = errno;
    ::close(fd);
    if (rc != 0) throw Error(target + ": fsync failed: " + errnoText(code));
}

/// Best effort: make the rename itself durable.
void syncFolderOf(const std::string& path) {
    const auto slash = path.find_last_of('/');
    const std::string folder = slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
    const int fd = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd < 0) return;
    ::fsync(fd);
    ::close(fd);
}

} // namespace

std::string temporaryPathFor(const std::string& path) {
    static std::atomic<unsigned long long> counter{0};
    // The random part guards against a pid reused by a later process finding
    // a temporary left behind by a crashed one.
    thread_local std::mt19937_64 random{std::random_device{}()};
    char suffix[96];
    std::snprintf(suffix, sizeof suffix, ".tmp-%ld-%llu-%08llx", static_cast<long>(::getpid()),
                  counter.fetch_add(1, std::memory_order_relaxed),
                  static_cast<unsigned long long>(random() & 0xffffffffULL));
    return path + suffix;
}

void writeFileAtomically(const std::string& path, const std::function<void(const std::string&)>& write) {
    if (path.empty()) throw Error("writeFileAtomically: empty path");
    const std::string temporary = temporaryPathFor(path);
    try {
        write(temporary);
        syncFile(temporary, path);
        if (std::rename(temporary.c_str(), path.c_str()) != 0)
            throw Error(path + ": cannot rename temporary file " + temporary + ": " + errnoText(errno));
    } catch (...) {
        std::remove(temporary.c_str());
        throw;
    }
    syncFolderOf(path);
}

void writeTextFileAtomically(const std::string& path, const std::string& contents) {
    writeFileAtomically(path, [&](const std::string& temporary) {
        std::FILE* f = std::fopen(temporary.c_str(), "wb");
        if (!f) throw Error(path + ": cannot create temporary file " + temporary + ": " + errnoText(errno));
        const std::size_t written = contents.empty() ? 0 : std::fwrite(contents.data(), 1, contents.size(), f);
        const int code = errno;
        const bool closed = std::fclose(f) == 0;
        if (written != contents.size() || !closed)
            throw Error(path + ": write failed: " + errnoText(written != contents.size() ? code : errno));
    });
}

} // namespace haze
