#include "srf_quadrature.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "haze/format/sh.h"
#include "projection.h"
#include "spherical_polygon.h"

namespace haze::bake {
namespace {

// Precomputed occluder lists cost faces × triangles; above this the lists
// are not built and every node of a non-planar light is traced.
constexpr double kPairBudget = 4e7;
// A side with more candidate occluders than this is traced without the per-sample test.
constexpr std::size_t kMaxListed = 64;
constexpr int kMaxSubdivision = 12;
// The stored rule has at least 2 × 2 points per piece: at 1 × 1 the next
// order is hardly better, and the difference a poor measure of the error.
constexpr int kLowestOrder = 2;

} // namespace

EmitterFaces::EmitterFaces(const ProjectionTarget& target)
    : positions(target.positions), triangles(target.triangles) {
    double scale = target.radius;
    for (const Vec3& p : positions)
        scale = std::max(scale, length(p - target.centre));
    const double epsilon = 1e-9 * std::max(scale, 1e-30);
    planeNormal.resize(triangles.size());
    std::size_t largest = 0;
    double largestArea = -1;
    for (std::size_t t = 0; t < triangles.size(); ++t) {
        const auto& tri = triangles[t];
        const Vec3 a = positions[tri[0]], b = positions[tri[1]], c = positions[tri[2]];
        const Vec3 n = cross(b - a, c - a);
        const double area = 0.5 * length(n);
        planeNormal[t] = area > 0 ? n / (2 * area) : Vec3{};
        if (area > largestArea)
            largestArea = area, largest = t;
        if (!(area > 0) || target.triangleEmission[t] == Vec3{})
            continue;
        Face f;
        f.a = a, f.b = b, f.c = c;
        f.normal = planeNormal[t];
        f.offset = dot(f.normal, a);
        f.emission = target.triangleEmission[t];
        f.doubleSided = target.triangleDoubleSided[t] != 0;
        faces.push_back(f);
    }
    // A planar light (every vertex on one plane) never hides itself.
    bool planar = largestArea > 0;
    if (planar) {
        const Vec3 n = planeNormal[largest];
        const double offset = dot(n, positions[triangles[largest][0]]);
        for (const auto& tri : triangles)
            for (std::uint32_t v : tri)
                planar = planar && std::abs(dot(n, positions[v]) - offset) <= epsilon;
    }
    if (planar)
        return;
    const bool listed = double(faces.size()) * double(triangles.size()) <= kPairBudget;
    for (Face& f : faces) {
        if (!listed) {
            f.frontAll = true;
            f.backAll = f.doubleSided;
            mayOccludeItself = true;
            continue;
        }
        for (std::size_t t = 0; t < triangles.size(); ++t) {
            bool front = false, back = false;
            for (std::uint32_t v : triangles[t]) {
                const double s = dot(f.normal, positions[v]) - f.offset;
                front = front || s > epsilon;
                back = back || s < -epsilon;
            }
            if (front)
                f.frontOccluders.push_back(std::uint32_t(t));
            if (back && f.doubleSided)
                f.backOccluders.push_back(std::uint32_t(t));
        }
        if (f.frontOccluders.size() > kMaxListed)
            f.frontAll = true, f.frontOccluders.clear();
        if (f.backOccluders.size() > kMaxListed)
            f.backAll = true, f.backOccluders.clear();
        mayOccludeItself = mayOccludeItself || f.frontAll || f.backAll || !f.frontOccluders.empty() ||
                           !f.backOccluders.empty();
    }
}

SrfQuadrature::SrfQuadrature(const EmitterFaces& faces, const scene::RayTracer& tracer, int order,
                             double sigmaT, double kappa, int maxPoints)
    : mFaces(faces), mTracer(tracer), mOrder(order), mSigmaT(sigmaT), mKappa(kappa),
      mMaxPoints(std::clamp(maxPoints, 2, kMaxGaussPoints)), mActiveOf(faces.faces.size(), -1) {}

bool SrfQuadrature::mayBeHidden(const EmitterFaces::Face& face, bool front, const Vec3& point) const {
    if (front ? face.frontAll : face.backAll)
        return true;
    const auto& candidates = front ? face.frontOccluders : face.backOccluders;
    for (std::uint32_t g : candidates) {
        const Vec3& n = mFaces.planeNormal[g];
        if (n == Vec3{})
            continue;
        const double offset = dot(n, mFaces.positions[mFaces.triangles[g][0]]);
        const double side = dot(n, point) - offset;
        if (side == 0)
            continue; // rays from a point in g's plane meet g edge-on only
        // Every segment from the point to the face stays on the point's side
        // of g's plane when the whole face does: then g cannot cut it.
        const double tolerance = 1e-9 * (std::abs(offset) + length(point) + 1e-30);
        bool beyond = false;
        for (const Vec3* v : {&face.a, &face.b, &face.c}) {
            const double s = dot(n, *v) - offset;
            beyond = beyond || (side > 0 ? s < -tolerance : s > tolerance);
        }
        if (beyond)
            return true;
    }
    return false;
}

void SrfQuadrature::subdivide(const Vec3& a, const Vec3& b, const Vec3& c, std::uint32_t face, int depth) {
    const double edge = std::max({length(b - a), length(c - b), length(a - c)});
    const Vec3 centre = (a + b + c) / 3;
    const double radius = std::max({length(a - centre), length(b - centre), length(c - centre)});
    const double distance =
        std::max(mActive[std::size_t(mActiveOf[face])].height, length(centre - mPoint) - radius);
    if (edge > mKappa * distance && depth < kMaxSubdivision) {
        const Vec3 ab = (a + b) / 2, bc = (b + c) / 2, ca = (c + a) / 2;
        subdivide(a, ab, ca, face, depth + 1);
        subdivide(ab, b, bc, face, depth + 1);
        subdivide(ca, bc, c, face, depth + 1);
        subdivide(ab, bc, ca, face, depth + 1);
        return;
    }
    mPieces.push_back({normalize(a - mPoint), normalize(b - mPoint), normalize(c - mPoint), face});
}

void SrfQuadrature::gaussSums(int n, std::vector<double>& sums, QuadratureCounters& counters) {
    const int count = mOrder * mOrder;
    std::fill(sums.begin(), sums.end(), 0.0);
    const GaussRule01& rule = gaussRule01(n);
    std::array<double, sh::kMaxOrder * sh::kMaxOrder> y{};
    std::vector<Vec3> nodes(std::size_t(n) * n);
    std::vector<double> weights(std::size_t(n) * n), distances(std::size_t(n) * n);
    for (const Piece& piece : mPieces) {
        const SphericalTriangleMap map(piece.a, piece.b, piece.c);
        if (!(map.area() > 0))
            continue;
        const int activeIndex = mActiveOf[piece.face];
        const Active& active = mActive[std::size_t(activeIndex)];
        const EmitterFaces::Face& face = mFaces.faces[piece.face];
        for (int i = 0; i < n; ++i) {
            const Vec3 edgePoint = map.edgePoint(rule.nodes[std::size_t(i)]);
            for (int j = 0; j < n; ++j) {
                const double eta = rule.nodes[std::size_t(j)];
                const Vec3 d = map.point(edgePoint, eta * eta);
                const std::size_t k = std::size_t(i) * n + std::size_t(j);
                nodes[k] = d;
                weights[k] =
                    rule.weights[std::size_t(i)] * rule.weights[std::size_t(j)] * 2 * eta * map.area();
                distances[k] = active.height / std::max(std::abs(dot(face.normal, d)), 1e-300);
            }
        }
        const std::size_t total = std::size_t(n) * n;
        counters.nodes += std::int64_t(total);
        if (active.traced) {
            mRays.resize(total);
            mOccluded.resize(total);
            for (std::size_t k = 0; k < total; ++k) {
                scene::Ray& ray = mRays[k];
                ray.origin[0] = float(mPoint.x), ray.origin[1] = float(mPoint.y),
                ray.origin[2] = float(mPoint.z);
                ray.direction[0] = float(nodes[k].x), ray.direction[1] = float(nodes[k].y),
                ray.direction[2] = float(nodes[k].z);
                ray.tNear = 0;
                ray.tFar = float(distances[k] * (1 - 1e-4)); // short of the face itself
            }
            mTracer.occluded(std::span<const scene::Ray>(mRays.data(), total),
                             std::span<std::uint8_t>(mOccluded.data(), total));
            counters.rays += std::int64_t(total);
        }
        double* out = sums.data() + std::size_t(activeIndex) * std::size_t(count);
        for (std::size_t k = 0; k < total; ++k) {
            double value = std::exp(-mSigmaT * distances[k]) - active.centreDecay;
            if (active.traced && mOccluded[k])
                value = 0;
            if (value == 0)
                continue;
            sh::evaluateBasis(mOrder, nodes[k], y.data());
            const double w = weights[k] * value;
            for (int c = 0; c < count; ++c)
                out[c] += w * y[std::size_t(c)];
        }
    }
}

void SrfQuadrature::project(const Vec3& point, double tolerance, double* out, double* error,
                            QuadratureCounters& counters) {
    const int count = mOrder * mOrder;
    std::fill(out, out + 3 * count, 0.0);
    std::fill(error, error + 3 * count, 0.0);
    mPoint = point;
    mPieces.clear();
    for (const Active& a : mActive)
        mActiveOf[a.face] = -1;
    mActive.clear();
    std::array<double, sh::kMaxOrder * sh::kMaxOrder> exact{};
    for (std::uint32_t f = 0; f < mFaces.faces.size(); ++f) {
        const EmitterFaces::Face& face = mFaces.faces[f];
        const double side = dot(face.normal, point) - face.offset;
        if (!(std::abs(side) > 1e-12 * (std::abs(face.offset) + length(point))))
            continue; // edge-on: no solid angle
        const bool front = side > 0;
        if (!front && !face.doubleSided)
            continue;
        const Vec3 a = normalize(face.a - point), b = normalize(face.b - point),
                   c = normalize(face.c - point);
        if (!(sphericalTriangleArea(a, b, c) > 0))
            continue;
        Active active;
        active.face = f;
        active.height = std::abs(side);
        active.traced = mFaces.mayOccludeItself && mayBeHidden(face, front, point);
        active.centreDecay = 0;
        if (!active.traced) {
            // The exact part: the face's projection at the centroid's attenuation.
            const double decay = std::exp(-mSigmaT * length((face.a + face.b + face.c) / 3 - point));
            active.centreDecay = decay;
            sphericalTriangleProjection(mOrder, a, b, c, exact.data());
            const double emission[3] = {face.emission.x, face.emission.y, face.emission.z};
            for (int ch = 0; ch < 3; ++ch)
                for (int i = 0; i < count; ++i)
                    out[ch * count + i] += emission[ch] * decay * exact[std::size_t(i)];
            ++counters.faces;
            if (mSigmaT == 0)
                continue; // the remainder is zero: exact
        }
        mActiveOf[f] = int(mActive.size());
        mActive.push_back(active);
        subdivide(face.a, face.b, face.c, f, 0);
    }
    if (mActive.empty())
        return;

    // The remainder (or, for traced faces, everything): orders n and n + 1
    // until they agree to the tolerance; the n-point sums are kept.
    std::vector<double> lower(mActive.size() * std::size_t(count)), higher(lower.size());
    gaussSums(kLowestOrder, lower, counters);
    std::array<double, 3 * sh::kMaxOrder * sh::kMaxOrder> difference{};
    for (int n = kLowestOrder;; ++n) {
        gaussSums(n + 1, higher, counters);
        std::fill(difference.begin(), difference.end(), 0.0);
        for (std::size_t a = 0; a < mActive.size(); ++a) {
            const Vec3& e = mFaces.faces[mActive[a].face].emission;
            const double emission[3] = {e.x, e.y, e.z};
            for (int i = 0; i < count; ++i) {
                const double d = lower[a * std::size_t(count) + std::size_t(i)] -
                                 higher[a * std::size_t(count) + std::size_t(i)];
                for (int ch = 0; ch < 3; ++ch)
                    difference[std::size_t(ch * count + i)] += emission[ch] * d;
            }
        }
        double squared = 0;
        for (int k = 0; k < 3 * count; ++k)
            squared += difference[std::size_t(k)] * difference[std::size_t(k)];
        if (std::sqrt(squared) <= tolerance || n + 1 >= mMaxPoints)
            break;
        std::swap(lower, higher);
    }
    for (std::size_t a = 0; a < mActive.size(); ++a) {
        const Vec3& e = mFaces.faces[mActive[a].face].emission;
        const double emission[3] = {e.x, e.y, e.z};
        for (int ch = 0; ch < 3; ++ch)
            for (int i = 0; i < count; ++i)
                out[ch * count + i] += emission[ch] * lower[a * std::size_t(count) + std::size_t(i)];
    }
    std::copy(difference.begin(), difference.begin() + 3 * count, error);
}

} // namespace haze::bake
