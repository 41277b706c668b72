#pragma once
/// \file field_evaluator.h
/// The fields method's per-point evaluation, for any runtime that reads the
/// assets: the fields of one scene placed in the render frame, interpolated
/// (format/SPEC.md §5), rotated where an object moved since its bake,
/// multiplied and integrated against a zonal kernel: the in-scatter of the
/// paper's eq. (1) as SH triple products (Zhou et al. 2005).
///
/// Field::evaluate() (field.h) is the normative scalar reference in double
/// precision; this is its batched single-precision form, 16 points per SIMD
/// pass at the ISA level isa.h picks, and the tests bound the difference.
///
/// Frames: points, directions and poses are in the render frame (the world
/// frame now); each field lives in the world frame of its bake pose
/// (haze:world_from_object), and M = worldFromObject_now · worldFromObject_bake⁻¹
/// maps one to the other (rigid motions only).

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "haze/format/field.h"
#include "haze/format/math.h"

namespace haze {

/// Bounds of an object in the render frame, for the occluder culling: a box
/// and a sphere that both contain it.
struct ObjectBounds {
    Vec3 boxMin, boxMax;
    Vec3 sphereCentre;
    double sphereRadius = 0;
};

/// The bounds of a point set (e.g. an object's world-space vertices): its
/// box widened by a float-rounding margin and the sphere about the box's
/// centre through the farthest point, widened the same way.
ObjectBounds boundsOfPoints(const std::vector<Vec3>& points);

/// How the in-scatter of each light is evaluated (docs/method.md §4).
enum class InScatterMethod {
    /// Where a light has a proxy (format/SPEC.md §6.9): σs·U·R, with U the
    /// unoccluded in-scatter from the exact phase lobe over the proxy and the
    /// field's DC term, U_c = √(4π)·S_c,00·I/Ω (light_integral.h), and R the
    /// light-weighted visible fraction from the fields,
    /// R_c = clamp(Σ_i S_c,i V_i / (√(4π)·S_c,00), 0, 1), V the product of the
    /// other objects' OOFs (the ratio estimator of Heitz et al. 2018 with the
    /// fields supplying the ratio). Lights without a proxy, and every light
    /// when |g| > lobe::kMaxTableG, use PlainSh.
    ///
    /// Occluder proxies (format/SPEC.md §6.9, occluder_clip.h), unless the
    /// call turns them off: for a light with a polygon proxy, the objects
    /// with an occluder proxy whose OOF applies at x are clipped out of the
    /// light exactly instead, U_c·I_vis/I with I_vis = lobe::visibleLobe over
    /// their silhouettes from x, and V is the product of the other objects'
    /// OOFs only (each occluder counted once). Sphere light proxies keep the
    /// SH ratio for every occluder.
    Proxy,
    /// The paper's plain product ∫ S·ΠO·ρ_g dω (SH triple products) for
    /// every light.
    PlainSh,
};

/// The views of a batch of points: unit view directions (camera → point)
/// and their phase coefficients (phaseCoefficients(direction, g), N floats
/// each); point p has view viewOf[p] (viewOf empty: view p).
struct PointViews {
    const Vec3* directions = nullptr;
    const float* phase = nullptr;
    const int* viewOf = nullptr;
};

/// The fields of a scene in the render frame, evaluated in batches.
///
/// Each light's own OOF is not applied to its own SRF (its self-occlusion is
/// inside the SRF). Several OOFs are multiplied pairwise with truncation to
/// N = L² after each factor (Zhou et al. 2005), in object order. Objects
/// whose OOF is identically 1 at x (beyond rMax without a far-field model)
/// cost nothing, and so do objects that cannot lie between x and any light
/// whose SRF reaches x (bounds separated from the hull of x and the light,
/// disjoint cones of directions toward their bounding spheres, or wholly
/// beyond the light): there O = 1 wherever S ≠ 0, so skipping them is exact,
/// and it drops the darkening the paper's plain product gives an object
/// behind a light. Each light sees the product of the other objects' OOFs,
/// formed as prefix × suffix products of the lights' OOFs (O(m) products for
/// m lights). An SRF whose channels are one colour times one field
/// (haze:srf_colour, or an RGB SRF that is so to float rounding) is
/// interpolated once.
///
/// After construction every const member is thread-safe; the per-point
/// functions take a caller-owned Scratch (one per thread) and never allocate.
class FieldEvaluator {
    struct Impl;
    struct LaneBlock;   // the stages of one 16-point pass
    struct LobeContext; // the proxy method's tables and views

public:
    /// One object of the scene.
    struct Object {
        std::string name;         ///< unique; named in messages
        Field oof;                ///< its OOF (every object occludes)
        std::string oofLabel;     ///< where the OOF came from (a path), for messages
        std::optional<Field> srf; ///< its SRF, when it is a light
        std::string srfLabel;
        Affine worldFromObject;   ///< the object's pose in the render frame now
        /// Its bounds in the render frame now; default: the sphere of the
        /// OOF's layout (centre, boundingRadius) moved to the render pose.
        std::optional<ObjectBounds> bounds;
    };

