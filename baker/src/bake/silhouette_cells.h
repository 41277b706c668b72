#pragma once
// The bake's silhouette-cell OOF estimator: O(x, ω) is known exactly except
// near the object's silhouette as seen from x, so only cells of directions
// that the silhouette crosses are sampled by rays.
//
// The bounding cone's directions are split into cells, equal-area halves in
// (u, φ) with 1 − cos θ = u · (1 − cos α) about the cone axis. A cell that no
// projected silhouette edge comes near is uniform: the occluded region's
// boundary lies on projected silhouette edges, so one ray tells whether the
// whole cell is occluded, and its SH integral is exact (separable in θ and
// φ: polynomial antiderivatives). Cells the silhouette crosses are halved
// down to a cell size; each such leaf is estimated by stratified jittered
// rays in two independent replicates, whose half-difference estimates the
// error, as for the Monte Carlo estimators. The cell structure depends on
// the geometry alone, so the estimate is unbiased.
//
// Silhouette edges from x (per sample, O(edges)): boundary and non-manifold
// edges, and every edge whose two faces lie on the same side of the plane
// through x and the edge (or on it): independent of winding, so it holds
// for any triangle mesh, closed or not.

#include <cstdint>
#include <vector>

#include "direction_set.h"
#include "haze/format/math.h"
#include "haze/scene/ray_tracer.h"
#include "haze/scene/scene.h"

namespace haze::bake {

/// Edges of a mesh with their faces' opposite vertices, built once per object.
struct SilhouetteMesh {
    static constexpr std::uint32_t kNone = 0xffffffffu;
    struct Edge {
        std::uint32_t p, q; ///< vertex indices of the edge
        std::uint32_t f, g; ///< opposite vertices of its two faces; g = kNone: boundary or non-manifold
                            ///< (always a candidate)
    };
    std::vector<Vec3> positions;
    std::vector<Edge> edges;
    SilhouetteMesh(const std::vector<Vec3>& positions, const std::vector<scene::Triangle>& triangles);
};

/// Work counters of one or more samples (the automatic estimator's cost model).
struct CellCounters {
    std::int64_t rays = 0;       ///< status rays of uniform cells and rays of straddling leaves
    std::int64_t cells = 0;      ///< cells visited
    std::int64_t edges = 0;      ///< edges classified
    std::int64_t exactCells = 0; ///< leaves crossed by one arc, integrated exactly
};

/// One worker's scratch for the estimator (not thread-safe; one per thread).
class SilhouetteCells {
  public:
    SilhouetteCells(const SilhouetteMesh& mesh, const scene::RayTracer& tracer, int order);

    /// The OOF coefficients (visibility V = 1 − O, world frame) at `point`
    /// into mean[0..order²); half the difference of the two replicates of
    /// the random leaves into delta; and the squared norm of the
    /// deterministic error estimate of the exact leaves into
    /// `systematicSquared`. `cone` must contain the object; `leafSize`
    /// (radians) is the largest angular extent of a random leaf;
    /// `raysPerLeaf` its stratified rays per replicate; `seed` randomises the
    /// jitter (deterministic per sample).
    void project(const Vec3& point, const Cone& cone, const Frame& frame, double leafSize, int raysPerLeaf,
                 std::uint32_t seed, double* mean, double* delta, double& systematicSquared,
                 CellCounters& counters);

    /// ∫ over the cell u ∈ [u0, u1], φ ∈ [φ0, φ1] of the local-frame SH
    /// basis (polar axis = cone axis, φ from the frame's tangent), exact up
    /// to rounding; `span` = 1 − cos α of the cone. For the tests.
    static void cellIntegral(int order, double span, double u0, double u1, double phi0, double phi1,
                             double* out);

  private:
    struct Arc {
        Vec3 p, q, normal, pastP, beforeQ; // local frame; pastP/beforeQ bound the arc's great circle
        bool point = false;                // too short for a normal: test the end points only
    };
    struct Cell {
        double u0, u1;
        std::uint64_t phiIndex; // φ0 = 2π·phiIndex/2^phiLevel
        int phiLevel;
    };
    static constexpr std::uint32_t kNoArc = 0xffffffffu;
    struct Leaf {
        Cell cell;
        std::uint32_t arc; ///< an arc that crosses it (kNoArc: none known)
    };
    /// The corners, middle and bounding cap of a cell in the local frame.
    struct Geometry {
        double w0, w1, sin0, sin1, c0, s0, c1, s1, dPhi, radial, tangential;
        Vec3 centre, corners[4]; // corners: (u0,φ0), (u0,φ1), (u1,φ0), (u1,φ1)
        double cosInflated, sinInflated;
    };

    Geometry geometry(const Cell& cell, bool withCap) const;
    bool visit(const Cell& cell, std::size_t arcsBegin, std::size_t arcsEnd, int depth);
    bool exactPossible(const Cell& cell, const Geometry& g, const Arc& arc) const;
    void phiOf(std::uint64_t index, int level, double& cosPhi, double& sinPhi) const;
    void addCellIntegral(const Cell& cell, double scale, double* local) const;
    /// ∫ over the part of the cell with normal·ω > 0 of the local basis,
    /// Gauss in u with `points` nodes per piece (pieces split where the
    /// circle meets the cell's meridian edges), φ exact on each line.
    void sideIntegral(const Cell& cell, const Vec3& normal, int points, double* out) const;
    void traceBatch(double* worldSum);
    Vec3 localDirection(double u, double phiFraction, const Cell& cell) const;

    const SilhouetteMesh& mMesh;
    const scene::RayTracer& mTracer;
    int mOrder;
    // Per sample.
    Vec3 mPoint;
    double mSpan = 2, mLeafSize = 0, mCosMargin = 1, mSinMargin = 0;
    bool mEverywhere = false;
    std::vector<Arc> mArcs;
    std::vector<std::uint32_t> mArcStack;
    std::vector<Cell> mUniform;
    std::vector<Leaf> mLeaves, mExact;
    std::vector<Vec3>
        mSides; // per exact leaf: a direction on the positive, then the negative side of its arc
    std::int64_t mCellsVisited = 0;
    std::vector<std::uint8_t> mAlongU;
    std::vector<float> mRayU0, mRayDu, mRayCos0, mRaySin0, mRayDphi, mRayWeight, mRayAlong, mRayStratum;
    // Ray batches (float SoA for the tracer's packets) and their basis values.
    std::vector<float> mDirX, mDirY, mDirZ, mWeight, mBasis;
    std::vector<std::uint8_t> mOccluded;
    int mBatch = 0;
};

} // namespace haze::bake
