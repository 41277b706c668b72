// SH rotation matrices by the Ivanic–Ruedenberg recurrence:
// J. Ivanic & K. Ruedenberg, "Rotation Matrices for Real Spherical Harmonics.
// Direct Determination by Recursion", J. Phys. Chem. 100 (1996) 6342, Tables
// 1–2, with the corrections in J. Phys. Chem. A 102 (1998) 9099.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <string>

#include "haze/format/error.h"
#include "haze/format/text.h"
#include "haze/format/sh.h"

namespace haze::sh {
namespace {

constexpr double kOrthonormalTolerance = 1e-6;

// Offset of band l in the concatenated storage: Σ_{k<l} (2k+1)².
constexpr size_t bandOffset(int l) { return static_cast<size_t>(l * (2 * l - 1) * (2 * l + 1) / 3); }

void validateRotation(const Mat3& r) {
    for (const auto& row : r.m)
        for (double v : row)
            if (!std::isfinite(v)) throw Error("sh::Rotation: matrix has a non-finite entry");
    double deviation = 0;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            double dotIJ = 0;
            for (int k = 0; k < 3; ++k) dotIJ += r.m[k][i] * r.m[k][j];
            deviation = std::max(deviation, std::abs(dotIJ - (i == j ? 1.0 : 0.0)));
        }
    if (deviation > kOrthonormalTolerance)
        throw Error("sh::Rotation: matrix is not orthonormal (max |R^T R - I| = " + formatNumber(deviation, 3) +
                    ", tolerance " + formatNumber(kOrthonormalTolerance, 3) + ")");
    const auto& m = r.m;
    const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                       m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                       m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if (det < 0)
        throw Error("sh::Rotation: matrix has determinant " + formatNumber(det, 3) +
                    " (a reflection, not a proper rotation)");
}

// Centred access M^l_{a,b}, a, b ∈ [−l, l], into the band storage.
class BandView {
public:
    BandView(const std::vector<double>& storage, int l) : mData(storage.data() + bandOffset(l)), mL(l) {}
    double operator()(int a, int b) const { return mData[(a + mL) * (2 * mL + 1) + (b + mL)]; }

private:
    const double* mData;
    int mL;
};

// The helper P of Ivanic & Ruedenberg 1996, Table 2 (1998 correction):
// combines band 1 (r1) and band l−1 (prev) for column b of band l.
double helperP(int i, int a, int b, int l, const BandView& r1, const BandView& prev) {
    if (b == l) return r1(i, 1) * prev(a, l - 1) - r1(i, -1) * prev(a, -l + 1);
    if (b == -l) return r1(i, 1) * prev(a, -l + 1) + r1(i, -1) * prev(a, l - 1);
    return r1(i, 0) * prev(a, b);
}

// M^l_{m,n} = u U + v V + w W (Ivanic & Ruedenberg 1996, eq. 8.1 and
// Table 1; the m < 0 case of V with the √(1 + δ) on the second term).
double bandElement(int l, int m, int n, const BandView& r1, const BandView& prev) {
    const int absM = std::abs(m);
    const double d = m == 0 ? 1.0 : 0.0;
    const double denominator = std::abs(n) == l ? 2.0 * l * (2.0 * l - 1) : double(l + n) * (l - n);
    double result = 0;
    if (absM < l) { // u = 0 when |m| = l
        const double u = std::sqrt(double(l + m) * (l - m) / denominator);
        result += u * helperP(0, m, n, l, r1, prev);
    }
    {
        const double v = 0.5 * std::sqrt((1 + d) * (l + absM - 1.0) * (l + absM) / denominator) * (1 - 2 * d);
        double bigV = 0;
        if (m == 0)
            bigV = helperP(1, 1, n, l, r1, prev) + helperP(-1, -1, n, l, r1, prev);
        else if (m > 0)
            bigV = helperP(1, m - 1, n, l, r1, prev) * std::sqrt(1.0 + (m == 1 ? 1.0 : 0.0)) -
                   (m == 1 ? 0.0 : helperP(-1, -m + 1, n, l, r1, prev));
        else
            bigV = (m == -1 ? 0.0 : helperP(1, m + 1, n, l, r1, prev)) +
                   helperP(-1, -m - 1, n, l, r1, prev) * std::sqrt(1.0 + (m == -1 ? 1.0 : 0.0));
        result += v * bigV;
    }
    if (m != 0 && absM < l - 1) { // w = 0 when m = 0 or |m| ≥ l − 1
        const double w = -0.5 * std::sqrt((l - absM - 1.0) * (l - absM) / denominator);
        const double bigW = m > 0 ? helperP(1, m + 1, n, l, r1, prev) + helperP(-1, -m - 1, n, l, r1, prev)
                                  : helperP(1, m - 1, n, l, r1, prev) - helperP(-1, -m + 1, n, l, r1, prev);
        result += w * bigW;
    }
    return result;
}

template <class T>
void applyImpl(int order, const std::vector<double>& matrices, const T* in, T* out) {
    // Copy each band first so that in == out works.
    std::array<double, 2 * kMaxOrder - 1> band;
    for (int l = 0; l < order; ++l) {
        const int size = 2 * l + 1;
        const double* mat = matrices.data() + bandOffset(l);
        for (int m = 0; m < size; ++m) band[static_cast<size_t>(m)] = in[l * l + m];
        for (int m = 0; m < size; ++m) {
            double sum = 0;
            for (int n = 0; n < size; ++n) sum += mat[m * size + n] * band[static_cast<size_t>(n)];
            out[l * l + m] = static_cast<T>(sum);
        }
    }
}

} // namespace

