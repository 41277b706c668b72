// Preparing a bake: objects repaired and measured, shells planned, the
// memory an asset needs, stale temporaries removed.
#include <signal.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "bake_internal.h"
#include "haze/format/error.h"
#include "haze/format/text.h"

namespace haze::bake::detail {
namespace {

double triangleArea(const Vec3& a, const Vec3& b, const Vec3& c) { return 0.5 * length(cross(b - a, c - a)); }

// Distance from p to the triangle abc (Ericson, Real-Time Collision Detection §5.1.5).
double pointTriangleDistance(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
    const Vec3 ab = b - a, ac = c - a, ap = p - a;
    const double d1 = dot(ab, ap), d2 = dot(ac, ap);
    if (d1 <= 0 && d2 <= 0) return length(ap);
    const Vec3 bp = p - b;
    const double d3 = dot(ab, bp), d4 = dot(ac, bp);
    if (d3 >= 0 && d4 <= d3) return length(bp);
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) return length(ap - ab * (d1 / (d1 - d3)));
    const Vec3 cp = p - c;
    const double d5 = dot(ab, cp), d6 = dot(ac, cp);
    if (d6 >= 0 && d5 <= d6) return length(cp);
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) return length(ap - ac * (d2 / (d2 - d6)));
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) return length(bp - (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))));
    const double denom = 1 / (va + vb + vc);
    return length(ap - ab * (vb * denom) - ac * (vc * denom));
}

} // namespace

bool fillsBoundingSphere(const PreparedObject& object) {
    if (!object.repair.closed || object.repaired.triangles.empty()) return false;
    const std::vector<Vec3>& p = object.worldPositions;
    double solidAngle = 0, inner = 1e300;
    for (const scene::Triangle& t : object.repaired.triangles) {
        const Vec3 a = p[t[0]] - object.centre, b = p[t[1]] - object.centre, c = p[t[2]] - object.centre;
        // Van Oosterom–Strackee: the signed solid angle of the triangle seen from the centre.
        const double la = length(a), lb = length(b), lc = length(c);
        solidAngle += 2 * std::atan2(dot(a, cross(b, c)), la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la);
        inner = std::min(inner, pointTriangleDistance(Vec3(), a, b, c));
    }
    // Inside a closed mesh the solid angles add to ±4π (sign: the winding); outside to 0.
    return std::abs(std::abs(solidAngle) - 4 * 3.14159265358979323846) < 1e-6 &&
           inner >= kFillsBoundingSphere * object.radius;
}

PreparedObject prepareObject(const scene::Scene& scene, const scene::Object& object, const BakeParameters& parameters,
                             const std::function<void(LogLevel, const std::string&)>& log) {
    const std::string where = scene.sourcePath + ": object \"" + object.name + "\"";
    PreparedObject prepared;
    prepared.repaired = object;
    if (parameters.repair) prepared.repair = scene::repairObject(prepared.repaired, scene.sourcePath);
    const scene::Object& mesh = prepared.repaired;
    const bool isLight = mesh.isLight(scene.materials);
    prepared.worldPositions = scene::worldPositions(mesh);

    // Area-weighted centroid of the surface (format/SPEC.md §4.1: the shell centre).
    double area = 0, emissiveArea = 0;
    Vec3 weighted;
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
        const auto& tri = mesh.triangles[t];
        const Vec3 &a = prepared.worldPositions[tri[0]], &b = prepared.worldPositions[tri[1]],
                   &c = prepared.worldPositions[tri[2]];
        const double triArea = triangleArea(a, b, c);
        area += triArea;
        weighted += (a + b + c) * (triArea / 3);
        const std::uint32_t m = mesh.triangleMaterials[t];
        if (m < scene.materials.size() && scene.materials[m].isEmissive()) emissiveArea += triArea;
    }
    if (isLight && !(emissiveArea > 0))
        throw Error(where + ": emitter has zero area (its emissive triangles are degenerate)");
    if (!(area > 0) || !std::isfinite(area)) throw Error(where + ": mesh has zero surface area");
    prepared.centre = weighted / area;
    for (const auto& tri : mesh.triangles)
        for (std::uint32_t v : tri)
            prepared.radius = std::max(prepared.radius, length(prepared.worldPositions[v] - prepared.centre));
    if (!(prepared.radius > 0)) throw Error(where + ": mesh has zero extent");

    if (log && parameters.repair) {
        const scene::RepairReport& r = prepared.repair;
        char text[512];
        std::snprintf(text, sizeof text,
                      "%s: repair: %lld vertices merged, %lld degenerate and %lld duplicate faces removed, %lld faces "
                      "flipped; %lld non-manifold edges, %lld holes, %lld self-intersections; %s",
                      where.c_str(), (long long)r.mergedVertices, (long long)r.removedDegenerateFaces,
                      (long long)r.removedDuplicateFaces, (long long)r.flippedFaces, (long long)r.nonManifoldEdges,
                      (long long)r.holes, (long long)r.selfIntersections, r.closed ? "closed" : "open");
        log(r.anyChange() ? LogLevel::Info : LogLevel::Detail, text);
        if (isLight && r.orientationChanged)
            log(LogLevel::Warning,
                          where + ": repair flipped " + std::to_string(r.flippedFaces) +
                              " faces of an emitter: this changes which side emits (use --no-repair to keep the "
                              "file's winding)");
    }
    return prepared;
}

