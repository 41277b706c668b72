#pragma once
// Field assets without the baker: SRFs and OOFs of spheres from closed
// forms, the scenes they belong to (UV-sphere meshes built in code), and a
// minimal glTF writer for the command-line tests.
//
// A sphere of radius a about c seen from a point x at distance r > a covers
// the cap of half-angle α = asin(a/r) about the axis (c − x)/r. Both fields
// are zonal about that axis, so their SH coefficients are λ_l · y_lm(axis)
// with λ_l = 2π ∫ f(t) P_l(t) dt (Funk–Hecke), t the cosine to the axis:
// - emitter (SRF): f(t) = L_e · e^(−σt·d(t)) inside the cap, with
//   d(t) = r·t − √(a² − r²(1 − t²)) the distance to the near surface;
// - occluder (OOF): f = 1 − [inside the cap].
// λ_l is integrated by Gauss–Legendre in s with t = cos α + (1 − cos α)·s²,
// which removes the square-root edge of d(t); the projection is exact to
// double precision for every practical purpose (no sampling noise, no
// band-limit other than the order itself).

#include <cmath>
#include <algorithm>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "haze/format/field.h"
#include "haze/format/math.h"
#include "haze/format/sh.h"
#include "haze/scene/scene.h"

namespace haze::test {

constexpr double kPi = 3.14159265358979323846;

/// Gauss–Legendre nodes and weights on [lo, hi].
inline void gaussLegendre(int n, double lo, double hi, std::vector<double>& x, std::vector<double>& w) {
    x.resize(std::size_t(n));
    w.resize(std::size_t(n));
    for (int i = 0; i < n; ++i) {
        double z = std::cos(kPi * (i + 0.75) / (n + 0.5)), dp = 0;
        for (int it = 0; it < 100; ++it) {
            double p0 = 1, p1 = z;
            for (int k = 2; k <= n; ++k) {
                const double p2 = ((2 * k - 1) * z * p1 - (k - 1) * p0) / k;
                p0 = p1;
                p1 = p2;
            }
            if (n == 1) p0 = 1, p1 = z;
            dp = n * (z * p1 - p0) / (z * z - 1);
            const double dz = p1 / dp;
            z -= dz;
            if (std::abs(dz) < 1e-16) break;
        }
        x[std::size_t(i)] = 0.5 * (lo + hi) + 0.5 * (hi - lo) * (-z);
        w[std::size_t(i)] = (hi - lo) / ((1 - z * z) * dp * dp);
    }
}

/// Legendre polynomials P_0..P_{n−1}(t).
inline void legendre(int n, double t, double* p) {
    p[0] = 1;
    if (n > 1) p[1] = t;
    for (int l = 2; l < n; ++l) p[l] = ((2 * l - 1) * t * p[l - 1] - (l - 1) * p[l - 2]) / l;
}

/// Distance from x (at distance r from the centre) along a direction at
/// cosine t to the axis toward the centre, to the near surface of a sphere of
/// radius a; requires t ≥ cos α.
inline double nearSurfaceDistance(double r, double a, double t) {
    const double disc = a * a - r * r * (1 - t * t);
    return r * t - std::sqrt(std::max(disc, 0.0));
}

/// Funk–Hecke eigenvalues of the emitter profile e^(−σt·d(t)) on the cap
/// (L_e = 1), or of the cap indicator when sigmaT < 0.
inline std::vector<double> capProfile(int order, double r, double a, double sigmaT) {
    std::vector<double> lambda(std::size_t(order), 0.0);
    const double c = std::sqrt(std::max(0.0, 1 - (a / r) * (a / r)));
    std::vector<double> s, w;
    gaussLegendre(48, 0.0, 1.0, s, w);
    double p[sh::kMaxOrder];
    for (std::size_t q = 0; q < s.size(); ++q) {
        const double t = c + (1 - c) * s[q] * s[q];
        const double jac = 2 * (1 - c) * s[q];
        const double f = sigmaT < 0 ? 1.0 : std::exp(-sigmaT * nearSurfaceDistance(r, a, t));
        legendre(order, t, p);
        for (int l = 0; l < order; ++l) lambda[std::size_t(l)] += 2 * kPi * w[q] * jac * f * p[l];
    }
    return lambda;
}

/// A UV sphere of `radius` about the object origin, CCW seen from outside.
inline scene::Object uvSphere(const std::string& name, double radius, int nLat, int nLon, std::uint32_t material,
                              const Affine& worldFromObject) {
    scene::Object o;
    o.name = name;
    o.nodeName = name;
    o.meshName = name;
    o.worldFromObject = worldFromObject;
    o.positions.push_back({0, radius, 0});
    for (int i = 1; i < nLat; ++i) {
        const double th = kPi * i / nLat;
        for (int j = 0; j < nLon; ++j) {
            const double ph = 2 * kPi * j / nLon;
            o.positions.push_back({radius * std::sin(th) * std::sin(ph), radius * std::cos(th),
                                   radius * std::sin(th) * std::cos(ph)});
        }
    }
    o.positions.push_back({0, -radius, 0});
    const std::uint32_t south = std::uint32_t(o.positions.size() - 1);
    auto ring = [&](int i, int j) { return std::uint32_t(1 + (i - 1) * nLon + ((j % nLon + nLon) % nLon)); };
    // Outward CCW: with φ from +Z toward +X, (p, p + dφ) turns right-handed about −Y... verified by the normal test.
    for (int j = 0; j < nLon; ++j) o.triangles.push_back({0, ring(1, j), ring(1, j + 1)});
    for (int i = 1; i < nLat - 1; ++i)
        for (int j = 0; j < nLon; ++j) {
            o.triangles.push_back({ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)});
            o.triangles.push_back({ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)});
        }
    for (int j = 0; j < nLon; ++j) o.triangles.push_back({south, ring(nLat - 1, j + 1), ring(nLat - 1, j)});
    o.triangleMaterials.assign(o.triangles.size(), material);
    return o;
}

