// FieldSet: matching field assets to scene objects (name, kind, mesh hash,
// σt, rigid motion since the bake) and the per-point SH evaluation of
// DESIGN.md §5 (interpolate, rotate, multiply, dot with a zonal kernel).

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <sstream>

#include "haze/format/error.h"
#include "haze/format/field_io.h"
#include "haze/view/render.h"

namespace haze::view {

namespace {

// One asset in use, with the motion of its object since the bake.
struct Asset {
    std::string path;
    Field field;
    bool moved = false;
    Affine bakeFromRender;           // M⁻¹: render world → bake world (the field frame)
    std::unique_ptr<sh::Rotation> rotation; // M.linear: field-frame SH → render-frame SH
    Vec3 centre;                     // layout centre, field frame
    double rMax2 = 0;
    bool alwaysEvaluate = false;     // an OOF with a far-field model
    Vec3 centreRender;               // layout centre, render frame

    Vec3 toField(const Vec3& x) const { return moved ? bakeFromRender.applyPoint(x) : x; }
};

struct ObjectAssets {
    int object = -1;
    std::string name;
    std::unique_ptr<Asset> srf; // lights only
    std::unique_ptr<Asset> oof;
};

std::string describe(FieldKind kind) {
    return kind == FieldKind::SourceRadiance ? "an SRF (source radiance field)" : "an OOF (object occlusion field)";
}

std::string formatNumber(double v) {
    std::ostringstream s;
    s.precision(9);
    s << v;
    return s.str();
}

// Splits "<dir>/<name>.srf.vdb" into name and kind; false for other names.
bool parseAssetFileName(const std::string& path, std::string& name, FieldKind& kind) {
    const std::string file = std::filesystem::path(path).filename().string();
    auto endsWith = [&](const char* suffix) {
        const std::size_t n = std::char_traits<char>::length(suffix);
        return file.size() > n && file.compare(file.size() - n, n, suffix) == 0;
    };
    if (endsWith(".srf.vdb")) {
        name = file.substr(0, file.size() - 8);
        kind = FieldKind::SourceRadiance;
        return true;
    }
    if (endsWith(".oof.vdb")) {
        name = file.substr(0, file.size() - 8);
        kind = FieldKind::ObjectOcclusion;
        return true;
    }
    return false;
}

std::string assetPath(const std::string& dir, const std::string& name, FieldKind kind) {
    return (std::filesystem::path(dir) / (name + "." + std::string(toString(kind)) + ".vdb")).string();
}

// M = T_now · T_bake⁻¹; refuses anything but a proper rigid motion.
void computeMotion(Asset& asset, const scene::Object& object) {
    const Affine& bake = asset.field.metadata.worldFromObject;
    Affine objectFromBake;
    if (!invert(bake, objectFromBake))
        throw Error(asset.path + ": object \"" + object.name +
                    "\": the bake-time transform (haze:world_from_object) is singular");
    const Affine m = object.worldFromObject * objectFromBake;
    const Mat3& r = m.linear;
    const Mat3 rrt = r * r.transposed();
    double offIdentity = 0;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) offIdentity = std::max(offIdentity, std::abs(rrt.m[i][j] - (i == j ? 1.0 : 0.0)));
    const double det = dot(Vec3(r.m[0][0], r.m[0][1], r.m[0][2]),
                           cross(Vec3(r.m[1][0], r.m[1][1], r.m[1][2]), Vec3(r.m[2][0], r.m[2][1], r.m[2][2])));
    if (!(offIdentity <= 1e-5) || !(det > 0))
        throw Error(asset.path + ": object \"" + object.name +
                    "\" moved non-rigidly since the bake (scale/shear); rebake it");
    double fromIdentity = 0;
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) fromIdentity = std::max(fromIdentity, std::abs(r.m[i][j] - (i == j ? 1.0 : 0.0)));
        fromIdentity = std::max(fromIdentity, std::abs(m.translation[i]) / (1.0 + asset.field.layout.rMax));
    }
    asset.moved = fromIdentity > 1e-9;
    asset.centre = asset.field.layout.centre;
    asset.centreRender = asset.moved ? m.applyPoint(asset.centre) : asset.centre;
    asset.rMax2 = asset.field.layout.rMax * asset.field.layout.rMax;
    asset.alwaysEvaluate = asset.field.kind == FieldKind::ObjectOcclusion && asset.field.metadata.farField != FarField::None;
    if (asset.moved) {
        // Exact inverse of a rigid motion: Rᵀ, −Rᵀ·t.
        asset.bakeFromRender.linear = r.transposed();
        asset.bakeFromRender.translation = -(asset.bakeFromRender.linear * m.translation);
        asset.rotation = std::make_unique<sh::Rotation>(asset.field.shOrder, r);
    }
}

} // namespace