    /// Takes the fields over. Throws haze::Error naming the label and the
    /// object for an invalid field (validate()), a singular bake transform,
    /// a non-rigid motion, a wrong kind, or mixed SH orders:
    ///   `<label>: object "X" moved non-rigidly since the bake (scale/shear); rebake it`
    ///   `<label>: SH order L = 4 differs from <label> (L = 3); bake every asset with one order`
    explicit FieldEvaluator(std::vector<Object> objects);
    FieldEvaluator(FieldEvaluator&&) noexcept;
    FieldEvaluator& operator=(FieldEvaluator&&) noexcept;
    ~FieldEvaluator();

    int order() const;
    int coefficientCount() const { return order() * order(); }
    int objectCount() const;
    /// Number of lights (objects with an SRF).
    int lightCount() const;
    /// Bytes of coefficients held (the fields plus the scalar copies of
    /// one-colour RGB SRFs).
    std::uint64_t coefficientBytes() const;

    /// The support of every SRF in the render frame: centre and rMax (an SRF
    /// is 0 beyond rMax), in object order.
    struct Support {
        Vec3 centre;
        double radius;
    };
    std::vector<Support> lightSupports() const;

    /// Per-thread work space for the functions below (allocates once).
    class Scratch {
    public:
        explicit Scratch(const FieldEvaluator& evaluator);
        ~Scratch();
        Scratch(Scratch&&) noexcept;
        Scratch& operator=(Scratch&&) noexcept;

    private:
        friend class FieldEvaluator;
        friend struct FieldEvaluator::LaneBlock;
        struct Data;
        std::unique_ptr<Data> mData;
    };

    /// ∫ Σ_lights S(x, ω) · Π_objects O(x, ω) · k(ω) dω for a kernel k given
    /// by its N SH coefficients (render frame); `excludeObject` (an object
    /// index, or −1) drops that object's OOF and, if it is a light, its SRF.
    /// May be slightly negative from SH ringing; callers clamp.
    Vec3 integrate(const Vec3& x, const float* kernel, int excludeObject, Scratch& scratch) const;

    /// integrate() at many points: out[p] = integrate(points[p], kernels +
    /// p·kernelStride, excludeObject, scratch) for p < count (kernelStride 0:
    /// one kernel for every point; with `kernelOf`, point p's kernel is
    /// kernels + kernelOf[p]·kernelStride). Single precision, 16 points per
    /// SIMD pass; integrate() is this with count 1, so the two agree exactly
    /// and a point's result never depends on the other points of the call.
    void integrateMany(const Vec3* points, int count, const float* kernels, int kernelStride, int excludeObject,
                       Scratch& scratch, Vec3* out, const int* kernelOf = nullptr) const;