/// A horizontal square of half-size `h` at height y (normal +Y), material m.
inline scene::Object floorQuad(const std::string& name, double y, double h, std::uint32_t material) {
    scene::Object o;
    o.name = o.nodeName = o.meshName = name;
    o.positions = {{-h, y, -h}, {h, y, -h}, {h, y, h}, {-h, y, h}};
    o.triangles = {{0, 2, 1}, {0, 3, 2}};
    o.triangleMaterials = {material, material};
    return o;
}

inline Affine translation(const Vec3& t) {
    Affine a;
    a.translation = t;
    return a;
}
/// Rotation by `angle` radians about the unit `axis` (Rodrigues).
inline Mat3 rotationAbout(const Vec3& axis, double angle) {
    const Vec3 k = normalize(axis);
    const double c = std::cos(angle), s = std::sin(angle), C = 1 - c;
    Mat3 r;
    r.m = {{{c + k.x * k.x * C, k.x * k.y * C - k.z * s, k.x * k.z * C + k.y * s},
            {k.y * k.x * C + k.z * s, c + k.y * k.y * C, k.y * k.z * C - k.x * s},
            {k.z * k.x * C - k.y * s, k.z * k.y * C + k.x * s, c + k.z * k.z * C}}};
    return r;
}

/// Layout parameters for the analytic fields (paper defaults: 32³).
struct LayoutSpec {
    int nShells = 32, nTheta = 32, nPhi = 32;
    double rMinFactor = 1.02; ///< rMin = radius · factor
    double rMax = 12;
};

