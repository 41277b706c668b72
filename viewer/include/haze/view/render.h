#pragma once
/// \file render.h
/// The two renderers of `haze-view render`:
///
/// - the **fields** method (docs/method.md §4, the paper's sample planes): the
///   airlight of paper eq. (1) integrated over view-aligned planes whose
///   lattice points read every Source Radiance Field (SRF) and Object
///   Occlusion Field (OOF) and combine them with the Henyey–Greenstein phase
///   function by SH triple products (Zhou et al. 2005);
/// - the **reference** method (docs/method.md §5): Monte Carlo single scattering
///   with Embree, the ground truth the fields method is measured against.
///
/// Both produce the same layers (all linear RGB radiance, W/(m²·sr) per unit
/// emission): `airlight` (the integral term of docs/method.md §2), `surface`
/// (e^(−σt·t_hit)·L_surf, including visible emitters), `combined` (their sum)
/// and `depth` (one channel: distance in metres from the camera along the
/// pixel's ray to the first surface, +inf where the ray leaves the scene).
///
/// Pixels are point-sampled at their centres (no anti-aliasing), so that the
/// two methods see exactly the same primary ray per pixel and can be compared
/// pixel for pixel.
///
/// Frames: everything is in the world frame of the scene as loaded (the
/// render pose). A field asset lives in the world frame of its bake pose;
/// FieldSet maps between the two (rigid motions only).

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "haze/format/field.h"
#include "haze/format/field_evaluator.h"
#include "haze/format/math.h"
#include "haze/format/sh.h"
#include "haze/scene/scene.h"
#include "haze/view/image.h"

namespace haze::view {

enum class RenderMethod { Fields, Reference };

/// The homogeneous medium of docs/method.md §2.
struct Medium {
    double sigmaT = 0.1; ///< extinction σt (1/m), ≥ 0
    double sigmaS = 0.1; ///< scattering σs (1/m), 0 ≤ σs ≤ σt
    double g = 0.0;      ///< Henyey–Greenstein asymmetry, −1 < g < 1 (g > 0: forward)
};

struct RenderSettings {
    RenderMethod method = RenderMethod::Fields;
    /// Overrides of the scene's `extras.haze.medium`; unset members fall back
    /// to the scene, then to Medium's defaults (σs defaults to σt: albedo 1).
    std::optional<double> sigmaT, sigmaS, g;
    int width = 640, height = 480;
    /// Camera by name, or by index ("0", "1", ...); empty: the first camera.
    std::string camera;

    // Fields method.
    int planes = 64;                       ///< number of sample planes (≥ 1)
    int latticeWidth = 128, latticeHeight = 128; ///< lattice per plane; capped at the image size
    /// A light baked with another σt is an error, or only a warning when set.
    bool allowSigmaMismatch = false;
    std::uint64_t maxMemoryBytes = 0;      ///< fields: budget for the loaded assets (0: half the physical memory)
    /// Fields: surface irradiance is evaluated at every N-th pixel in x and y
    /// (the nodes) and interpolated bilinearly where a pixel and its four
    /// nodes lie on one smooth piece of one object; elsewhere (silhouettes,
    /// creases, steps) it is evaluated at the pixel itself. 0: the lattice
    /// spacing (image size / lattice size); 1: every pixel.
    int surfaceSpacing = 0;
    /// Fields: how each light's in-scatter is evaluated (field_evaluator.h):
    /// Proxy (the default: the exact lobe over the light's proxy times the
    /// fields' shadow ratio, the plain product for lights without a proxy)
    /// or PlainSh (the paper's triple product for every light).
    InScatterMethod inScatter = InScatterMethod::Proxy;
    /// Fields, proxy method: objects with an occluder proxy clip the polygon
    /// lights exactly, for the airlight and the surfaces' irradiance
    /// (FieldEvaluator::irradianceMany); false: every occluder through the
    /// fields' SH ratio and surfaces by the SH irradiance (for comparison).
    bool useOccluderProxies = true;

    // Reference method.
    int spp = 64;          ///< samples per pixel (≥ 1)
    std::uint64_t seed = 0;

