#pragma once
/// \file atomic_file.h
/// Writing files so that a reader never sees a half-written one.

#include <functional>
#include <string>

namespace haze {

/// A unique temporary path beside `path` (same folder, so rename() is atomic):
/// `<path>.tmp-<pid>-<counter>`. Never collides between threads or processes.
std::string temporaryPathFor(const std::string& path);

/// Calls `write(temporaryPath)`, fsyncs the file, then renames it onto `path`.
/// If `write` throws, or the rename fails, the temporary is removed, an
/// existing `path` is untouched and the exception propagates (a haze::Error
/// naming `path` for rename failures).
void writeFileAtomically(const std::string& path, const std::function<void(const std::string& temporaryPath)>& write);

/// Writes `contents` to `path` atomically.
void writeTextFileAtomically(const std::string& path, const std::string& contents);

} // namespace haze
