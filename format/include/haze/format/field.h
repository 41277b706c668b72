#pragma once
/// \file field.h
/// The in-memory field asset: a Source Radiance Field (SRF, RGB) or an
/// Object Occlusion Field (OOF, one channel), SH coefficients sampled on
/// concentric shells (format/SPEC.md §4).

#include <array>
#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "haze/format/math.h"
#include "haze/format/proxy.h"

namespace haze {

enum class FieldKind {
    SourceRadiance,  ///< SRF: attenuated radiance arriving from a light, RGB.
    ObjectOcclusion, ///< OOF: binary visibility of one object, one channel.
};
/// "srf" / "oof" (the `haze:kind` metadata value and the file suffix).
std::string_view toString(FieldKind kind);
/// Parses "srf" / "oof"; throws haze::Error naming `context` otherwise.
FieldKind parseFieldKind(std::string_view text, const std::string& context);

/// Layout limits of format/SPEC.md §9 (checked by ShellLayout::check and
/// validate()); they bound memory and keep every index in 32 bits.
constexpr int kMinShells = 2, kMaxShells = 1024;
constexpr int kMaxTheta = 1024, kMaxPhi = 2048;
/// Largest number of floats (samples × channels × coefficients) in one field.
constexpr std::uint64_t kMaxFieldFloats = std::uint64_t(1) << 31;

/// The sampling layout, in the field frame: the world frame of the bake pose
/// (format/SPEC.md §4). Lengths in metres, angles in radians.
///
/// Shell radii are geometric between rMin and rMax:
///   r_i = rMin · (rMax/rMin)^(i/(nShells−1));
/// directions are cell-centred latitude–longitude with polar axis +Y:
///   θ_j = (j + ½)·π/nTheta, φ_k = (k + ½)·2π/nPhi (from +Z toward +X),
///   dir = (sin θ sin φ, cos θ, sin θ cos φ);
/// sample (i, j, k) sits at centre + r_i · dir(θ_j, φ_k).
struct ShellLayout {
    Vec3 centre;
    double boundingRadius = 0; ///< radius of the object's bounding sphere about centre
    int nShells = 0, nTheta = 0, nPhi = 0;
    double rMin = 0, rMax = 0;

