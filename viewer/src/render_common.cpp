// Shared by both renderers: medium and camera selection, the pinhole camera,
// the world-space scene geometry, the stages' parallel options, and render() itself.

#include <algorithm>
#include <charconv>
#include <cmath>

#include "haze/format/error.h"
#include "haze/format/light_integral.h"
#include "haze/format/text.h"
#include "haze/view/render_options.h"
#include "render_internal.h"

namespace haze::view {

namespace {
std::string sceneLabel(const scene::Scene& scene) {
    return scene.sourcePath.empty() ? std::string("scene") : scene.sourcePath;
}
} // namespace

Medium resolveMedium(const scene::Scene& scene, const RenderSettings& settings) {
    Medium m;
    const std::optional<double> sigmaT = settings.sigmaT ? settings.sigmaT : scene.medium.sigmaT;
    const std::optional<double> sigmaS = settings.sigmaS ? settings.sigmaS : scene.medium.sigmaS;
    const std::optional<double> g = settings.g ? settings.g : scene.medium.g;
    if (sigmaT) m.sigmaT = *sigmaT;
    m.sigmaS = sigmaS ? *sigmaS : m.sigmaT;
    if (g) m.g = *g;
    const std::string where = sceneLabel(scene) + ": medium: ";
    if (!std::isfinite(m.sigmaT) || m.sigmaT < 0)
        throw Error(where + "sigma_t = " + std::to_string(m.sigmaT) + " must be finite and >= 0");
    if (!std::isfinite(m.sigmaS) || m.sigmaS < 0)
        throw Error(where + "sigma_s = " + std::to_string(m.sigmaS) + " must be finite and >= 0");
    if (m.sigmaS > m.sigmaT * (1 + 1e-12))
        throw Error(where + "sigma_s = " + std::to_string(m.sigmaS) + " exceeds sigma_t = " +
                    std::to_string(m.sigmaT) + " (albedo above 1)");
    if (!std::isfinite(m.g) || !(std::abs(m.g) < 1))
        throw Error(where + "g = " + std::to_string(m.g) + " must lie in (-1, 1)");
    return m;
}

const scene::Camera& selectCamera(const scene::Scene& scene, const std::string& selector) {
    if (scene.cameras.empty())
        throw Error(sceneLabel(scene) + ": no camera (the scene has no perspective camera; pass one in the glTF)");
    if (selector.empty()) return scene.cameras.front();
    for (const scene::Camera& c : scene.cameras)
        if (c.name == selector) return c;
    std::size_t index = 0;
    const char* end = selector.data() + selector.size();
    auto [ptr, ec] = std::from_chars(selector.data(), end, index);
    if (ec == std::errc() && ptr == end) {
        if (index < scene.cameras.size()) return scene.cameras[index];
        throw Error(sceneLabel(scene) + ": camera index " + selector + " out of range (" +
                    std::to_string(scene.cameras.size()) + " cameras)");
    }
    std::string names;
    for (const scene::Camera& c : scene.cameras) names += (names.empty() ? "\"" : ", \"") + c.name + "\"";
    throw Error(sceneLabel(scene) + ": no camera named \"" + selector + "\" (cameras: " + names + ")");
}

PinholeCamera::PinholeCamera(const scene::Camera& camera, int width, int height)
    : mWidth(width), mHeight(height), mZnear(camera.znear), mZfar(camera.zfar) {
    const Affine& t = camera.worldFromCamera;
    mOrigin = t.translation;
    // Columns of the linear part, normalized: a camera node may carry scale.
    const Vec3 x = normalize(t.applyVector({1, 0, 0}));
    const Vec3 y = normalize(t.applyVector({0, 1, 0}));
    const Vec3 z = normalize(t.applyVector({0, 0, 1}));
    mForward = -z;
    const double tanHalf = std::tan(0.5 * camera.yfov);
    const double aspect = double(width) / double(height);
    mRight = x * (tanHalf * aspect);
    mUp = y * tanHalf;
}

Vec3 PinholeCamera::direction(double x, double y) const {
    const double sx = 2.0 * x / mWidth - 1.0;
    const double sy = 1.0 - 2.0 * y / mHeight;
    return normalize(mForward + mRight * sx + mUp * sy);
}

Image render(const scene::Scene& scene, const std::string& fieldsDir, const RenderSettings& settings,
             const RenderCallbacks& callbacks) {
    detail::checkSettings(settings);
    if (settings.method == RenderMethod::Reference) return renderReference(scene, settings, callbacks);
    selectCamera(scene, settings.camera); // a missing camera is reported before any asset
    const FieldSet fields = loadFieldSet(scene, fieldsDir, settings, callbacks);
    logInScatterMethod(fields, settings, resolveMedium(scene, settings), callbacks);
    return renderFields(scene, fields, settings, callbacks);
}

FieldSet loadFieldSet(const scene::Scene& scene, const std::string& fieldsDir, const RenderSettings& settings,
                      const RenderCallbacks& callbacks) {
    if (fieldsDir.empty()) throw Error("render: the fields method needs a fields folder (--fields DIR)");
    FieldSet::Options options;
    options.sigmaT = resolveMedium(scene, settings).sigmaT;
    options.allowSigmaMismatch = settings.allowSigmaMismatch;
    options.maxMemoryBytes = settings.maxMemoryBytes;
    options.log = callbacks.log;
    return FieldSet::load(scene, fieldsDir, options);
}

std::vector<std::string> inScatterNotes(const FieldSet& fields, const RenderSettings& settings, const Medium& medium) {
    if (settings.inScatter != InScatterMethod::Proxy) return {};
    if (std::abs(medium.g) > lobe::kMaxTableG)
        return {"g = " + formatNumber(medium.g) + " is beyond the lobe tables (|g| <= " +
                formatNumber(lobe::kMaxTableG) + "): every light uses the plain SH product (fields-sh)"};
    std::vector<std::string> out;
    for (const FieldEvaluator::LightNote& note : fields.evaluator().lightNotes())
        if (!note.usesProxy) out.push_back("light \"" + note.object + "\": " + note.text);
    return out;
}

void logInScatterMethod(const FieldSet& fields, const RenderSettings& settings, const Medium& medium,
                        const RenderCallbacks& callbacks) {
    if (!callbacks.log) return;
    for (const std::string& line : inScatterNotes(fields, settings, medium)) callbacks.log(line);
}

namespace detail {

void checkSettings(const RenderSettings& s) { checkRenderSettings(s); }

ParallelOptions stageOptions(int threads, std::size_t grain, const RenderCallbacks& callbacks,
                             const std::string& stage) {
    ParallelOptions options;
    options.threads = threads;
    options.grain = grain;
    if (callbacks.progress)
        options.progress = [progress = callbacks.progress, stage](std::size_t done, std::size_t count) {
            progress(stage, double(done) / double(count));
        };
    return options;
}

SceneGeometry::SceneGeometry(const scene::Scene& scene) : mScene(&scene) {
    mWorld.reserve(scene.objects.size());
    for (std::size_t o = 0; o < scene.objects.size(); ++o) {
        mWorld.push_back(scene::worldPositions(scene.objects[o]));
        mTracer.addMesh(std::uint32_t(o), mWorld.back(), scene.objects[o].triangles);
        const std::vector<Vec3>& p = mWorld.back();
        std::vector<Vec3>& normals = mNormals.emplace_back();
        normals.reserve(scene.objects[o].triangles.size());
        for (const scene::Triangle& tri : scene.objects[o].triangles) {
            const Vec3 n = cross(p[tri[1]] - p[tri[0]], p[tri[2]] - p[tri[0]]);
            const double len = length(n);
            normals.push_back(len > 0 ? n / len : Vec3(0, 0, 0));
        }
    }
    mTracer.commit();
}

const scene::Material& SceneGeometry::material(std::uint32_t object, std::uint32_t triangle) const {
    static const scene::Material kDefault{};
    const scene::Object& o = mScene->objects[object];
    if (triangle >= o.triangleMaterials.size()) return kDefault;
    const std::uint32_t m = o.triangleMaterials[triangle];
    return m < mScene->materials.size() ? mScene->materials[m] : kDefault;
}

Vec3 shadingNormal(const SceneGeometry& geometry, const PrimaryHit& hit, const Vec3& viewDirection) {
    Vec3 n = geometry.triangleNormal(hit.object, hit.triangle);
    if (geometry.material(hit.object, hit.triangle).doubleSided && dot(n, viewDirection) > 0) n = -n;
    return n;
}

bool seesEmittingSide(const scene::Material& material, bool frontFacing) {
    return material.isEmissive() && (frontFacing || material.doubleSided);
}

Image makeImage(int width, int height) {
    Image image;
    image.width = width;
    image.height = height;
    image.addLayer("airlight", 3);
    image.addLayer("surface", 3);
    image.addLayer("combined", 3);
    image.addLayer("depth", 1);
    return image;
}

} // namespace detail
} // namespace haze::view