struct FieldSet::Impl {
    int order = 0;
    std::vector<ObjectAssets> objects; // one per scene object, scene order
    std::vector<int> lights;           // indices into objects, scene order
    std::vector<int> nonLights;
    int maxStride = 0;
};

struct FieldSet::Scratch::Data {
    std::vector<float> occlusion;  // objects × N, interpolated OOFs (render frame)
    std::vector<char> relevant;    // per object: occlusion[] valid at this point
    std::vector<float> srf;        // 3N
    std::vector<float> tmp;        // maxStride
    std::vector<float> prodA, prodB, base; // N each
    std::vector<float> weight;     // N
};

FieldSet::FieldSet(std::unique_ptr<Impl> impl) : mImpl(std::move(impl)) {}
FieldSet::FieldSet(FieldSet&&) noexcept = default;
FieldSet& FieldSet::operator=(FieldSet&&) noexcept = default;
FieldSet::~FieldSet() = default;

int FieldSet::order() const { return mImpl->order; }
int FieldSet::lightCount() const { return int(mImpl->lights.size()); }

std::vector<FieldSet::Support> FieldSet::lightSupports() const {
    std::vector<Support> out;
    for (int l : mImpl->lights) {
        const Asset& a = *mImpl->objects[std::size_t(l)].srf;
        out.push_back({a.centreRender, a.field.layout.rMax});
    }
    return out;
}

FieldSet FieldSet::load(const scene::Scene& scene, const std::string& dir, const Options& options) {
    std::vector<NamedField> fields;
    for (const scene::Object& object : scene.objects) {
        std::vector<FieldKind> kinds{FieldKind::ObjectOcclusion};
        if (object.isLight(scene.materials)) kinds.insert(kinds.begin(), FieldKind::SourceRadiance);
        for (FieldKind kind : kinds) {
            const std::string path = assetPath(dir, object.name, kind);
            std::error_code ec;
            if (!std::filesystem::is_regular_file(path, ec))
                throw Error(path + ": missing asset for " +
                            (kind == FieldKind::SourceRadiance ? "light \"" : "object \"") + object.name +
                            "\" (" + (kind == FieldKind::SourceRadiance ? "every light needs an SRF"
                                                                         : "every object needs an OOF") +
                            "; bake it with haze-bake)");
            fields.push_back({path, readField(path)});
        }
    }
    return fromFields(scene, std::move(fields), options, dir);
}

