#pragma once
// Scenes built in code for the benchmarks (nothing large is committed).

#include <cstdint>
#include <string>

#include "haze/bake/bake.h"
#include "haze/scene/scene.h"

namespace haze::bench {

/// `lights` emissive 0.3 m squares facing down at y = 2 and `occluders`
/// 0.25 m boxes at y = 1, each set on a centred square grid in x–z, seen by
/// a camera at (0, 1.3, 3.6) looking at (0, 0.9, 0) like examples/table.
/// Objects are named Light<i> and Box<i>; the medium is σt = 0.1, σs = 0.08, g = 0.3.
scene::Scene gridScene(int lights, int occluders);

/// One closed, bumpy UV sphere (radius ≈ 1, 2·nLat·nLon ≈ `triangles`
/// triangles, a deterministic ripple so rays are incoherent), named "Sphere".
scene::Scene sphereScene(std::int64_t triangles);

/// A bake into `dir` with all warnings dropped; throws haze::Error on failure.
bake::BakeReport bakeQuietly(const scene::Scene& scene, const bake::BakeParameters& parameters, const std::string& dir,
                             int threads);

/// Seconds since an arbitrary epoch (steady clock).
double nowSeconds();

} // namespace haze::bench
