#pragma once
/// \file asset_name.h
/// How the assets of a scene are named on disk (format/SPEC.md §1): one file
/// per object and kind, `<object>.srf.vdb` and `<object>.oof.vdb`, where
/// `<object>` is the scene object's (sanitised, unique) name. The baker
/// writes these names and the renderer looks them up; readers rely on the
/// metadata, not the name, for what a file holds.

#include <string>

#include "haze/format/field.h"

namespace haze {

/// `<objectName>.srf.vdb` / `<objectName>.oof.vdb`.
std::string assetFileName(const std::string& objectName, FieldKind kind);
/// `directory/assetFileName(objectName, kind)`.
std::string assetPath(const std::string& directory, const std::string& objectName, FieldKind kind);
/// Splits the file name of `path` (`…/<name>.srf.vdb` or `…/<name>.oof.vdb`)
/// into object name and kind; false for any other name (including an empty
/// object name).
bool parseAssetFileName(const std::string& path, std::string& objectName, FieldKind& kind);

} // namespace haze