FieldSet FieldSet::fromFields(const scene::Scene& scene, std::vector<NamedField> fields, const Options& options,
                              const std::string& dir) {
    auto impl = std::make_unique<Impl>();
    std::map<std::string, int> byName;
    impl->objects.resize(scene.objects.size());
    for (std::size_t o = 0; o < scene.objects.size(); ++o) {
        impl->objects[o].object = int(o);
        impl->objects[o].name = scene.objects[o].name;
        byName[scene.objects[o].name] = int(o);
    }
    auto warn = [&](const std::string& m) {
        if (options.log) options.log(m);
    };

    std::string firstPath;
    for (NamedField& nf : fields) {
        std::string name;
        FieldKind kind = nf.field.kind;
        if (!parseAssetFileName(nf.path, name, kind)) name = nf.field.metadata.nodeName;
        if (nf.field.kind != kind)
            throw Error(nf.path + ": wrong kind: expected " + describe(kind) + " for object \"" + name +
                        "\", the file holds " + describe(nf.field.kind));
        auto it = byName.find(name);
        if (it == byName.end()) {
            warn(nf.path + ": no object named \"" + name + "\" in the scene; asset ignored");
            continue;
        }
        const scene::Object& object = scene.objects[std::size_t(it->second)];
        ObjectAssets& slot = impl->objects[std::size_t(it->second)];
        const bool light = object.isLight(scene.materials);
        if (kind == FieldKind::SourceRadiance && !light) {
            warn(nf.path + ": object \"" + name + "\" is not emissive in the scene; its SRF is ignored");
            continue;
        }
        if (!nf.field.metadata.nodeName.empty() && nf.field.metadata.nodeName != name)
            throw Error(nf.path + ": the asset was baked for object \"" + nf.field.metadata.nodeName +
                        "\", not \"" + name + "\"");
        if (const std::vector<ValidationIssue> issues = validate(nf.field); !issues.empty())
            throw Error(nf.path + ": invalid field: " + issues.front().where + ": " + issues.front().message);
        const std::string hash = scene::meshHash(object, scene.materials);
        if (nf.field.metadata.sourceMeshHash != hash)
            throw Error(nf.path + ": stale asset for object \"" + name + "\": mesh changed since the bake (hash " +
                        (nf.field.metadata.sourceMeshHash.empty() ? std::string("<none>")
                                                                  : nf.field.metadata.sourceMeshHash) +
                        " != " + hash + "); rebake it");
        if (impl->order == 0) {
            impl->order = nf.field.shOrder;
            firstPath = nf.path;
        } else if (nf.field.shOrder != impl->order) {
            throw Error(nf.path + ": SH order L = " + std::to_string(nf.field.shOrder) + " differs from " + firstPath +
                        " (L = " + std::to_string(impl->order) + "); bake every asset with one order");
        }
        if (kind == FieldKind::SourceRadiance) {
            const double baked = nf.field.metadata.sigmaT, wanted = options.sigmaT;
            if (std::abs(baked - wanted) > 1e-6 * std::max(std::abs(wanted), 1e-6)) {
                const std::string message = nf.path + ": light \"" + name + "\" was baked with sigma_t = " +
                                            formatNumber(baked) + " 1/m but the render uses sigma_t = " +
                                            formatNumber(wanted) + " 1/m";
                if (!options.allowSigmaMismatch)
                    throw Error(message + "; rebake it or pass --allow-sigma-mismatch");
                warn(message + " (allowed: the attenuation inside the SRF is wrong)");
            }
        }
        std::unique_ptr<Asset>& target = kind == FieldKind::SourceRadiance ? slot.srf : slot.oof;
        if (target) throw Error(nf.path + ": duplicate asset for object \"" + name + "\" (also " + target->path + ")");
        target = std::make_unique<Asset>();
        target->path = nf.path;
        target->field = std::move(nf.field);
        computeMotion(*target, object);
        impl->maxStride = std::max(impl->maxStride, target->field.sampleStride());
    }

    for (std::size_t o = 0; o < scene.objects.size(); ++o) {
        const scene::Object& object = scene.objects[o];
        ObjectAssets& slot = impl->objects[o];
        const bool light = object.isLight(scene.materials);
        if (light && !slot.srf)
            throw Error(assetPath(dir, object.name, FieldKind::SourceRadiance) + ": missing asset for light \"" +
                        object.name + "\" (every light needs an SRF; bake it with haze-bake)");
        if (!slot.oof)
            throw Error(assetPath(dir, object.name, FieldKind::ObjectOcclusion) + ": missing asset for object \"" +
                        object.name + "\" (every object needs an OOF; bake it with haze-bake)");
        (light ? impl->lights : impl->nonLights).push_back(int(o));
    }
    if (impl->order == 0) impl->order = 1;
    return FieldSet(std::move(impl));
}

FieldSet::Scratch::Scratch(const FieldSet& set) : mData(std::make_unique<Data>()) {
    const std::size_t n = std::size_t(set.coefficientCount());
    mData->occlusion.assign(set.mImpl->objects.size() * n, 0.f);
    mData->relevant.assign(set.mImpl->objects.size(), 0);
    mData->srf.assign(3 * n, 0.f);
    mData->tmp.assign(std::max<std::size_t>(std::size_t(set.mImpl->maxStride), 3 * n), 0.f);
    mData->prodA.assign(n, 0.f);
    mData->prodB.assign(n, 0.f);
    mData->base.assign(n, 0.f);
    mData->weight.assign(n, 0.f);
}
FieldSet::Scratch::~Scratch() = default;
FieldSet::Scratch::Scratch(Scratch&&) noexcept = default;
FieldSet::Scratch& FieldSet::Scratch::operator=(Scratch&&) noexcept = default;

