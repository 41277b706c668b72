#pragma once
/// \file repair.h
/// Mesh repair with CGAL Polygon Mesh Processing, before baking.

#include <cstdint>
#include <string>

#include "haze/scene/scene.h"

namespace haze::scene {

/// What repairObject() found and changed, all counts.
struct RepairReport {
    std::int64_t mergedVertices = 0;        ///< duplicate positions merged
    std::int64_t removedDegenerateFaces = 0;///< zero-area or repeated-index triangles
    std::int64_t removedDuplicateFaces = 0; ///< same vertex set as an earlier face
    std::int64_t flippedFaces = 0;          ///< faces whose winding was reversed
    std::int64_t nonManifoldEdges = 0;      ///< edges shared by more than two faces (detected, kept)
    std::int64_t boundaryEdges = 0;         ///< edges of holes / open borders (detected)
    std::int64_t holes = 0;                 ///< boundary cycles (detected, not filled)
    std::int64_t selfIntersections = 0;     ///< intersecting face pairs (detected, kept)
    bool closed = false;                    ///< watertight after repair
    bool orientationChanged = false;        ///< any face flipped (for an emitter this changes which side emits)
    bool selfIntersectionsTested = false;   ///< false when no halfedge mesh could be built (then selfIntersections is 0)
    std::string notes;                      ///< human-readable remarks, e.g. why a test was skipped (empty: none)
    bool anyChange() const {
        return mergedVertices || removedDegenerateFaces || removedDuplicateFaces || flippedFaces;
    }
};

/// Repairs an object's mesh in place: merges duplicate vertices, drops
/// degenerate and duplicate faces, orients faces consistently (outward for
/// closed meshes), and detects non-manifold edges, holes and
/// self-intersections. Per-triangle materials follow their faces. Throws
/// haze::Error naming `context` and the object if nothing is left.
RepairReport repairObject(Object& object, const std::string& context);

} // namespace haze::scene
