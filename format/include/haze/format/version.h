#pragma once
/// \file version.h
/// Tool and asset-format versions. Named constants for the features that
/// introduced them; never bare numbers in version branches.

namespace haze {

/// haze release (tools print it with --version).
constexpr const char* kHazeVersion = "0.1.0";

/// Value of the `haze:format` metadata key of every field asset.
constexpr const char* kFieldFormatName = "haze-field";
/// Major version: a reader refuses any major version it does not know.
constexpr int kFieldFormatMajor = 1;
/// Minor version written by this build; a reader reads every minor ≤ this and
/// any newer minor of a known major (unknown keys are kept, not interpreted).
constexpr int kFieldFormatMinor = 0;
/// v1.0: the first layout (format/SPEC.md).
constexpr int kFieldFormatMinorInitial = 0;

/// Schema version written into every JSON document a haze tool prints.
constexpr int kJsonSchemaVersion = 1;

} // namespace haze