Vec3 FieldSet::integrate(const Vec3& x, const float* kernel, int excludeObject, Scratch& scratch) const {
    const Impl& impl = *mImpl;
    Scratch::Data& s = *scratch.mData;
    const int order = impl.order;
    const int n = order * order;

    // Lights whose SRF reaches x; nothing else matters where none does.
    bool anyLight = false;
    for (int l : impl.lights) {
        if (l == excludeObject) continue;
        const Asset& a = *impl.objects[std::size_t(l)].srf;
        const Vec3 p = a.toField(x);
        const Vec3 d = p - a.centre;
        if (dot(d, d) <= a.rMax2) {
            anyLight = true;
            break;
        }
    }
    if (!anyLight) return {};

    // Interpolated OOFs, rotated into the render frame.
    for (std::size_t o = 0; o < impl.objects.size(); ++o) {
        s.relevant[o] = 0;
        if (int(o) == excludeObject) continue;
        const Asset& a = *impl.objects[o].oof;
        const Vec3 p = a.toField(x);
        const Vec3 d = p - a.centre;
        if (!a.alwaysEvaluate && dot(d, d) > a.rMax2) continue; // O ≡ 1 there
        float* dst = s.occlusion.data() + o * std::size_t(n);
        if (a.moved) {
            a.field.evaluate(p, s.tmp.data());
            a.rotation->apply(s.tmp.data(), dst);
        } else {
            a.field.evaluate(p, dst);
        }
        s.relevant[o] = 1;
    }

    // Product of the relevant non-light OOFs (truncated after each factor).
    const float* base = nullptr;
    {
        float* cur = s.base.data();
        float* spare = s.prodA.data();
        for (int o : impl.nonLights) {
            if (!s.relevant[std::size_t(o)]) continue;
            const float* occ = s.occlusion.data() + std::size_t(o) * n;
            if (!base) {
                std::copy(occ, occ + n, cur);
            } else {
                sh::product(order, cur, occ, spare);
                std::swap(cur, spare);
            }
            base = cur;
        }
        if (base && base != s.base.data()) std::copy(base, base + n, s.base.data());
        if (base) base = s.base.data();
    }

    Vec3 result;
    for (int l : impl.lights) {
        if (l == excludeObject) continue;
        const Asset& a = *impl.objects[std::size_t(l)].srf;
        const Vec3 p = a.toField(x);
        const Vec3 d = p - a.centre;
        if (dot(d, d) > a.rMax2) continue; // the SRF is 0 beyond rMax
        const float* srf;
        if (a.moved) {
            a.field.evaluate(p, s.tmp.data());
            for (int c = 0; c < 3; ++c) a.rotation->apply(s.tmp.data() + c * n, s.srf.data() + c * n);
            srf = s.srf.data();
        } else {
            a.field.evaluate(p, s.srf.data());
            srf = s.srf.data();
        }
        // Occlusion seen by this light: the base product times the other
        // lights' OOFs (never its own: its self-occlusion is in its SRF).
        const float* occlusion = base;
        float* cur = s.prodA.data();
        float* spare = s.prodB.data();
        for (int o : impl.lights) {
            if (o == l || !s.relevant[std::size_t(o)]) continue;
            const float* occ = s.occlusion.data() + std::size_t(o) * n;
            if (!occlusion) {
                std::copy(occ, occ + n, cur);
            } else {
                sh::product(order, occlusion, occ, cur);
            }
            occlusion = cur;
            std::swap(cur, spare);
        }
        // Triple product Σ Γ_ijk S_i O_j k_k = S · (O·k)_N, exact because S
        // is band-limited to N (Zhou et al. 2005).
        const float* w = kernel;
        if (occlusion) {
            sh::product(order, occlusion, kernel, s.weight.data());
            w = s.weight.data();
        }
        double acc[3] = {0, 0, 0};
        for (int c = 0; c < 3; ++c) {
            const float* sc = srf + c * n;
            float sum = 0;
            for (int i = 0; i < n; ++i) sum += sc[i] * w[i];
            acc[c] = sum;
        }
        result += Vec3(acc[0], acc[1], acc[2]);
    }
    return result;
}

void FieldSet::phaseCoefficients(const Vec3& v, double g, float* out) const {
    const int order = mImpl->order;
    float y[sh::kMaxOrder * sh::kMaxOrder];
    sh::evaluateBasis(order, float(v.x), float(v.y), float(v.z), y);
    float gl = 1;
    for (int l = 0; l < order; ++l) {
        for (int m = -l; m <= l; ++m) out[sh::index(l, m)] = gl * y[sh::index(l, m)];
        gl *= float(g);
    }
}

void FieldSet::cosineCoefficients(const Vec3& normal, float* out) const {
    const int order = mImpl->order;
    static thread_local int cachedOrder = 0;
    static thread_local sh::ZonalKernel kernel;
    if (cachedOrder != order) {
        kernel = sh::clampedCosineKernel(order);
        cachedOrder = order;
    }
    double c[sh::kMaxOrder * sh::kMaxOrder];
    sh::kernelCoefficients(order, kernel, normal, c);
    for (int i = 0; i < order * order; ++i) out[i] = float(c[i]);
}

Vec3 FieldSet::inScattering(const Vec3& x, const Vec3& viewDirection, const Medium& medium) const {
    Scratch scratch(*this);
    float rho[sh::kMaxOrder * sh::kMaxOrder];
    phaseCoefficients(viewDirection, medium.g, rho);
    const Vec3 r = integrate(x, rho, -1, scratch);
    return Vec3(std::max(0.0, r.x), std::max(0.0, r.y), std::max(0.0, r.z)) * medium.sigmaS;
}

Vec3 FieldSet::irradiance(const Vec3& x, const Vec3& normal, int excludeObject) const {
    Scratch scratch(*this);
    float k[sh::kMaxOrder * sh::kMaxOrder];
    cosineCoefficients(normal, k);
    const Vec3 r = integrate(x, k, excludeObject, scratch);
    return Vec3(std::max(0.0, r.x), std::max(0.0, r.y), std::max(0.0, r.z));
}

} // namespace haze::view