inline Field makeSphereField(FieldKind kind, const scene::Scene& scene, std::size_t objectIndex, double radius,
                             double sigmaT, int order, const LayoutSpec& spec = {}) {
    const scene::Object& object = scene.objects[objectIndex];
    Field f;
    f.kind = kind;
    f.shOrder = order;
    f.layout.centre = object.worldFromObject.translation; // the mesh is centred on its origin
    f.layout.boundingRadius = radius;
    f.layout.nShells = spec.nShells;
    f.layout.nTheta = spec.nTheta;
    f.layout.nPhi = spec.nPhi;
    f.layout.rMin = radius * spec.rMinFactor;
    f.layout.rMax = spec.rMax;
    f.metadata.generator = "analytic_fields.h";
    f.metadata.sourceFile = scene.sourcePath;
    f.metadata.nodeName = object.name;
    f.metadata.sourceMeshHash = scene::meshHash(object, scene.materials);
    f.metadata.bakeParametersHash = "analytic";
    f.metadata.bakeParametersJson = "{}";
    f.metadata.worldFromObject = object.worldFromObject;
    f.metadata.sigmaT = kind == FieldKind::SourceRadiance ? sigmaT : 0.0;
    f.allocate();
    Vec3 emission;
    if (kind == FieldKind::SourceRadiance)
        for (std::uint32_t m : object.triangleMaterials) emission = scene.materials[m].emission;
    const int n = order * order;
    std::vector<double> y(static_cast<std::size_t>(n));
    for (int i = 0; i < f.layout.nShells; ++i) {
        const double r = f.layout.shellRadius(i);
        const std::vector<double> lambda = capProfile(order, r, radius, kind == FieldKind::SourceRadiance ? sigmaT : -1);
        for (int j = 0; j < f.layout.nTheta; ++j)
            for (int k = 0; k < f.layout.nPhi; ++k) {
                const Vec3 axis = -f.layout.direction(j, k); // toward the centre
                sh::evaluateBasis(order, axis, y.data());
                float* out = f.sample(i, j, k);
                for (int q = 0; q < n; ++q) {
                    const double cap = lambda[std::size_t(sh::bandOf(q))] * y[std::size_t(q)];
                    if (kind == FieldKind::SourceRadiance) {
                        for (int c = 0; c < 3; ++c) out[c * n + q] = float(emission[c] * cap);
                    } else {
                        out[q] = float((q == 0 ? std::sqrt(4 * kPi) : 0.0) - cap);
                    }
                }
            }
    }
    return f;
}

/// An OOF that is 1 everywhere (a tiny rMax, no far field): stands in for a
/// floor below every light, whose true OOF never darkens any light there.
inline Field makeUnoccludedField(const scene::Scene& scene, std::size_t objectIndex, int order) {
    const scene::Object& object = scene.objects[objectIndex];
    Field f;
    f.kind = FieldKind::ObjectOcclusion;
    f.shOrder = order;
    f.layout.centre = object.worldFromObject.translation;
    f.layout.boundingRadius = 1e-3;
    f.layout.nShells = 2;
    f.layout.nTheta = 2;
    f.layout.nPhi = 2;
    f.layout.rMin = 1e-4;
    f.layout.rMax = 1e-3;
    f.metadata.generator = "analytic_fields.h";
    f.metadata.nodeName = object.name;
    f.metadata.sourceMeshHash = scene::meshHash(object, scene.materials);
    f.metadata.worldFromObject = object.worldFromObject;
    f.allocate();
    for (std::size_t s = 0; s < f.layout.sampleCount(); ++s) f.coefficients[s * std::size_t(order * order)] = float(std::sqrt(4 * kPi));
    return f;
}

/// Henyey–Greenstein phase function.
inline double hg(double g, double mu) {
    const double d = 1 + g * g - 2 * g * mu;
    return (1 - g * g) / (4 * kPi * d * std::sqrt(d));
}

