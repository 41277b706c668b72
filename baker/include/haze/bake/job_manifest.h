#pragma once
/// \file job_manifest.h
/// The batch job manifest read by `haze-bake --manifest JOBS.json`
/// (schema: schemas/bake-jobs.schema.json).

#include <string>
#include <vector>

#include "haze/bake/bake.h"
#include "haze/bake/parameters.h"

namespace haze::bake {

/// Parses a job manifest. `path` names it in messages and anchors relative
/// scene paths (relative to the manifest's folder). Every job's outputDirectory
/// is `<outputRoot>/<job name>`. Strict: unknown keys, wrong types and
/// out-of-range values are errors naming the JSON path, e.g.
/// `jobs.json: jobs[3].sh_order: must be 2..8 (got 9)`. Throws haze::Error.
std::vector<BakeJob> parseJobManifest(const std::string& jsonText, const std::string& path,
                                      const std::string& outputRoot = ".");

/// Reads and parses a job manifest file.
std::vector<BakeJob> loadJobManifest(const std::string& path, const std::string& outputRoot);

/// Checks every parameter's range (bakeParameterSpecs()) and the rules
/// between them (parameterConflict: r_min < r_max, rays_per_sample 0 with
/// the quadrature estimator); `where` prefixes the message (e.g. "bake
/// parameters.rays_per_sample" or "jobs.json: jobs[3].r_min"). Throws haze::Error.
void checkParameters(const BakeParameters& parameters, const std::string& where);

} // namespace haze::bake
