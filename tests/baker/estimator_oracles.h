#pragma once
// Independent answers for the quadrature estimators' tests: the exact OOF of
// a planar or convex occluder, the attenuated SRF of a polygonal light by
// quadrature over its faces' areas, and the per-shell error measure of
// haze:projection_noise (format/SPEC.md §6.2).

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "haze/format/field.h"
#include "haze/format/sh.h"
#include "haze/scene/ray_tracer.h"
#include "projection.h"
#include "spherical_polygon.h"

namespace haze::bake::test {

/// A ProjectionTarget with its own ray tracer.
struct OwnedTarget {
    scene::RayTracer tracer;
    ProjectionTarget target;
    OwnedTarget(std::vector<Vec3> positions, std::vector<scene::Triangle> triangles, Vec3 emission,
                bool doubleSided) {
        target.positions = std::move(positions);
        target.triangles = std::move(triangles);
        target.triangleEmission.assign(target.triangles.size(), emission);
        target.triangleDoubleSided.assign(target.triangles.size(), doubleSided ? 1 : 0);
        // Area-weighted centroid and the farthest vertex, as the bake does.
        double area = 0;
        Vec3 weighted;
        for (const auto& t : target.triangles) {
            const Vec3 a = target.positions[t[0]], b = target.positions[t[1]], c = target.positions[t[2]];
            const double triangleArea = 0.5 * length(cross(b - a, c - a));
            area += triangleArea;
            weighted += (a + b + c) * (triangleArea / 3);
        }
        target.centre = weighted / area;
        for (const Vec3& p : target.positions)
            target.radius = std::max(target.radius, length(p - target.centre));
        tracer.addMesh(0, target.positions, target.triangles);
        tracer.commit();
        target.tracer = &tracer;
    }
};

inline Field makeField(const ProjectionTarget& t, FieldKind kind, int shells, int theta, int phi, double rMin,
                       double rMax, int order = 4) {
    Field f;
    f.kind = kind;
    f.shOrder = order;
    f.layout.centre = t.centre;
    f.layout.boundingRadius = t.radius;
    f.layout.nShells = shells, f.layout.nTheta = theta, f.layout.nPhi = phi;
    f.layout.rMin = rMin, f.layout.rMax = rMax;
    f.allocate();
    return f;
}

/// The exact OOF V = 1 − O of an occluder whose faces seen from `x` never
/// overlap: planar, or convex and closed (then the faces whose front faces
/// x, or all of them when x is inside). O is a disjoint union of spherical
/// triangles, each projected exactly (Wang & Ramamoorthi).
inline std::vector<double> exactOof(const ProjectionTarget& t, const Vec3& x, int order, bool convexClosed) {
    const int n = order * order;
    std::vector<double> occlusion(static_cast<std::size_t>(n), 0.0), one(static_cast<std::size_t>(n));
    bool anyFront = false;
    for (int pass = 0; pass < 2; ++pass) {
        for (const auto& tri : t.triangles) {
            const Vec3 a = t.positions[tri[0]], b = t.positions[tri[1]], c = t.positions[tri[2]];
            const bool front = dot(cross(b - a, c - a), x - a) > 0;
            if (convexClosed && pass == 0 && !front)
                continue;
            anyFront = anyFront || front;
            sphericalTriangleProjection(order, normalize(a - x), normalize(b - x), normalize(c - x),
                                        one.data());
            for (int i = 0; i < n; ++i)
                occlusion[std::size_t(i)] += one[std::size_t(i)];
        }
        if (!convexClosed || anyFront)
            break; // inside a closed convex mesh: every face, in the second pass
    }
    std::vector<double> v(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i)
        v[std::size_t(i)] = (i == 0 ? sh::kSqrt4Pi : 0.0) - occlusion[std::size_t(i)];
    return v;
}

/// The SRF of a light whose faces seen from x never hide each other (planar
/// or convex), by composite Gauss–Legendre over each visible face's area,
/// with e^(−σt·|p − x|): dω = |n·(p − x)| / |p − x|³ dA. `panels`² cells of
/// 8 × 8 points per face. 3 channels × order².
inline std::vector<double> areaSrf(const ProjectionTarget& t, const Vec3& x, double sigmaT, int order,
                                   int panels) {
    const int n = order * order;
    std::vector<double> out(std::size_t(3 * n), 0.0);
    const GaussRule01& g = gaussRule01(8);
    std::array<double, sh::kMaxOrder * sh::kMaxOrder> y{};
    for (std::size_t f = 0; f < t.triangles.size(); ++f) {
        const auto& tri = t.triangles[f];
        const Vec3 a = t.positions[tri[0]], b = t.positions[tri[1]], c = t.positions[tri[2]];
        const Vec3 normal = cross(b - a, c - a);
        const double twiceArea = length(normal);
        const Vec3 unit = normal / twiceArea;
        const double side = dot(unit, x - a);
        if (side == 0 || (side < 0 && !t.triangleDoubleSided[f]))
            continue;
        const Vec3& e = t.triangleEmission[f];
        const double emission[3] = {e.x, e.y, e.z};
        for (int ps = 0; ps < panels; ++ps)
            for (int i = 0; i < 8; ++i) {
                const double s = (ps + g.nodes[std::size_t(i)]) / panels,
                             ws = g.weights[std::size_t(i)] / panels;
                for (int pt = 0; pt < panels; ++pt)
                    for (int j = 0; j < 8; ++j) {
                        const double u = (pt + g.nodes[std::size_t(j)]) / panels,
                                     wt = g.weights[std::size_t(j)] / panels;
                        const Vec3 d = a + (b - a) * s + (c - b) * (s * u) - x;
                        const double r = length(d);
                        const double w = ws * wt * std::abs(dot(unit, d)) / (r * r * r) * twiceArea * s *
                                         std::exp(-sigmaT * r);
                        sh::evaluateBasis(order, d / r, y.data());
                        for (int ch = 0; ch < 3; ++ch)
                            for (int k = 0; k < n; ++k)
                                out[std::size_t(ch * n + k)] += emission[ch] * w * y[std::size_t(k)];
                    }
            }
    }
    return out;
}

/// Per shell, √(Σ‖baked − reference‖² / Σ DC²) over its samples and channels
/// (DC of the reference): the quantity haze:projection_noise estimates; 0
/// for a shell whose RMS DC is below 1e-9 of the largest (as recorded).
inline std::vector<double> shellErrors(const Field& baked, const std::vector<double>& reference) {
    const ShellLayout& layout = baked.layout;
    const std::size_t perShell = std::size_t(layout.nTheta) * layout.nPhi;
    const int stride = baked.sampleStride(), n = baked.coefficientCount();
    std::vector<double> error(static_cast<std::size_t>(layout.nShells)), dc(error.size()), out(error.size());
    for (int i = 0; i < layout.nShells; ++i)
        for (std::size_t s = std::size_t(i) * perShell; s < std::size_t(i + 1) * perShell; ++s) {
            for (int c = 0; c < stride; ++c) {
                const double d = baked.coefficients[s * std::size_t(stride) + std::size_t(c)] -
                                 reference[s * std::size_t(stride) + std::size_t(c)];
                error[std::size_t(i)] += d * d;
            }
            for (int ch = 0; ch < baked.channelCount(); ++ch) {
                const double v = reference[s * std::size_t(stride) + std::size_t(ch * n)];
                dc[std::size_t(i)] += v * v;
            }
        }
    const double largestDc = *std::max_element(dc.begin(), dc.end());
    for (std::size_t i = 0; i < out.size(); ++i)
        out[i] = dc[i] > 1e-18 * largestDc ? std::sqrt(error[i] / dc[i]) : 0.0;
    return out;
}

inline double largest(const std::vector<double>& v) {
    return *std::max_element(v.begin(), v.end());
}

} // namespace haze::bake::test