    /// Henyey–Greenstein phase coefficients for view direction v (unit,
    /// camera → x): ρ_lm = g^l · y_lm(v) (HG is zonal about v), N floats.
    void phaseCoefficients(const Vec3& viewDirection, double g, float* out) const;
    /// Clamped-cosine coefficients of max(0, ω·n) about the unit normal n.
    void cosineCoefficients(const Vec3& normal, float* out) const;

    /// The in-scattered radiance L_in(x, v) = σs · Σ_lights ∫ S·ΠO·ρ_g(ω·v) dω
    /// (the inner integral of the paper's eq. (1)) by `method`, clamped at 0,
    /// at `count` points with their views. Single precision, 16 points per
    /// SIMD pass; a point's result does not depend on the other points.
    /// useOccluderProxies false: every occluder through the SH ratio (the
    /// proxy method without occluder clipping, for comparison).
    void inScatteringMany(const Vec3* points, int count, const PointViews& views, double sigmaS, double g,
                          InScatterMethod method, Scratch& scratch, Vec3* out,
                          bool useOccluderProxies = true) const;
    /// inScatteringMany with one view direction per point (computes their phase coefficients).
    void inScatteringMany(const Vec3* points, const Vec3* viewDirections, int count, double sigmaS, double g,
                          Scratch& scratch, Vec3* out, InScatterMethod method = InScatterMethod::Proxy) const;
    /// One point of inScatteringMany (allocates its scratch).
    Vec3 inScattering(const Vec3& x, const Vec3& viewDirection, double sigmaS, double g,
                      InScatterMethod method = InScatterMethod::Proxy) const;

    /// Per light, in object order: its name and how InScatterMethod::Proxy
    /// evaluates it ("light proxy polygons (…)", "sphere (…)", or why it uses
    /// the plain product: "no light proxy recorded", "no proxy fits: …",
    /// "the pose scales non-uniformly: a sphere proxy cannot follow it").
    struct LightNote {
        std::string object;
        bool usesProxy = false;
        std::string text;
    };
    std::vector<LightNote> lightNotes() const;
    /// Irradiance ∫ L(x, ω) max(0, ω·n) dω from the fields, excluding
    /// `excludeObject` as in integrate(), clamped at 0 (allocates its scratch).
    Vec3 irradiance(const Vec3& x, const Vec3& normal, int excludeObject) const;
    /// Surface irradiance at `count` points with unit normals (render
    /// frame), excluding `excludeObject` as in integrate(); `cosineKernels`:
    /// cosineCoefficients(normals[p]) at kernelStride·p (N floats each).
    /// useOccluderProxies false: integrateMany with those kernels (the SH
    /// irradiance of every light). True: a light with a polygon proxy gives
    /// E_c = (√(4π)·S_c,00/Ω)·E_vis·R_c, the field's mean radiance over the
    /// proxy's solid angle Ω times Lambert's irradiance of the proxy clipped
    /// by the occluder proxies that apply at x (lobe::visibleIrradiance),
    /// times the SH ratio R_c of the OOFs of the objects without one (as in
    /// InScatterMethod::Proxy); other lights the SH irradiance. Not clamped
    /// (SH ringing may leave it slightly negative); never allocates after
    /// the scratch's first use.
    void irradianceMany(const Vec3* points, const Vec3* normals, int count, const float* cosineKernels,
                        int kernelStride, int excludeObject, bool useOccluderProxies, Scratch& scratch,
                        Vec3* out) const;

private:
    void evaluateBlocks(const Vec3* points, int count, const float* kernels, int kernelStride, const int* kernelOf,
                        int excludeObject, const LobeContext* lobe, Scratch& scratch, Vec3* out,
                        bool useOccluderProxies = false) const;
    std::unique_ptr<Impl> mImpl;
};

} // namespace haze
