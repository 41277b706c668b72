#pragma once
// The bake's quadrature SRF estimator: S(x, ω) = L_e·e^(−σt·d) over the
// directions in which the light's own emitting side is met first (paper
// eq. (2)), integrated face by face over each face's spherical triangle as
// seen from x, with no Monte Carlo.
//
// Per face: the unattenuated projection e^(−σt·d_c) · ∫_T y is exact (Wang &
// Ramamoorthi 2018, spherical_polygon.h), d_c the distance to the face's
// centroid; the smooth remainder ∫_T (e^(−σt·d(ω)) − e^(−σt·d_c)) y dω is
// Gauss–Legendre quadrature in Arvo's area-preserving map of the spherical
// triangle, with ξ2 = η² (the map's distance from vertex B grows like √ξ2,
// which Gauss in ξ2 would resolve only algebraically). A face seen large
// against its distance is split at its edge midpoints until every piece's
// longest edge is at most kappa times its distance from x (the integrand's
// nearest singularities, where d → 0 or ∞, are then far from every piece).
// The order rises per sample until the n- and (n+1)-point results agree to
// the tolerance; the n-point result is stored and the difference is its
// error estimate (the (n+1)-point rule's own error is smaller by the
// spectral convergence factor, so the estimate is measured, not
// extrapolated).
//
// Self-occlusion (a non-convex light): a face side can be hidden from x
// only by a face with a vertex on that side of its plane (precomputed) that
// is not entirely beyond it as seen from x (tested per sample). Where that
// test finds one, every quadrature node of the face is traced against the
// light's own geometry (no exact part then). Planar and convex lights never
// need a ray.

#include <cstdint>
#include <vector>

#include "haze/format/math.h"
#include "haze/scene/ray_tracer.h"
#include "haze/scene/scene.h"

namespace haze::bake {

struct ProjectionTarget;

/// The light's faces as the estimator needs them, built once per object.
struct EmitterFaces {
    struct Face {
        Vec3 a, b, c;  ///< world space
        Vec3 normal;   ///< unit, counter-clockwise
        double offset; ///< normal·a
        Vec3 emission; ///< linear RGB
        bool doubleSided;
        /// Faces that could hide this face's front (back) side from some
        /// point; empty: never hidden. frontAll / backAll: too many to test
        /// per sample, every node of that side is traced.
        std::vector<std::uint32_t> frontOccluders, backOccluders;
        bool frontAll = false, backAll = false;
    };
    std::vector<Face> faces;     ///< emitting faces
    std::vector<Vec3> positions; ///< all triangles of the light (occluders)
    std::vector<scene::Triangle> triangles;
    std::vector<Vec3> planeNormal; ///< per triangle, unit
    bool mayOccludeItself = false;
    explicit EmitterFaces(const ProjectionTarget& target);
};

struct QuadratureCounters {
    std::int64_t nodes = 0; ///< quadrature nodes evaluated (both orders)
    std::int64_t rays = 0;  ///< self-occlusion rays
    std::int64_t faces = 0; ///< face sides projected (analytic part)
};

/// One worker's scratch (not thread-safe; one per thread).
class SrfQuadrature {
  public:
    /// kappa: largest edge / distance of a piece; maxPoints: highest Gauss order per axis.
    SrfQuadrature(const EmitterFaces& faces, const scene::RayTracer& tracer, int order, double sigmaT,
                  double kappa = 2.0, int maxPoints = 12);

    /// The SRF coefficients at `point` (3 channels × order², channel-major)
    /// into `out`, and their error estimate into `error` (same layout):
    /// the order rises until ‖error‖ ≤ tolerance (or the highest order).
    void project(const Vec3& point, double tolerance, double* out, double* error,
                 QuadratureCounters& counters);

  private:
    struct Piece {
        Vec3 a, b, c; // unit directions from the point
        std::uint32_t face;
    };
    void subdivide(const Vec3& a, const Vec3& b, const Vec3& c, std::uint32_t face, int depth);
    bool mayBeHidden(const EmitterFaces::Face& face, bool front, const Vec3& point) const;
    /// Σ over the pieces of face-weighted Gauss sums of order n into sums (per face, order² each).
    void gaussSums(int n, std::vector<double>& sums, QuadratureCounters& counters);

    const EmitterFaces& mFaces;
    const scene::RayTracer& mTracer;
    int mOrder;
    double mSigmaT, mKappa;
    int mMaxPoints;
    Vec3 mPoint;
    std::vector<Piece> mPieces;
    struct Active {
        std::uint32_t face;
        double height;      // |normal·x − offset|
        double centreDecay; // e^(−σt·d_c), 0 for a face without the exact part
        bool traced;        // self-occlusion rays at every node
    };
    std::vector<Active> mActive; // per face: index into mActive, or none
    std::vector<int> mActiveOf;
    std::vector<scene::Ray> mRays;
    std::vector<std::uint8_t> mOccluded;
};

} // namespace haze::bake