    double shellRadius(int i) const;
    Vec3 direction(int j, int k) const;
    Vec3 samplePosition(int i, int j, int k) const;
    std::size_t sampleCount() const { return std::size_t(nShells) * nTheta * nPhi; }
    std::size_t sampleIndex(int i, int j, int k) const {
        return (std::size_t(i) * nTheta + j) * nPhi + k;
    }
    /// Throws haze::Error (prefixed by `context`) for non-positive counts,
    /// nShells < 2, rMin ≤ 0, rMax ≤ rMin, non-finite numbers, or counts
    /// above the limits of format/SPEC.md.
    void check(const std::string& context) const;
};

/// Far-field model of an OOF beyond rMax (format/SPEC.md §5).
enum class FarField {
    None, ///< unoccluded: O = 1 (coefficient 0 = √(4π), the rest 0)
    Cap,  ///< the object seen as a sphere of radius farFieldRadius about centre
};

/// A metadata value whose key this build does not interpret; kept so that
/// unknown keys survive a read–write round trip.
using MetadataValue = std::variant<bool, std::int32_t, std::int64_t, float, double, std::string, Vec3>;

/// Provenance and bake parameters recorded in every asset.
struct FieldMetadata {
    std::string generator;         ///< e.g. "haze-bake 0.1.0"
    std::string sourceFile;        ///< scene path as given to the baker
    std::string nodeName;          ///< object name (unique in the scene)
    std::string sourceMeshHash;    ///< content hash of the object's mesh (hex)
    std::string bakeParametersHash;///< hash of the canonical bake parameters (hex)
    std::string bakeParametersJson;///< the bake parameters, canonical JSON
    Affine worldFromObject;        ///< the object's node transform at bake time
    double sigmaT = 0;             ///< extinction the SRF was baked with (1/m); 0 for OOFs
    std::int64_t raysPerSample = 0;
    double projectionNoise = 0;    ///< estimated RMS projection noise / DC (dimensionless)
    FarField farField = FarField::None;
    double farFieldRadius = 0;     ///< metres, when farField == Cap
    /// ε of error-bounded quantisation (`haze:quantization_tolerance`,
    /// format/SPEC.md §6.7): every coefficient is within ε·D of the
    /// unquantised bake, D = mean |DC| of its shell and channel. 0: the
    /// values are as baked (float32) or only half-rounded (float16).
    double quantizationTolerance = 0;
    /// An SRF of one emission colour (`haze:srf_colour`, format 2.0, SPEC
    /// §6.8): every coefficient of channel c is exactly colour[c] · s in float32
    /// (one rounding) for one scalar field s, the channel whose colour is 1;
    /// colour components are finite, ≥ 0, the largest exactly 1. The writer
    /// then stores s once instead of three channels. validate() checks it.
    std::optional<std::array<float, 3>> srfColour;
    /// The light's shape (`haze:light_proxy`, SRFs, format 1.1 / 2.1, SPEC
    /// §6.9), or why it has none; absent: not recorded (a 1.0 / 2.0 file).
    std::optional<LightProxy> lightProxy;
    /// The occluder's convex pieces (`haze:occluder_proxy`, OOFs, 1.1, SPEC
    /// §6.9), or why it has none; absent: not recorded.
    std::optional<OccluderProxy> occluderProxy;
    std::map<std::string, MetadataValue> extra; ///< unknown keys, kept verbatim
};

/// One field asset in memory. Coefficients are stored sample-major:
/// coefficients[(sampleIndex · channels + c) · N + n], float32, with
/// N = shOrder², channels = 3 (SRF: linear RGB radiance, W/(m²·sr) per
/// unit emission) or 1 (OOF: visibility).
struct Field {
    FieldKind kind = FieldKind::ObjectOcclusion;
    int shOrder = 4;
    ShellLayout layout;
    FieldMetadata metadata;
    std::vector<float> coefficients;

    int channelCount() const { return kind == FieldKind::SourceRadiance ? 3 : 1; }
    int coefficientCount() const { return shOrder * shOrder; }
    /// Floats per sample: channelCount() · coefficientCount().
    int sampleStride() const { return channelCount() * coefficientCount(); }
    /// Allocates zeroed coefficients for the layout.
    void allocate();
    float* sample(int i, int j, int k) { return coefficients.data() + layout.sampleIndex(i, j, k) * sampleStride(); }
    const float* sample(int i, int j, int k) const {
        return coefficients.data() + layout.sampleIndex(i, j, k) * sampleStride();
    }

    /// Where a point lies relative to the shells.
    enum class Region { InsideRMin, Shells, OutsideRMax };

    /// Interpolated coefficients at `point` (field frame), written to
    /// out[0 .. sampleStride()). Trilinear in (log r, θ, φ) between the 8
    /// nearest samples; φ wraps; θ clamps to the first/last row; inside rMin
    /// the value clamps to shell 0; beyond rMax an SRF is 0 and an OOF follows
    /// its far-field model. Returns the region. Thread-safe, no allocation.
    Region evaluate(const Vec3& point, float* out) const;
};

/// The channel whose haze:srf_colour component is 1 (the stored scalar
/// field of a scalar SRF, SPEC §6.8); 3 when none is (validate() refuses that).
inline int srfColourReference(const std::array<float, 3>& colour) {
    return colour[0] == 1.f ? 0 : colour[1] == 1.f ? 1 : colour[2] == 1.f ? 2 : 3;
}

/// One problem found by validate().
struct ValidationIssue {
    std::string where;   ///< e.g. "metadata haze:r_min", "grid sh_03", "sample (3,4,5) channel 1"
    std::string message;
};

/// Checks a field: layout numbers, SH order, coefficient count against the
/// layout, finite coefficients, required metadata. Empty when valid. Never throws.
std::vector<ValidationIssue> validate(const Field& field);

} // namespace haze
