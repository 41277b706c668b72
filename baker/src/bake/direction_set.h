#pragma once
// Deterministic stratified direction sets for the bake's SH projection.

#include <cmath>
#include <cstdint>

#include "haze/format/math.h"

namespace haze::bake {

/// An orthonormal frame whose third axis is `axis` (Frisvad / Duff et al.
/// 2017 "Building an orthonormal basis, revisited": branchless, no trig).
struct Frame {
    Vec3 tangent, bitangent, axis;
    explicit Frame(const Vec3& a) : axis(a) {
        const double sign = std::copysign(1.0, a.z);
        const double p = -1.0 / (sign + a.z);
        const double q = a.x * a.y * p;
        tangent = {1.0 + sign * a.x * a.x * p, sign * q, -sign * a.x};
        bitangent = {q, sign + a.y * a.y * p, -a.y};
    }
    Vec3 toWorld(double x, double y, double z) const { return tangent * x + bitangent * y + axis * z; }
};

/// The spherical cap {ω : ω·axis ≥ cosHalfAngle} seen from one sample point.
/// cosHalfAngle = −1 is the whole sphere.
struct Cone {
    Vec3 axis{0, 0, 1};
    double cosHalfAngle = -1;
    double solidAngle() const { return 2 * M_PI * (1 - cosHalfAngle); }
};

/// The bounding cone of a sphere (centre, radius) seen from `point`: the
/// whole sphere of directions when the point is inside it. Every direction
/// outside the cone misses the sphere, so its contribution is known exactly.
inline Cone boundingCone(const Vec3& point, const Vec3& centre, double radius) {
    const Vec3 toCentre = centre - point;
    const double distance = length(toCentre);
    Cone cone;
    if (distance <= radius * (1 + 1e-9)) return cone;
    cone.axis = toCentre / distance;
    const double sinAlpha = radius / distance;
    cone.cosHalfAngle = std::sqrt(std::max(0.0, 1 - sinAlpha * sinAlpha));
    return cone;
}

/// Spherical Fibonacci points restricted to a cap: equal-area strata in
/// cos θ, golden-ratio azimuths (Marques et al. 2013, "Spherical Fibonacci
/// point sets for illumination integrals"). `azimuthOffset` (radians)
/// decorrelates neighbouring samples; every point carries the weight
/// solidAngle / count. Point n of count: deterministic, independent of threads.
inline Vec3 fibonacciDirection(const Cone& cone, const Frame& frame, std::uint32_t n, std::uint32_t count,
                               double azimuthOffset) {
    constexpr double kGoldenFraction = 0.6180339887498948482; // 1/φ
    const double z = 1 - (1 - cone.cosHalfAngle) * ((n + 0.5) / count);
    const double sinTheta = std::sqrt(std::max(0.0, 1 - z * z));
    double turns = n * kGoldenFraction;
    turns -= std::floor(turns);
    const double phi = 2 * M_PI * turns + azimuthOffset;
    return frame.toWorld(sinTheta * std::cos(phi), sinTheta * std::sin(phi), z);
}

/// A 32-bit integer hash (Wellons' lowbias32) for per-sample offsets.
inline std::uint32_t hash32(std::uint32_t x) {
    x ^= x >> 16;
    x *= 0x7feb352dU;
    x ^= x >> 15;
    x *= 0x846ca68bU;
    x ^= x >> 16;
    return x;
}

} // namespace haze::bake
