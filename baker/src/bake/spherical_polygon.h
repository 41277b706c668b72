#pragma once
// Spherical triangles for the bake's quadrature SRF estimator
// (srf_quadrature.h): the exact SH projection of a uniform spherical
// triangle (Wang & Ramamoorthi 2018, "Analytic spherical harmonic
// coefficients for polygonal area lights"), Arvo's area-preserving map of a
// spherical triangle (Arvo 1995, "Stratified sampling of spherical
// triangles") and Gauss–Legendre rules on [0, 1] for quadrature in it.
// Pure math: no allocation after the first call, thread-safe.

#include <array>

#include "haze/format/math.h"
#include "haze/format/sh.h"

namespace haze::bake {

/// Solid angle of the spherical triangle with vertices a, b, c (unit
/// vectors), Van Oosterom & Strackee 1983: robust for tiny triangles.
double sphericalTriangleArea(const Vec3& a, const Vec3& b, const Vec3& c);

/// out[i] = ∫_T y_i(ω) dω for i < order², T the spherical triangle a, b, c
/// (unit vectors, either winding; the smaller of the two regions they bound).
/// Wang & Ramamoorthi's method: band l's coefficients are a fixed linear
/// map of the integrals of P_l(w_k·ω) about 2l+1 axes w_k, and each of those
/// is a sum of axial moments ∫_T (w·ω)^n dω, which Arvo's recurrence (1995,
/// "Applications of irradiance tensors") gives from one-dimensional edge
/// integrals. Exact up to rounding (about 1e-15 of the triangle's solid angle
/// times the band's conditioning, checked against quadrature in the tests).
void sphericalTriangleProjection(int order, const Vec3& a, const Vec3& b, const Vec3& c, double* out);

/// Arvo's area-preserving map from the unit square to a spherical triangle:
/// point(ξ1, ξ2) covers the triangle uniformly in solid angle, so ∫_T f dω =
/// area · ∫∫ f(point(ξ1, ξ2)) dξ1 dξ2. The map sweeps sub-triangles A B Ĉ of
/// area ξ1·area and places the point at the fraction ξ2 of the way in
/// 1 − cos from B towards Ĉ. Precondition: a non-degenerate triangle.
class SphericalTriangleMap {
  public:
    SphericalTriangleMap(const Vec3& a, const Vec3& b, const Vec3& c);
    double area() const { return mArea; }
    /// Ĉ(ξ1): the far vertex of the sub-triangle of area ξ1·area (on arc AC).
    Vec3 edgePoint(double xi1) const;
    /// The point at fraction ξ2 (in 1 − cos) from B towards Ĉ.
    Vec3 point(const Vec3& edgePoint, double xi2) const;

  private:
    Vec3 mA, mB, mC, mCPerpendicular; // mCPerpendicular: unit, ⊥ A, in the plane of A and C
    double mArea = 0, mAlpha = 0, mCosAlpha = 0, mSinAlpha = 0, mCosC = 0;
};

/// Gauss–Legendre rule of n points on [0, 1]: exact for polynomials of
/// degree ≤ 2n − 1. n in 1 … kMaxGaussPoints.
constexpr int kMaxGaussPoints = 16;
struct GaussRule01 {
    int count = 0;
    std::array<double, kMaxGaussPoints> nodes{}, weights{};
};
const GaussRule01& gaussRule01(int n);

} // namespace haze::bake
