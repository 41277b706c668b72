#pragma once
/// \file error.h
/// The one exception type every haze library throws.

#include <stdexcept>
#include <string>

namespace haze {

/// Thrown by every haze library for bad input or failed I/O. The message
/// names the subject and the place, e.g.
/// `scene.gltf: mesh "Table" primitive 0: index 1234 out of range (800 vertices)`.
/// Libraries never print or exit; tools catch this in `main`.
class Error : public std::runtime_error {
public:
    explicit Error(const std::string& message) : std::runtime_error(message) {}
};

} // namespace haze