/// SRF r_max (format/SPEC.md §5.2: an SRF is 0 beyond it): the smallest r where an upper bound of the DC
/// term, relative to its peak, falls below the cutoff. The bound is the
/// bounding sphere's cap fully lit and attenuated from its surface:
/// f(r) = (1 − √(1 − (R/r)²)) · e^(−σt·(r − R)).
double srfOuterRadius(double radius, double sigmaT, double cutoff) {
    auto fraction = [&](double r) {
        const double s = radius / r;
        return (1 - std::sqrt(std::max(0.0, 1 - s * s))) * std::exp(-sigmaT * (r - radius));
    };
    double lo = radius, hi = radius * 2;
    while (fraction(hi) > cutoff && hi < radius * 1e6) hi *= 2;
    for (int iteration = 0; iteration < 200 && hi - lo > 1e-12 * hi; ++iteration) {
        const double mid = 0.5 * (lo + hi);
        (fraction(mid) > cutoff ? lo : hi) = mid;
    }
    return hi;
}

int effectiveRays(const BakeParameters& p) { return bake::effectiveRays(p.raysPerSample); }

ShellLayout planLayout(const PreparedObject& object, const BakeParameters& p, FieldKind kind, double sigmaT,
                       const std::string& where) {
    // Defaults: format/SPEC.md §10 (the paper's layout) for the counts.
    ShellLayout layout;
    layout.centre = object.centre;
    layout.boundingRadius = object.radius;
    layout.nShells = p.nShells;
    layout.nTheta = p.nTheta;
    layout.nPhi = p.nPhi;
    // An object that fills its bounding sphere hides the fog inside it: shells
    // there would only blend the inside into the brightest fog outside.
    layout.rMin = p.rMin.value_or(fillsBoundingSphere(object) ? kRMinOutsideFilled * object.radius : 0.2 * object.radius);
    layout.rMax = p.rMax.value_or(kind == FieldKind::SourceRadiance ? srfOuterRadius(object.radius, sigmaT, p.srfCutoff)
                                                                    : 8 * object.radius);
    if (!(layout.rMin < layout.rMax))
        throw Error(where + ": r_min " + formatNumber(layout.rMin) + " m is not below r_max " +
                    formatNumber(layout.rMax) + " m");
    layout.check(where);
    return layout;
}

/// Removes temporaries left in `folder` by processes that no longer run
/// (a killed bake); a live process's temporaries are left alone, so two
/// bakers can share a folder.
void removeStaleTemporaries(const std::string& folder) {
    std::error_code ec;
    if (!fs::is_directory(folder, ec)) return;
    for (const auto& entry : fs::directory_iterator(folder, ec)) {
        const std::string name = entry.path().filename().string();
        const auto at = name.rfind(".tmp-");
        if (at == std::string::npos) continue;
        const long pid = std::strtol(name.c_str() + at + 5, nullptr, 10);
        if (pid <= 0) continue;
        if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM) continue; // still running
        fs::remove(entry.path(), ec);
    }
}

} // namespace haze::bake::detail

namespace haze::bake {

std::uint64_t estimateBakeMemory(const ShellLayout& layout, FieldKind kind, int shOrder, std::size_t triangles,
                                 std::size_t vertices) {
    const std::uint64_t samples = layout.sampleCount();
    const std::uint64_t channels = kind == FieldKind::SourceRadiance ? 3 : 1;
    const std::uint64_t coefficients = samples * channels * std::uint64_t(shOrder) * shOrder;
    // float coefficients, twice (the field and the writer's grids), two
    // double noise sums per sample, and the mesh copies plus Embree's BVH
    // (~200 bytes a triangle is generous for Embree 3's high-quality build).
    return coefficients * 4 * 2 + samples * 16 + std::uint64_t(triangles) * 256 + std::uint64_t(vertices) * 64 +
           (64u << 20);
}

} // namespace haze::bake