Rotation::Rotation(int order, const Mat3& rotation) : mOrder(order) {
    checkOrder(order, "sh::Rotation");
    validateRotation(rotation);
    mMatrices.assign(bandOffset(order), 0.0);
    mMatrices[0] = 1;
    if (order == 1) return;

    // Band 1. Our basis is (y_{1,−1}, y_{1,0}, y_{1,1}) = c·(−y, z, −x) = c·Pω
    // with P a signed permutation, so g = f∘R⁻¹ has band-1 coefficients
    // P R Pᵀ f: M[a][b] = s_a s_b R[axis_a][axis_b], axis = (y, z, x),
    // s = (−1, +1, −1). This is Ivanic & Ruedenberg's (y, z, x) permutation
    // with the Condon–Shortley signs; the recurrence preserves them because
    // every term of it keeps the parity of m + n.
    const auto& r = rotation.m;
    constexpr std::array<int, 3> kAxis{1, 2, 0};
    constexpr std::array<double, 3> kSign{-1, 1, -1};
    double* band1 = mMatrices.data() + bandOffset(1);
    for (size_t a = 0; a < 3; ++a)
        for (size_t b = 0; b < 3; ++b)
            band1[a * 3 + b] = kSign[a] * kSign[b] * r[static_cast<size_t>(kAxis[a])][static_cast<size_t>(kAxis[b])];

    const BandView r1(mMatrices, 1);
    for (int l = 2; l < order; ++l) {
        const BandView prev(mMatrices, l - 1);
        double* out = mMatrices.data() + bandOffset(l);
        for (int m = -l; m <= l; ++m)
            for (int n = -l; n <= l; ++n) out[(m + l) * (2 * l + 1) + (n + l)] = bandElement(l, m, n, r1, prev);
    }
}

void Rotation::apply(const double* in, double* out) const { applyImpl(mOrder, mMatrices, in, out); }

void Rotation::apply(const float* in, float* out) const { applyImpl(mOrder, mMatrices, in, out); }

std::span<const double> Rotation::bandMatrix(int l) const {
    if (l < 0 || l >= mOrder)
        throw Error("sh::Rotation::bandMatrix: band " + std::to_string(l) + " out of range 0.." +
                    std::to_string(mOrder - 1));
    return {mMatrices.data() + bandOffset(l), static_cast<size_t>((2 * l + 1) * (2 * l + 1))};
}

} // namespace haze::sh
