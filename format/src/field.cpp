// The field model: sampling layout, interpolation (format/SPEC.md §5) and
// validation (§7). No I/O here; field_io.cpp owns the OpenVDB files.
#include "haze/format/field.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>

#include "haze/format/error.h"
#include "haze/format/scalar_srf.h"
#include "haze/format/sh.h"
#include "metadata_keys.h"

namespace haze {
namespace {

constexpr double kPi = std::numbers::pi;
/// The unoccluded OOF: O(ω) = 1 projects to √(4π) on y0 and 0 elsewhere.
constexpr double kSqrt4Pi = sh::kSqrt4Pi;
/// Largest floats per sample: RGB × kMaxOrder².
constexpr int kMaxStride = 3 * sh::kMaxOrder * sh::kMaxOrder;
/// Interpolation fractions this close to a lattice point snap onto it, so that
/// evaluating at a sample position (whose angles carry ~1e-15 rounding) returns
/// the stored floats bit for bit instead of mixing in 1e-15 of a neighbour.
constexpr double kSnap = 1e-9;
/// Relative tolerance on the radius: a point on the first or last shell, up to
/// rounding of |p − c|, belongs to the shells (SPEC §5.2).
constexpr double kRadiusTolerance = 1e-12;

bool finite(const Vec3& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

/// Splits a continuous index into a lower lattice index and a fraction, snapping
/// fractions within kSnap of a lattice point.
void split(double t, int& lower, double& fraction) {
    double f = std::floor(t);
    double frac = t - f;
    if (frac < kSnap) {
        frac = 0;
    } else if (frac > 1 - kSnap) {
        frac = 0;
        f += 1;
    }
    lower = static_cast<int>(f);
    fraction = frac;
}

/// Coefficients of the far-field cap model (SPEC §5.3): the occluder as a
/// sphere of radius `radius` seen from distance r, i.e. O(ω) = 1 − [ω·a ≥ cos α]
/// with a toward the centre and sin α = radius/r. The cap indicator has the
/// Funk–Hecke eigenvalues λ_0 = 2π(1 − cos α) and, for l ≥ 1,
/// λ_l = 2π ∫_{cos α}^{1} P_l = 2π (P_{l−1}(cos α) − P_{l+1}(cos α)) / (2l+1).
/// Computed inline (not via sh::capKernel) to keep evaluate() allocation-free.
void farFieldCap(int order, const Vec3& axis, double sinAlpha, double* out) {
    const double x = std::sqrt(std::max(0.0, 1 - sinAlpha * sinAlpha));
    double legendre[sh::kMaxOrder + 2];
    legendre[0] = 1;
    legendre[1] = x;
    for (int l = 1; l <= order; ++l) legendre[l + 1] = ((2 * l + 1) * x * legendre[l] - l * legendre[l - 1]) / (l + 1);
    double y[sh::kMaxOrder * sh::kMaxOrder];
    sh::evaluateBasis(order, axis.x, axis.y, axis.z, y);
    for (int l = 0; l < order; ++l) {
        const double lambda =
            l == 0 ? 2 * kPi * (1 - x) : 2 * kPi * (legendre[l - 1] - legendre[l + 1]) / (2 * l + 1);
        for (int m = -l; m <= l; ++m) {
            const int i = l * (l + 1) + m;
            out[i] = -lambda * y[i];
        }
    }
    out[0] += kSqrt4Pi;
}

} // namespace

std::string_view toString(FieldKind kind) { return kind == FieldKind::SourceRadiance ? "srf" : "oof"; }

FieldKind parseFieldKind(std::string_view text, const std::string& context) {
    if (text == "srf") return FieldKind::SourceRadiance;
    if (text == "oof") return FieldKind::ObjectOcclusion;
    throw Error(context + ": unknown field kind \"" + std::string(text) + "\" (expected \"srf\" or \"oof\")");
}

double ShellLayout::shellRadius(int i) const {
    if (i <= 0) return rMin;
    if (i >= nShells - 1) return rMax; // exact end points, no pow() rounding
    return rMin * std::pow(rMax / rMin, double(i) / double(nShells - 1));
}

Vec3 ShellLayout::direction(int j, int k) const {
    const double theta = (j + 0.5) * kPi / nTheta;
    const double phi = (k + 0.5) * 2 * kPi / nPhi;
    const double s = std::sin(theta);
    return {s * std::sin(phi), std::cos(theta), s * std::cos(phi)};
}

Vec3 ShellLayout::samplePosition(int i, int j, int k) const { return centre + direction(j, k) * shellRadius(i); }

void ShellLayout::check(const std::string& context) const {
    auto fail = [&](const std::string& what) { throw Error(context + ": " + what); };
    if (nShells < kMinShells || nShells > kMaxShells)
        fail("n_shells = " + std::to_string(nShells) + " outside [" + std::to_string(kMinShells) + ", " +
             std::to_string(kMaxShells) + "]");
    if (nTheta < 1 || nTheta > kMaxTheta)
        fail("n_theta = " + std::to_string(nTheta) + " outside [1, " + std::to_string(kMaxTheta) + "]");
    if (nPhi < 1 || nPhi > kMaxPhi)
        fail("n_phi = " + std::to_string(nPhi) + " outside [1, " + std::to_string(kMaxPhi) + "]");
    if (!finite(centre)) fail("centre is not finite");
    if (!std::isfinite(boundingRadius) || boundingRadius < 0)
        fail("bounding_radius = " + std::to_string(boundingRadius) + " is not a finite number ≥ 0");
    if (!std::isfinite(rMin) || !(rMin > 0)) fail("r_min = " + std::to_string(rMin) + " is not finite and > 0");
    if (!std::isfinite(rMax) || !(rMax > rMin))
        fail("r_max = " + std::to_string(rMax) + " is not finite and > r_min = " + std::to_string(rMin));
    if (sampleCount() > kMaxFieldFloats)
        fail(std::to_string(sampleCount()) + " samples exceed the limit of " + std::to_string(kMaxFieldFloats));
}

void Field::allocate() { coefficients.assign(layout.sampleCount() * std::size_t(sampleStride()), 0.0f); }

Field::Region Field::evaluate(const Vec3& point, float* out) const {
    const int stride = sampleStride();
    if (stride > kMaxStride || shOrder < 1)
        throw Error("Field::evaluate: SH order " + std::to_string(shOrder) + " outside [1, 8]");
    const ShellLayout& g = layout;
    const Vec3 d = point - g.centre;
    const double r = length(d);

    if (r > g.rMax * (1 + kRadiusTolerance)) {
        std::fill(out, out + stride, 0.0f);
        if (kind == FieldKind::ObjectOcclusion) {
            if (metadata.farField == FarField::Cap) {
                double cap[sh::kMaxOrder * sh::kMaxOrder];
                farFieldCap(shOrder, -d / r, std::min(1.0, metadata.farFieldRadius / r), cap);
                for (int n = 0; n < stride; ++n) out[n] = static_cast<float>(cap[n]);
            } else {
                out[0] = static_cast<float>(kSqrt4Pi);
            }
        }
        return Region::OutsideRMax;
    }

    const Region region = r < g.rMin * (1 - kRadiusTolerance) ? Region::InsideRMin : Region::Shells;
    // The centre itself has no direction; any is as good, take the +Y pole.
    // atan2 keeps θ accurate near the poles where acos(y/r) loses half its digits.
    const double theta = r > 0 ? std::atan2(std::hypot(d.x, d.z), d.y) : 0.0;
    double phi = r > 0 ? std::atan2(d.x, d.z) : 0.0;
    if (phi < 0) phi += 2 * kPi;

    const double s = region == Region::InsideRMin || r <= g.rMin
                         ? 0.0
                         : std::clamp((g.nShells - 1) * std::log(r / g.rMin) / std::log(g.rMax / g.rMin), 0.0,
                                      double(g.nShells - 1));
    const double u = std::clamp(theta * g.nTheta / kPi - 0.5, 0.0, double(g.nTheta - 1));
    const double v = phi * g.nPhi / (2 * kPi) - 0.5;

    int i0, j0, k0;
    double fs, fu, fv;
    split(s, i0, fs);
    split(u, j0, fu);
    split(v, k0, fv);
    const int i1 = std::min(i0 + 1, g.nShells - 1);
    const int j1 = std::min(j0 + 1, g.nTheta - 1);
    k0 = ((k0 % g.nPhi) + g.nPhi) % g.nPhi; // φ wraps: v ∈ [−½, nPhi − ½)
    const int k1 = (k0 + 1) % g.nPhi;

    double acc[kMaxStride];
    std::fill(acc, acc + stride, 0.0);
    const int is[2] = {i0, i1}, js[2] = {j0, j1}, ks[2] = {k0, k1};
    const double ws[2] = {1 - fs, fs}, wu[2] = {1 - fu, fu}, wv[2] = {1 - fv, fv};
    for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b)
            for (int c = 0; c < 2; ++c) {
                const double w = ws[a] * wu[b] * wv[c];
                if (w == 0) continue;
                const float* src = sample(is[a], js[b], ks[c]);
                for (int n = 0; n < stride; ++n) acc[n] += w * src[n];
            }
    for (int n = 0; n < stride; ++n) out[n] = static_cast<float>(acc[n]);
    return region;
}

std::vector<ValidationIssue> validate(const Field& field) {
    std::vector<ValidationIssue> issues;
    auto add = [&](std::string where, std::string message) {
        issues.push_back({std::move(where), std::move(message)});
    };

    bool layoutOk = true;
    try {
        field.layout.check("layout");
    } catch (const Error& e) {
        layoutOk = false;
        add("layout", e.what());
    }
    const bool orderOk = field.shOrder >= 1 && field.shOrder <= sh::kMaxOrder;
    if (!orderOk)
        add("metadata haze:sh_order",
            "SH order " + std::to_string(field.shOrder) + " outside [1, " + std::to_string(sh::kMaxOrder) + "]");
    if (layoutOk && orderOk) {
        const std::uint64_t expected = std::uint64_t(field.layout.sampleCount()) * field.sampleStride();
        if (expected > kMaxFieldFloats) {
            add("layout", std::to_string(expected) + " coefficients exceed the limit of " +
                              std::to_string(kMaxFieldFloats));
        } else if (field.coefficients.size() != expected) {
            add("coefficients", "holds " + std::to_string(field.coefficients.size()) + " floats, layout needs " +
                                    std::to_string(expected) + " (" + std::to_string(field.layout.sampleCount()) +
                                    " samples × " + std::to_string(field.sampleStride()) + ")");
        } else {
            // Report the first few bad samples by lattice index and channel,
            // then a total, so a broken bake is diagnosable but the list stays short.
            constexpr std::size_t kMaxReported = 5;
            std::size_t bad = 0;
            const int stride = field.sampleStride(), nCoeff = field.coefficientCount();
            const ShellLayout& g = field.layout;
            for (std::size_t idx = 0; idx < field.coefficients.size(); ++idx) {
                const float value = field.coefficients[idx];
                if (std::isfinite(value)) continue;
                if (bad++ >= kMaxReported) continue;
                const std::size_t sampleIdx = idx / stride;
                const int within = int(idx % stride);
                const int k = int(sampleIdx % g.nPhi);
                const int j = int(sampleIdx / g.nPhi % g.nTheta);
                const int i = int(sampleIdx / g.nPhi / g.nTheta);
                std::ostringstream where;
                where << "sample (" << i << "," << j << "," << k << ") channel " << within / nCoeff
                      << " coefficient " << within % nCoeff;
                add(where.str(), std::string("non-finite coefficient (") + (std::isnan(value) ? "NaN" : "inf") + ")");
            }
            if (bad > kMaxReported)
                add("coefficients", std::to_string(bad) + " non-finite coefficients in total");
        }
    }

    // Every metadata key's own rule, from the key table (format/SPEC.md §7).
    for (const detail::MetadataKey& key : detail::metadataKeys())
        if (key.check) key.check(field, issues);
    // The one-colour rule needs the coefficients (SPEC §6.8).
    const std::optional<std::array<float, 3>>& colour = field.metadata.srfColour;
    if (colour && field.kind == FieldKind::SourceRadiance && validSrfColour(*colour) &&
        field.coefficients.size() == std::size_t(field.layout.sampleCount()) * std::size_t(field.sampleStride())) {
        if (const std::size_t mismatches = srfColourMismatches(field, *colour); mismatches > 0)
            add("metadata haze:srf_colour", std::to_string(mismatches) +
                                                " coefficients are not the colour times the scalar field (channel " +
                                                std::to_string(srfColourReference(*colour)) + ")");
    }
    return issues;
}

} // namespace haze
