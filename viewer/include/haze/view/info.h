#pragma once
/// \file info.h
/// `haze-view info`: an asset's metadata, grid shapes, per-band energy,
/// coefficient ranges and validation result, as text or as JSON that
/// validates against schemas/field-metadata.schema.json.

#include <string>

namespace haze::view {

struct InfoOptions {
    bool json = false;         ///< JSON instead of text
    bool metadataOnly = false; ///< read metadata and grid descriptors only (fast); no statistics or data checks
};

struct InfoReport {
    std::string output; ///< the text or JSON document, ending in a newline
    bool valid = false; ///< the asset read completely and passed validation
    std::string problem;///< first problem when !valid, for a one-line summary
};

/// Describes the asset at `path`. A file whose header cannot be read as a
/// haze field at all (missing, not OpenVDB, unknown major version, broken
/// metadata or grid descriptors) throws haze::Error naming the path; a file
/// whose header reads but whose coefficients do not (truncated or corrupted
/// data, non-finite values) gives a report with valid = false. Never prints.
InfoReport describeFieldFile(const std::string& path, const InfoOptions& options = {});

/// The `haze-view info FILE [--json] [--metadata-only]` subcommand (see
/// commands.h): exit 0 when valid, 1 when not, 2 for a usage error.
int runInfo(int argc, char** argv);

} // namespace haze::view
