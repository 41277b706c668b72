#pragma once
/// \file math.h
/// Minimal vector and matrix types shared by every module (no third-party
/// types cross a public header). Column vectors; Mat3 is row-major storage.

#include <array>
#include <cmath>

namespace haze {

struct Vec3 {
    double x = 0, y = 0, z = 0;
    constexpr Vec3() = default;
    constexpr Vec3(double x_, double y_, double z_) : x(x_), y(y_), z(z_) {}
    constexpr double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
    constexpr double& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
    constexpr Vec3 operator+(const Vec3& o) const { return {x + o.x, y + o.y, z + o.z}; }
    constexpr Vec3 operator-(const Vec3& o) const { return {x - o.x, y - o.y, z - o.z}; }
    constexpr Vec3 operator-() const { return {-x, -y, -z}; }
    constexpr Vec3 operator*(double s) const { return {x * s, y * s, z * s}; }
    constexpr Vec3 operator/(double s) const { return {x / s, y / s, z / s}; }
    constexpr Vec3& operator+=(const Vec3& o) { x += o.x; y += o.y; z += o.z; return *this; }
    constexpr Vec3& operator-=(const Vec3& o) { x -= o.x; y -= o.y; z -= o.z; return *this; }
    constexpr Vec3& operator*=(double s) { x *= s; y *= s; z *= s; return *this; }
    constexpr bool operator==(const Vec3&) const = default;
};
constexpr Vec3 operator*(double s, const Vec3& v) { return v * s; }
constexpr double dot(const Vec3& a, const Vec3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
constexpr Vec3 cross(const Vec3& a, const Vec3& b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double length(const Vec3& v) { return std::sqrt(dot(v, v)); }
inline Vec3 normalize(const Vec3& v) { return v / length(v); }

/// 3×3 matrix, m[row][col]; `M * v` treats v as a column vector.
struct Mat3 {
    std::array<std::array<double, 3>, 3> m{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
    static constexpr Mat3 identity() { return Mat3{}; }
    constexpr Vec3 operator*(const Vec3& v) const {
        return {m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z,
                m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z,
                m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z};
    }
    constexpr Mat3 operator*(const Mat3& o) const {
        Mat3 r;
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j)
                r.m[i][j] = m[i][0] * o.m[0][j] + m[i][1] * o.m[1][j] + m[i][2] * o.m[2][j];
        return r;
    }
    constexpr Mat3 transposed() const {
        Mat3 r;
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) r.m[i][j] = m[j][i];
        return r;
    }
    constexpr bool operator==(const Mat3&) const = default;
};

/// Affine transform: p' = linear * p + translation. Used for node transforms
/// (`worldFromObject`) and rigid motions between bake pose and render pose.
struct Affine {
    Mat3 linear;
    Vec3 translation;
    constexpr Vec3 applyPoint(const Vec3& p) const { return linear * p + translation; }
    constexpr Vec3 applyVector(const Vec3& v) const { return linear * v; }
    constexpr Affine operator*(const Affine& o) const {
        return {linear * o.linear, linear * o.translation + translation};
    }
    constexpr bool operator==(const Affine&) const = default;
    /// Row-major 4×4 (last row 0 0 0 1), as stored in asset metadata.
    std::array<double, 16> toMatrix4() const {
        return {linear.m[0][0], linear.m[0][1], linear.m[0][2], translation.x,
                linear.m[1][0], linear.m[1][1], linear.m[1][2], translation.y,
                linear.m[2][0], linear.m[2][1], linear.m[2][2], translation.z,
                0, 0, 0, 1};
    }
    static Affine fromMatrix4(const std::array<double, 16>& a) {
        Affine t;
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) t.linear.m[i][j] = a[i * 4 + j];
            t.translation[i] = a[i * 4 + 3];
        }
        return t;
    }
};

/// General 3×3 inverse; throws nothing, returns false for a singular matrix.
bool invert(const Mat3& a, Mat3& inverse);
/// Inverse of an affine transform; returns false when singular.
bool invert(const Affine& a, Affine& inverse);

} // namespace haze