    /// Worker threads; 0: the CPUs this process may use (haze::availableCpus:
    /// affinity mask and cgroup quota). The image does not depend on this
    /// number (bit for bit).
    int threads = 0;
};

/// Caller-supplied sinks. `progress(stage, fraction)` is called on the thread
/// that called render(), with fraction in [0, 1]; `log` receives warnings.
struct RenderCallbacks {
    std::function<void(const std::string& stage, double fraction)> progress;
    std::function<void(const std::string& message)> log;
};

/// The medium of a render: settings override the scene's medium, which
/// overrides Medium's defaults. Throws haze::Error (naming the scene) for
/// σt < 0, σs < 0, σs > σt, |g| ≥ 1 or non-finite values.
Medium resolveMedium(const scene::Scene& scene, const RenderSettings& settings);

/// The camera chosen by `selector` (a name, or a decimal index; empty: the
/// first). Throws haze::Error
/// `<scene>: no camera (the scene has no perspective camera; pass one in the glTF)`
/// when the scene has none, or naming the selector when it matches none.
const scene::Camera& selectCamera(const scene::Scene& scene, const std::string& selector);

/// A pinhole camera of glTF conventions (looks down −Z of its frame, +Y up,
/// vertical field of view yfov, aspect = width/height of the image). Pixel
/// (px, py) has its centre at (px + ½, py + ½), row 0 at the top.
class PinholeCamera {
public:
    PinholeCamera(const scene::Camera& camera, int width, int height);
    const Vec3& origin() const { return mOrigin; }
    /// Unit viewing axis (world −Z of the camera frame).
    const Vec3& forward() const { return mForward; }
    /// Unit world direction through the image point (x, y) in pixels
    /// (continuous; the centre of pixel (px, py) is (px + 0.5, py + 0.5)).
    Vec3 direction(double x, double y) const;
    Vec3 pixelDirection(int px, int py) const { return direction(px + 0.5, py + 0.5); }
    int width() const { return mWidth; }
    int height() const { return mHeight; }
    double znear() const { return mZnear; }
    double zfar() const { return mZfar; }

private:
    Vec3 mOrigin, mForward, mRight, mUp; // world; mRight/mUp scaled by tan(fov/2)
    int mWidth, mHeight;
    double mZnear, mZfar;
};

/// One field asset as handed to FieldSet: where it came from (for messages)
/// and its content.
struct NamedField {
    std::string path; ///< file path, or any label for in-memory fields
    Field field;
};

/// The assets of one scene, matched to its objects and handed to
/// haze::FieldEvaluator (format/), which evaluates them (field_evaluator.h).
///
/// Matching: every object needs an OOF (`<name>.oof.vdb`), every light (an
/// object with an emissive material) also an SRF (`<name>.srf.vdb`), where
/// `<name>` is scene::Object::name. Each asset must have the expected kind,
/// metadata.nodeName equal to the object's name (when recorded), and
/// metadata.sourceMeshHash equal to scene::meshHash(); all assets must share
/// one SH order. M = T_now · T_bake⁻¹ (T = worldFromObject) must be rigid.
/// Each object's bounds for the evaluator's occluder culling come from its
/// mesh in the render pose.
class FieldSet {
public:
    struct Options {
        double sigmaT = 0;              ///< the render's σt, checked against every SRF
        bool allowSigmaMismatch = false;///< warn through `log` instead of throwing
        /// Memory budget for the loaded coefficients in bytes (0: half the
        /// physical memory); checked from the files' metadata before any
        /// coefficient is read, naming both figures.
        std::uint64_t maxMemoryBytes = 0;
        std::function<void(const std::string&)> log;
    };

    /// Reads `<dir>/<name>.srf.vdb` and `<dir>/<name>.oof.vdb` for every
    /// object and matches them. Throws haze::Error naming the asset path and
    /// the object for a missing, unreadable, wrong-kind or stale asset, a
    /// σt mismatch (unless allowed), mixed SH orders or a non-rigid motion:
    ///   `<asset>: stale asset for object "X": mesh changed since the bake (hash A != B); rebake it`
    ///   `<asset>: object "X" moved non-rigidly since the bake (scale/shear); rebake it`
    static FieldSet load(const scene::Scene& scene, const std::string& dir, const Options& options);