/// ∫_cap e^(−σt·d(ω)) ρ(ω·v) dω at x, for a unit-radiance sphere (centre c, radius a).
inline double capIntegral(const Vec3& x, const Vec3& c, double a, const Vec3& v, double sigmaT, double g) {
    const Vec3 toC = c - x;
    const double r = length(toC);
    const Vec3 axis = toC / r;
    const Vec3 helper = std::abs(axis.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    const Vec3 e1 = normalize(cross(helper, axis)), e2 = cross(axis, e1);
    const double cosAlpha = std::sqrt(std::max(0.0, 1 - (a / r) * (a / r)));
    std::vector<double> s, w;
    gaussLegendre(32, 0, 1, s, w);
    const int nPhi = 64;
    double sum = 0;
    for (std::size_t q = 0; q < s.size(); ++q) {
        const double t = cosAlpha + (1 - cosAlpha) * s[q] * s[q];
        const double jac = 2 * (1 - cosAlpha) * s[q];
        const double sinT = std::sqrt(std::max(0.0, 1 - t * t));
        const double att = std::exp(-sigmaT * nearSurfaceDistance(r, a, t));
        double ring = 0;
        for (int k = 0; k < nPhi; ++k) {
            const double phi = 2 * kPi * (k + 0.5) / nPhi;
            const Vec3 omega = axis * t + e1 * (sinT * std::cos(phi)) + e2 * (sinT * std::sin(phi));
            ring += hg(g, dot(omega, v));
        }
        sum += w[q] * jac * att * ring * (2 * kPi / nPhi);
    }
    return sum;
}

// ---------------------------------------------------------------------------
// A minimal glTF 2.0 writer (one buffer as a data URI) for CLI tests.

inline std::string base64(const std::string& bytes) {
    static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    std::size_t i = 0;
    for (; i + 2 < bytes.size(); i += 3) {
        const unsigned v = (unsigned char)bytes[i] << 16 | (unsigned char)bytes[i + 1] << 8 | (unsigned char)bytes[i + 2];
        out += t[v >> 18], out += t[(v >> 12) & 63], out += t[(v >> 6) & 63], out += t[v & 63];
    }
    if (i + 1 == bytes.size()) {
        const unsigned v = (unsigned char)bytes[i] << 16;
        out += t[v >> 18], out += t[(v >> 12) & 63], out += "==";
    } else if (i + 2 == bytes.size()) {
        const unsigned v = (unsigned char)bytes[i] << 16 | (unsigned char)bytes[i + 1] << 8;
        out += t[v >> 18], out += t[(v >> 12) & 63], out += t[(v >> 6) & 63], out += '=';
    }
    return out;
}

/// Writes objects (one primitive each, one material each), materials, an
/// optional camera and medium. Node transforms as matrices.
inline void writeGltf(const std::string& path, const scene::Scene& s, bool withCamera) {
    std::string buffer;
    std::ostringstream accessors, views, meshes, nodes;
    auto put = [&](const void* p, std::size_t n) { buffer.append(static_cast<const char*>(p), n); };
    int accessor = 0;
    for (std::size_t o = 0; o < s.objects.size(); ++o) {
        const scene::Object& ob = s.objects[o];
        const std::size_t posOffset = buffer.size();
        float lo[3] = {1e30f, 1e30f, 1e30f}, hi[3] = {-1e30f, -1e30f, -1e30f};
        for (const Vec3& p : ob.positions) {
            const float f[3] = {float(p.x), float(p.y), float(p.z)};
            for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], f[k]), hi[k] = std::max(hi[k], f[k]);
            put(f, sizeof f);
        }
        const std::size_t idxOffset = buffer.size();
        for (const scene::Triangle& t : ob.triangles) put(t.data(), 12);
        if (o) views << ",", accessors << ",", meshes << ",", nodes << ",";
        views << "{\"buffer\":0,\"byteOffset\":" << posOffset << ",\"byteLength\":" << idxOffset - posOffset
              << "},{\"buffer\":0,\"byteOffset\":" << idxOffset << ",\"byteLength\":" << buffer.size() - idxOffset << "}";
        accessors << "{\"bufferView\":" << 2 * o << ",\"componentType\":5126,\"count\":" << ob.positions.size()
                  << ",\"type\":\"VEC3\",\"min\":[" << lo[0] << "," << lo[1] << "," << lo[2] << "],\"max\":[" << hi[0]
                  << "," << hi[1] << "," << hi[2] << "]},{\"bufferView\":" << 2 * o + 1
                  << ",\"componentType\":5125,\"count\":" << 3 * ob.triangles.size() << ",\"type\":\"SCALAR\"}";
        meshes << "{\"name\":\"" << ob.name << "\",\"primitives\":[{\"attributes\":{\"POSITION\":" << accessor
               << "},\"indices\":" << accessor + 1 << ",\"material\":" << ob.triangleMaterials.front() << "}]}";
        accessor += 2;
        const auto m = ob.worldFromObject.toMatrix4();
        nodes.precision(17);
        nodes << "{\"name\":\"" << ob.name << "\",\"mesh\":" << o << ",\"matrix\":[";
        for (int c = 0; c < 4; ++c)
            for (int r = 0; r < 4; ++r) nodes << (c || r ? "," : "") << m[std::size_t(r * 4 + c)]; // column-major
        nodes << "]}";
    }
    std::ostringstream mats;
    for (std::size_t m = 0; m < s.materials.size(); ++m) {
        const scene::Material& mat = s.materials[m];
        if (m) mats << ",";
        mats << "{\"name\":\"" << mat.name << "\",\"doubleSided\":" << (mat.doubleSided ? "true" : "false")
             << ",\"pbrMetallicRoughness\":{\"baseColorFactor\":[" << mat.baseColor.x << "," << mat.baseColor.y << ","
             << mat.baseColor.z << ",1],\"metallicFactor\":0}";
        const double peak = std::max({mat.emission.x, mat.emission.y, mat.emission.z});
        if (peak > 0)
            mats << ",\"emissiveFactor\":[" << mat.emission.x / peak << "," << mat.emission.y / peak << ","
                 << mat.emission.z / peak << "],\"extensions\":{\"KHR_materials_emissive_strength\":{\"emissiveStrength\":"
                 << peak << "}}";
        mats << "}";
    }
    std::ostringstream doc;
    doc.precision(17);
    doc << "{\"asset\":{\"version\":\"2.0\"},\"extensionsUsed\":[\"KHR_materials_emissive_strength\"],";
    doc << "\"scene\":0,\"scenes\":[{\"nodes\":[";
    const std::size_t nodeCount = s.objects.size() + (withCamera && !s.cameras.empty() ? 1 : 0);
    for (std::size_t i = 0; i < nodeCount; ++i) doc << (i ? "," : "") << i;
    doc << "]";
    if (s.medium.sigmaT || s.medium.sigmaS || s.medium.g) {
        doc << ",\"extras\":{\"haze\":{\"medium\":{";
        bool first = true;
        auto key = [&](const char* k, const std::optional<double>& v) {
            if (!v) return;
            doc << (first ? "" : ",") << "\"" << k << "\":" << *v;
            first = false;
        };
        key("sigma_t", s.medium.sigmaT);
        key("sigma_s", s.medium.sigmaS);
        key("g", s.medium.g);
        doc << "}}}";
    }
    doc << "}],\"nodes\":[" << nodes.str();
    if (withCamera && !s.cameras.empty()) {
        const auto m = s.cameras.front().worldFromCamera.toMatrix4();
        doc << ",{\"name\":\"" << s.cameras.front().name << "\",\"camera\":0,\"matrix\":[";
        for (int c = 0; c < 4; ++c)
            for (int r = 0; r < 4; ++r) doc << (c || r ? "," : "") << m[std::size_t(r * 4 + c)];
        doc << "]}";
    }
    doc << "],\"meshes\":[" << meshes.str() << "],\"materials\":[" << mats.str() << "],\"accessors\":["
        << accessors.str() << "],\"bufferViews\":[" << views.str() << "],\"buffers\":[{\"byteLength\":" << buffer.size()
        << ",\"uri\":\"data:application/octet-stream;base64," << base64(buffer) << "\"}]";
    if (withCamera && !s.cameras.empty())
        doc << ",\"cameras\":[{\"name\":\"" << s.cameras.front().name
            << "\",\"type\":\"perspective\",\"perspective\":{\"yfov\":" << s.cameras.front().yfov
            << ",\"znear\":" << s.cameras.front().znear << "}}]";
    doc << "}";
    std::ofstream(path, std::ios::binary) << doc.str();
}

// ---------------------------------------------------------------------------
// Scenes used by the rendering tests.

/// Camera at `eye` looking at `target` with +Y up.
inline scene::Camera lookAt(const std::string& name, const Vec3& eye, const Vec3& target, double yfov) {
    scene::Camera c;
    c.name = name;
    c.yfov = yfov;
    c.znear = 0.01;
    const Vec3 back = normalize(eye - target); // camera +Z
    const Vec3 right = normalize(cross(Vec3(0, 1, 0), back));
    const Vec3 up = cross(back, right);
    for (int r = 0; r < 3; ++r) {
        c.worldFromCamera.linear.m[std::size_t(r)] = {right[r], up[r], back[r]};
    }
    c.worldFromCamera.translation = eye;
    return c;
}

/// Material 0: grey diffuse; material 1: the emitter.
inline scene::Scene baseScene(const Vec3& emission) {
    scene::Scene s;
    s.sourcePath = "analytic.gltf";
    scene::Material grey;
    grey.name = "grey";
    grey.baseColor = {0.8, 0.8, 0.8};
    scene::Material light;
    light.name = "light";
    light.emission = emission;
    light.baseColor = {0, 0, 0};
    s.materials = {grey, light};
    return s;
}

} // namespace haze::test
