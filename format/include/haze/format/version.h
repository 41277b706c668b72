#pragma once
/// \file version.h
/// Tool and asset-format versions. Named constants for the features that
/// introduced them; never bare numbers in version branches.

#include <string>

namespace haze {

/// haze release (tools print it with --version).
constexpr const char* kHazeVersion = "0.1.0";

/// Value of the `haze:format` metadata key of every field asset.
constexpr const char* kFieldFormatName = "haze-field";
/// Newest major version this build reads and writes: a reader refuses any
/// major version it does not know.
constexpr int kFieldFormatMajor = 2;
/// Minor version of kFieldFormatMajor written by this build; a reader reads
/// every minor ≤ this and any newer minor of a known major (unknown keys are
/// kept, not interpreted).
constexpr int kFieldFormatMinor = 1;
/// v1.0: the first layout (format/SPEC.md), SRFs as RGB grids. Writers still
/// write 1.0 for every field 1.0 can hold (OOFs, SRFs of several colours), so
/// 1.x readers keep reading them.
constexpr int kFieldFormatMajorInitial = 1;
constexpr int kFieldFormatMinorInitial = 0;
/// v2.0: an SRF of one colour stored as one scalar grid per coefficient and
/// `haze:srf_colour` (SPEC §6.8); a 1.x reader cannot read it.
constexpr int kFieldFormatMajorScalarSrf = 2;
/// x.1 (1.1 and 2.1): light and occluder proxies, `haze:light_proxy` and
/// `haze:occluder_proxy` (SPEC §6.9); files without them stay x.0.
constexpr int kFieldFormatMinorProxies = 1;

/// Schema version written into every JSON document a haze tool prints.
constexpr int kJsonSchemaVersion = 1;

/// What `TOOL -V` / `TOOL --version` prints, the same in every tool: the tool
/// version and the asset format and JSON versions it reads and writes
/// (four lines, no final newline).
inline std::string versionText(const std::string& tool) {
    const std::string major = std::to_string(kFieldFormatMajor);
    return tool + " " + kHazeVersion + "\nreads  " + kFieldFormatName + " " + std::to_string(kFieldFormatMajorInitial) +
           ".0 .. " + major + ".x (newer minors: unknown keys kept)\nwrites " + kFieldFormatName + " " + major + "." +
           std::to_string(kFieldFormatMinor) + " (" + std::to_string(kFieldFormatMajorInitial) + "." +
           std::to_string(kFieldFormatMinorInitial) + " for every field 1.0 can hold)\nJSON schema_version " +
           std::to_string(kJsonSchemaVersion);
}

} // namespace haze