    /// Matches in-memory assets (each NamedField.path ends in
    /// `<name>.srf.vdb` / `<name>.oof.vdb`, or any label whose field kind and
    /// nodeName say what it is). Same checks and errors as load(); an object
    /// without its assets is an error naming the expected path under `dir`.
    static FieldSet fromFields(const scene::Scene& scene, std::vector<NamedField> fields,
                               const Options& options, const std::string& dir = ".");

    /// The evaluation (objects in scene order: an object index is a scene object index).
    const FieldEvaluator& evaluator() const { return mEvaluator; }
    int order() const { return mEvaluator.order(); }
    int coefficientCount() const { return mEvaluator.coefficientCount(); }
    /// Number of lights (objects with an SRF).
    int lightCount() const { return mEvaluator.lightCount(); }

private:
    explicit FieldSet(FieldEvaluator evaluator);
    FieldEvaluator mEvaluator;
};

/// Renders `scene` from the camera of `settings`. The fields method reads the
/// assets from `fieldsDir` (FieldSet::load); the reference method ignores it.
/// Throws haze::Error for bad settings, a missing camera, or bad assets.
Image render(const scene::Scene& scene, const std::string& fieldsDir, const RenderSettings& settings,
             const RenderCallbacks& callbacks = {});

/// The fields method for many frames of one scene (interactive use,
/// benchmarks): it keeps the scene's ray-tracing structure, the per-thread
/// scratch of the FieldSet and the frame's working buffers between frames,
/// so that a frame costs only its rays and its lattice points. The camera,
/// medium and every other setting may change from frame to frame; the scene
/// and the FieldSet must outlive the renderer and stay unchanged.
/// One renderer renders one frame at a time (not thread-safe itself; each
/// frame uses `settings.threads` workers).
class FieldsRenderer {
public:
    FieldsRenderer(const scene::Scene& scene, const FieldSet& fields);
    ~FieldsRenderer();
    FieldsRenderer(FieldsRenderer&&) noexcept;
    FieldsRenderer& operator=(FieldsRenderer&&) noexcept;

    /// Renders into `image`, reusing its layers when it already has this
    /// frame's size and layers (no allocation in steady state).
    void render(const RenderSettings& settings, Image& image, const RenderCallbacks& callbacks = {});
    Image render(const RenderSettings& settings, const RenderCallbacks& callbacks = {});

    /// What the last frame evaluated: lattice points (in front of the
    /// surfaces, within some SRF's depth range), surface nodes that hit an
    /// object, and pixels whose irradiance was evaluated at the pixel
    /// because no smooth piece joins it to its nodes.
    struct FrameStatistics {
        std::int64_t latticePoints = 0, surfaceNodes = 0, surfaceFallbacks = 0;
    };
    const FrameStatistics& lastFrameStatistics() const;

private:
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

/// The FieldSet that render() matches for `settings`: FieldSet::load with the
/// resolved medium's σt, the memory budget and the σt-mismatch switch of
/// `settings`. Throws haze::Error as render() does.
FieldSet loadFieldSet(const scene::Scene& scene, const std::string& fieldsDir, const RenderSettings& settings,
                      const RenderCallbacks& callbacks = {});
/// One line per light that the default in-scatter method
/// (InScatterMethod::Proxy) evaluates with the plain SH product, and why (no
/// proxy recorded, none fits, |g| beyond the lobe tables); empty when every
/// light uses its proxy or when `settings` asks for the plain product.
std::vector<std::string> inScatterNotes(const FieldSet& fields, const RenderSettings& settings, const Medium& medium);
/// inScatterNotes through callbacks.log.
void logInScatterMethod(const FieldSet& fields, const RenderSettings& settings, const Medium& medium,
                        const RenderCallbacks& callbacks);

/// The fields method with an already matched FieldSet (tests, benchmarks):
/// one frame of a FieldsRenderer.
Image renderFields(const scene::Scene& scene, const FieldSet& fields, const RenderSettings& settings,
                   const RenderCallbacks& callbacks = {});
/// The reference method.
Image renderReference(const scene::Scene& scene, const RenderSettings& settings,
                      const RenderCallbacks& callbacks = {});

/// The `haze-view render` subcommand: argv[0] is the subcommand name, the
/// options follow. Prints to stdout/stderr; returns the exit status
/// (0 success, 1 failure, 2 usage error).
int runRender(int argc, char** argv);

} // namespace haze::view
