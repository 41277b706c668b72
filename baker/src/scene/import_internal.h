#pragma once
/// \file import_internal.h
/// Internal helpers shared by the importers (not a public header: no
/// third-party types here either, so each importer keeps its library to itself).

#include <string>

#include "haze/scene/scene.h"

namespace haze::scene::detail {

/// glTF 2.0 (.gltf or .glb, sniffed from the file's magic). gltf_import.cpp.
Scene loadGltf(const std::string& path, const LoadOptions& options);
/// A single OBJ/PLY/OFF/STL mesh through CGAL's polygon-soup readers. mesh_import.cpp.
Scene loadMeshFile(const std::string& path, const LoadOptions& options);

/// Makes a name safe to use in a file name: every byte outside
/// [A-Za-z0-9._-] becomes '_' (so UTF-8 names lose their non-ASCII letters,
/// deliberately: asset names must be portable). Empty stays empty; "." and
/// ".." become "_" and "__" so a name can never be a path component.
std::string sanitizeName(const std::string& name);

inline void warn(const LoadOptions& options, const std::string& message) {
    if (options.warn) options.warn(options.warnUser, message);
}

/// Throws "<path>: cannot open file (<strerror>)" when the file cannot be read.
void requireReadable(const std::string& path);

} // namespace haze::scene::detail
