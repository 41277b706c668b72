// The reference method (docs/method.md §5): Monte Carlo single scattering with
// Embree, the integrand of docs/method.md §2 without any field.
//
// Per pixel (one primary ray through the pixel centre), spp samples, each:
// - airlight f(t, ω) = σs·ρ(ω·v)·L_e·e^(−σt(t+d)) over the distance t along
//   the view ray v and the direction ω at x = o + t·v (d: distance from x to
//   the emitter along ω), by strategies combined with the balance heuristic
//   (Veach 1997); the default set is A, C, D:
//   (A) an emitter point y over all emitting triangles with probability
//       ∝ area · luminance(L_e) (× 2 for doubleSided), i.e. a light by power
//       and a point on it by area, then a distance t on [0, t_hit) by
//       equiangular sampling toward y (Kulla & Fajardo 2012), and a shadow
//       ray x → y through every object (the emitter too, tFar = d·(1 − 1e−4));
//   (B) a light by the same power, t equiangular toward its bounding
//       sphere's centre, and ω uniform in the cone the sphere subtends at x,
//       traced to its first hit (which must be an emitting side of that
//       light). (A) alone has unbounded variance where x comes close to the
//       emitter (rays that end on a light); (B) is bounded there;
//   (C) a light by power, t by its phase distance q_l (class PhaseDistance:
//       ∝ the lobe's integral over the light's bounding cone × transmittance,
//       tabulated in the equiangular angle), ω from the Henyey–Greenstein
//       lobe about v (exact inverse CDF), traced to its first hit, which may
//       be an emitting side of any light: the strategy for a lobe narrower
//       than the light (x near a light in front of it);
//   (D) a light by power, t by q_l, ω uniform in its cone as in (B): (B) with
//       the phase lobe in the distance, which equiangular sampling ignores
//       (at g = 0.9 the lobe spans 2600×); at g = 0 q_l is (B)'s equiangular
//       density times transmittance, so (D) replaces (B) in the default set.
//   Densities, all in the measure dt·dω (solid angle at x), for a path that
//   reaches the emitting triangle e of light l at y = x + d·ω:
//     pA = eq_y(t) · P_e/area_e · d²/cosθ_e,    pB = P_l · eq_l(t) · cone_l(x, ω),
//     pC = Σ_l' P_l' · q_l'(t) · ρ(ω·v),        pD = P_l · q_l(t) · cone_l(x, ω),
//   where (B) and (D) count a hit only on the light they picked (so their
//   density for light l has one term) and (C) counts any (so its density
//   sums over the light it picked for t). Every sample of every strategy
//   adds f / (sum of the set's densities at its (t, ω)); each set that
//   contains A or B covers every path, so each is unbiased.
// - surface: the point y of (A) lights the primary hit (Lambertian
//   baseColor/π, shadow ray, e^(−σt(t_hit + d)));
// plus the visible emitter's own radiance e^(−σt·t_hit)·L_e (deterministic).
//
// Sample numbers come from a rank-1 lattice (Kronecker sequence of the
// generalised golden ratio, Roberts 2018) in 4-D, one per strategy group
// (see kAlpha), Cranley–Patterson shifted per pixel by a hash of (seed,
// pixel index, dimension): deterministic per seed, independent of the
// thread count, stratified in every dimension, and unbiased (the random
// shift) so that different seeds give independent estimates whose spread
// measures the error.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "haze/format/error.h"
#include "render_internal.h"

namespace haze::view {

using detail::PrimaryHit;

namespace {

constexpr double kPi = 3.14159265358979323846;

struct EmitterTriangle {
    Vec3 p0, e1, e2; // p0, p1 − p0, p2 − p0 (world)
    Vec3 normal;     // unit, counter-clockwise
    Vec3 emission;
    double area = 0;
    bool doubleSided = false;
    std::uint32_t light = 0; // index into Emitters::lights
};

// One emissive object: its power share and bounding sphere (strategy B).
struct LightBound {
    std::uint32_t object = 0;
    double probability = 0;
    Vec3 centre;
    double radius = 0;
};

struct Emitters {
    std::vector<EmitterTriangle> triangles;
    std::vector<double> cdf; // inclusive, normalised to 1
    std::vector<double> probability;
    std::vector<LightBound> lights;
    std::vector<double> lightCdf;
    /// Per object, per triangle: index into triangles, or −1.
    std::vector<std::vector<std::int32_t>> triangleIndex;
    bool empty() const { return triangles.empty(); }

    std::size_t pickLight(double u) const {
        return std::min<std::size_t>(std::size_t(std::upper_bound(lightCdf.begin(), lightCdf.end(), u) - lightCdf.begin()),
                                     lightCdf.size() - 1);
    }

    // Chooses a triangle with u ∈ [0, 1) and returns u rescaled to [0, 1).
    std::size_t pick(double u, double& rest) const {
        const std::size_t i = std::min<std::size_t>(
            std::size_t(std::upper_bound(cdf.begin(), cdf.end(), u) - cdf.begin()), cdf.size() - 1);
        const double lo = i == 0 ? 0.0 : cdf[i - 1];
        rest = probability[i] > 0 ? std::clamp((u - lo) / probability[i], 0.0, 0.99999999999) : 0.0;
        return i;
    }
};

double luminance(const Vec3& c) { return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z; }

Emitters collectEmitters(const detail::SceneGeometry& geometry) {
    Emitters out;
    const scene::Scene& scene = geometry.scene();
    std::vector<double> weights;
    out.triangleIndex.resize(scene.objects.size());
    for (std::uint32_t o = 0; o < scene.objects.size(); ++o) {
        const scene::Object& object = scene.objects[o];
        const std::vector<Vec3>& p = geometry.positions(o);
        out.triangleIndex[o].assign(object.triangles.size(), -1);
        Vec3 lo(1e300, 1e300, 1e300), hi(-1e300, -1e300, -1e300);
        const std::size_t first = out.triangles.size();
        for (std::uint32_t t = 0; t < object.triangles.size(); ++t) {
            const scene::Material& m = geometry.material(o, t);
            if (!m.isEmissive()) continue;
            const scene::Triangle& tri = object.triangles[t];
            EmitterTriangle e;
            e.p0 = p[tri[0]];
            e.e1 = p[tri[1]] - e.p0;
            e.e2 = p[tri[2]] - e.p0;
            const Vec3 c = cross(e.e1, e.e2);
            e.area = 0.5 * length(c);
            if (!(e.area > 0)) continue;
            e.normal = c / (2 * e.area);
            e.emission = m.emission;
            e.doubleSided = m.doubleSided;
            e.light = std::uint32_t(out.lights.size());
            double lum = luminance(m.emission);
            if (!(lum > 0)) lum = (m.emission.x + m.emission.y + m.emission.z) / 3;
            weights.push_back(e.area * lum * (m.doubleSided ? 2.0 : 1.0));
            out.triangleIndex[o][t] = std::int32_t(out.triangles.size());
            out.triangles.push_back(e);
            for (int k = 0; k < 3; ++k)
                for (int a = 0; a < 3; ++a) {
                    lo[a] = std::min(lo[a], p[tri[std::size_t(k)]][a]);
                    hi[a] = std::max(hi[a], p[tri[std::size_t(k)]][a]);
                }
        }
        if (out.triangles.size() == first) continue;
        LightBound light;
        light.object = o;
        light.centre = (lo + hi) * 0.5;
        for (std::size_t i = first; i < out.triangles.size(); ++i) {
            const EmitterTriangle& e = out.triangles[i];
            for (const Vec3& q : {e.p0, e.p0 + e.e1, e.p0 + e.e2})
                light.radius = std::max(light.radius, length(q - light.centre));
        }
        light.radius *= 1 + 1e-6;
        out.lights.push_back(light);
    }
    double total = 0;
    for (double w : weights) total += w;
    double running = 0;
    for (std::size_t i = 0; i < weights.size(); ++i) {
        running += weights[i];
        out.cdf.push_back(running / total);
        out.probability.push_back(weights[i] / total);
        out.lights[out.triangles[i].light].probability += weights[i] / total;
    }
    if (!out.cdf.empty()) out.cdf.back() = 1.0;
    running = 0;
    for (const LightBound& l : out.lights) out.lightCdf.push_back(running += l.probability);
    if (!out.lightCdf.empty()) out.lightCdf.back() = 1.0;
    return out;
}

// Equiangular sampling of t ∈ [0, tMax) toward point p (Kulla & Fajardo 2012).
struct Equiangular {
    double delta, dd, thetaA, thetaB;
    Equiangular(const Vec3& origin, const Vec3& v, const Vec3& p, double tMax) {
        delta = dot(p - origin, v);
        dd = std::max(length(p - origin - v * delta), 1e-7 * (1 + std::abs(delta)));
        thetaA = std::atan2(-delta, dd);
        thetaB = std::isfinite(tMax) ? std::atan2(tMax - delta, dd) : 0.5 * kPi;
    }
    bool valid() const { return thetaB > thetaA; }
    double sample(double u) const { return delta + dd * std::tan(thetaA + std::min(u, 1 - 1e-12) * (thetaB - thetaA)); }
    double pdf(double t) const { return dd / ((thetaB - thetaA) * (dd * dd + (t - delta) * (t - delta))); }
};

// Density of strategy B's direction at x (solid angle): uniform in the cone
// of the light's bounding sphere, or over the sphere when x is inside it.
double coneDensity(const LightBound& l, const Vec3& x, const Vec3& w) {
    const Vec3 toC = l.centre - x;
    const double r2 = dot(toC, toC);
    if (r2 <= l.radius * l.radius) return 1 / (4 * kPi);
    const double cosMax = std::sqrt(1 - l.radius * l.radius / r2);
    if (dot(toC, w) < cosMax * std::sqrt(r2)) return 0;
    return 1 / (2 * kPi * (1 - cosMax));
}

std::uint64_t mix64(std::uint64_t z) {
    z += 0x9e3779b97f4a7c15ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}
double toUnit(std::uint64_t bits) { return double(bits >> 11) * (1.0 / 9007199254740992.0); }

// Sample numbers: strategies A and B share the 4 numbers u0..u3 of a rank-1
// lattice, C has u4..u7 and D u8..u11. Each group of four is the same 4-D
// Kronecker lattice α_k = φ_4^−(k+1), φ_4 = 1.1673039782614187 the real root
// of x^5 = x + 1 (Roberts' R_d, 2018), with its own Cranley–Patterson shift.
// Not R_12 over all twelve: φ_12 = 1.0570505752212284 puts α_0 = 0.946 and
// α_1 = 0.895 ≈ α_0², so 2α_0 − α_1 ≈ 1 and the (u1, u2) pairs of a few
// hundred samples lie on a few stripes (the error at 1024 spp fell only
// 2.6× from 64 spp instead of 4×); each 4-D group keeps R_4's projections.
constexpr int kLatticeDimensions = 4;
constexpr int kDimensions = 12;
const double kAlpha[kLatticeDimensions] = {0.8566748838545029, 0.733891856627126, 0.6287067210378086,
                                           0.53859725722361};

double henyeyGreenstein(double g, double mu) {
    const double denom = 1 + g * g - 2 * g * mu;
    return (1 - g * g) / (4 * kPi * denom * std::sqrt(denom));
}

// P(ω·axis ≤ μ) under HG(g): (1 − g)(1 + μ) / (s(1 + g + s)), s = √(1 + g² − 2gμ)
// (the usual form without its 1/g).
double henyeyGreensteinCdf(double g, double mu) {
    const double s = std::sqrt(1 + g * g - 2 * g * mu);
    return std::clamp((1 - g) * (1 + mu) / (s * (1 + g + s)), 0.0, 1.0);
}

// μ = ω·axis distributed as HG(g, μ): the exact inverse CDF, written as
// μ = (2(1 + g²)·u·(1 − g + g·u) − (1 − g)²) / (1 − g + 2g·u)², which has no
// 1/g (so no cancellation as g → 0, where it is 2u − 1) and stays accurate
// for |g| near 1 (the denominator is ≥ (1 − |g|)²).
double sampleHenyeyGreenstein(double g, double u) {
    const double a = 1 - g, k = a + 2 * g * u;
    return std::clamp((2 * (1 + g * g) * u * (a + g * u) - a * a) / (k * k), -1.0, 1.0);
}

// A unit direction at angle acos(μ) from the unit axis, azimuth 2π·u.
Vec3 aroundAxis(const Vec3& axis, double mu, double u) {
    const Vec3 helper = std::abs(axis.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    const Vec3 b1 = normalize(cross(helper, axis)), b2 = cross(axis, b1);
    const double phi = 2 * kPi * u, sr = std::sqrt(std::max(0.0, 1 - mu * mu));
    return normalize(axis * mu + b1 * (sr * std::cos(phi)) + b2 * (sr * std::sin(phi)));
}

// Strategies C and D: distance density toward one light along the pixel's
// ray, piecewise constant in the equiangular angle θ (t = δ + D·tan θ, so
// the light's solid angle × dt/dθ is nearly constant) and ∝ e^(−σt(t + r))
// times the largest phase value over the light's bounding cone times its
// solid angle × dt/dθ: the t-marginal of the integrand for a light small
// against the lobe, which equiangular sampling (∝ solid angle only) misses
// by the whole range of the lobe (≈ 2600× at g = 0.9). Any positive density
// would stay unbiased (B covers every t); this one only has to be close.
class PhaseDistance {
public:
    static constexpr int kBins = 64;

    PhaseDistance(const Equiangular& eq, double radius, double sigmaT, double g) : mEq(eq) {
        if (!eq.valid()) return;
        mWidth = (eq.thetaB - eq.thetaA) / kBins;
        const auto h = [&](double theta) {
            const double c = std::cos(theta), sn = std::sin(theta);
            if (!(c > 0)) return 0.0;
            const double r = eq.dd / c, t = eq.delta + r * sn;
            const double transmittance = sigmaT > 0 ? (std::isfinite(t) ? std::exp(-sigmaT * (t + r)) : 0.0) : 1.0;
            // The angle φ between the lobe's peak (v, or −v for g < 0) and
            // x → centre has cos φ = ∓sin θ, sin φ = cos θ.
            const double cosPhi = g >= 0 ? -sn : sn;
            double solidAngle = 4 * kPi, cosPhiMin = 1, capMass = 1;
            if (r > radius) {
                const double x = radius * radius / (r * r), cosAlpha = std::sqrt(1 - x);
                solidAngle = 2 * kPi * x / (1 + cosAlpha);
                // cos(max(0, φ − α)): the cone's direction nearest the peak.
                if (cosPhi < cosAlpha) cosPhiMin = cosPhi * cosAlpha + c * (radius / r);
                capMass = 1 - henyeyGreensteinCdf(std::abs(g), cosAlpha);
            }
            // ∫ of the lobe over the cone: at most (its largest value × the
            // solid angle) and at most the lobe's mass in a cone of the same
            // size about its peak (what a light close to x receives).
            const double lobe = std::min(henyeyGreenstein(std::abs(g), cosPhiMin) * solidAngle, capMass);
            return lobe * r * r / eq.dd * transmittance;
        };
        double running = 0, left = h(eq.thetaA);
        for (int i = 0; i < kBins; ++i) {
            const double t0 = eq.thetaA + i * mWidth;
            const double right = h(t0 + mWidth);
            mMass[i] = (left + 4 * h(t0 + 0.5 * mWidth) + right) / 6; // Simpson: do not miss a narrow lobe
            running += mMass[i];
            mCdf[i] = running;
            left = right;
        }
        if (!(running > 0) || !std::isfinite(running)) return;
        for (int i = 0; i < kBins; ++i) {
            mMass[i] /= running;
            mCdf[i] /= running;
        }
        mCdf[kBins - 1] = 1;
        mValid = true;
    }
    bool valid() const { return mValid; }
    double sample(double u) const {
        const int i = std::min(int(std::upper_bound(mCdf.begin(), mCdf.end(), u) - mCdf.begin()), kBins - 1);
        const double lo = i == 0 ? 0.0 : mCdf[std::size_t(i - 1)];
        const double f = std::clamp((u - lo) / mMass[std::size_t(i)], 0.0, 1 - 1e-12);
        return mEq.delta + mEq.dd * std::tan(mEq.thetaA + (i + f) * mWidth);
    }
    double pdf(double t) const {
        if (!mValid) return 0;
        const double theta = std::atan2(t - mEq.delta, mEq.dd);
        if (!(theta >= mEq.thetaA && theta <= mEq.thetaB)) return 0;
        const int i = std::clamp(int((theta - mEq.thetaA) / mWidth), 0, kBins - 1);
        return mMass[std::size_t(i)] / mWidth * mEq.dd / (mEq.dd * mEq.dd + (t - mEq.delta) * (t - mEq.delta));
    }

private:
    Equiangular mEq;
    double mWidth = 0;
    std::array<double, kBins> mMass{}, mCdf{};
    bool mValid = false;
};

/// What every sample of every pixel shares.
struct ReferenceScene {
    const detail::SceneGeometry& geometry;
    const Emitters& emitters;
    Vec3 origin;
    double sigmaT, sigmaS, g;
    unsigned strategies;
};

bool has(unsigned strategies, detail::ReferenceStrategy s) { return (strategies & unsigned(s)) != 0; }

/// One pixel's primary ray: direction v, surface at tHit (∞ when none), and
/// per light the distance samplers toward its bounding sphere's centre.
struct PixelRay {
    Vec3 v;
    double tHit;
    std::vector<Equiangular> toCentre;  // strategy B
    std::vector<PhaseDistance> byPhase; // strategies C and D (empty when neither is on)

    PixelRay(const ReferenceScene& r, const Vec3& v_, double tHit_) : v(v_), tHit(tHit_) {
        const bool phase = has(r.strategies, detail::kStrategyPhase) || has(r.strategies, detail::kStrategyPhaseCone);
        for (const LightBound& l : r.emitters.lights) {
            toCentre.emplace_back(r.origin, v, l.centre, tHit);
            if (phase) byPhase.emplace_back(toCentre.back(), l.radius, r.sigmaT, r.g);
        }
    }
};

/// A point x = o + t·v and a direction w from it that reaches the emitting
/// side of triangle `e` (light `e.light`) at distance `dist`, cosine cosE.
struct Path {
    double t;
    Vec3 x, w;
    const EmitterTriangle* e;
    std::size_t triangle;
    double dist, cosE;
};

// The sum of the densities (solid angle at x × density of t) with which every
// enabled strategy produces `p` as a contribution of its light:
//   pA = eq_y(t) · P_tri/area · d²/cosE             (y = x + d·w)
//   pB = P_l · eq_c(l)(t) · cone_l(x, w)
//   pC = Σ_l' P_l' · q_l'(t) · HG(g, v·w)            (C keeps a hit on any light)
//   pD = P_l · q_l(t) · cone_l(x, w)
double densitySum(const ReferenceScene& r, const PixelRay& ray, const Path& p, const Equiangular* toY) {
    const LightBound& lb = r.emitters.lights[p.e->light];
    double sum = 0;
    if (has(r.strategies, detail::kStrategyArea)) {
        const double eqY = toY ? toY->pdf(p.t) : Equiangular(r.origin, ray.v, p.x + p.w * p.dist, ray.tHit).pdf(p.t);
        sum += eqY * r.emitters.probability[p.triangle] / p.e->area * p.dist * p.dist / p.cosE;
    }
    if (has(r.strategies, detail::kStrategyCone))
        sum += lb.probability * ray.toCentre[p.e->light].pdf(p.t) * coneDensity(lb, p.x, p.w);
    if (has(r.strategies, detail::kStrategyPhase)) {
        double q = 0;
        for (std::size_t l = 0; l < r.emitters.lights.size(); ++l)
            q += r.emitters.lights[l].probability * ray.byPhase[l].pdf(p.t);
        sum += q * henyeyGreenstein(r.g, dot(p.w, ray.v));
    }
    if (has(r.strategies, detail::kStrategyPhaseCone))
        sum += lb.probability * ray.byPhase[p.e->light].pdf(p.t) * coneDensity(lb, p.x, p.w);
    return sum;
}

// The balance-heuristic contribution of a path sampled by any strategy.
Vec3 contribution(const ReferenceScene& r, const PixelRay& ray, const Path& p, const Equiangular* toY = nullptr) {
    const double density = densitySum(r, ray, p, toY);
    if (!(density > 0)) return {};
    return p.e->emission *
           (r.sigmaS * henyeyGreenstein(r.g, dot(p.w, ray.v)) * std::exp(-r.sigmaT * (p.t + p.dist)) / density);
}

// Airlight, strategy A: y by area, t equiangular toward y, a shadow ray.
Vec3 airlightByArea(const ReferenceScene& r, const PixelRay& ray, std::size_t ti, const Vec3& y, double u3) {
    const EmitterTriangle& e = r.emitters.triangles[ti];
    const Equiangular eq(r.origin, ray.v, y, ray.tHit);
    if (!eq.valid()) return {};
    const double t = eq.sample(u3);
    const Vec3 x = r.origin + ray.v * t;
    Vec3 w = y - x;
    const double dist = length(w);
    if (!(dist > 0 && std::isfinite(t))) return {};
    w = w / dist;
    double cosE = -dot(e.normal, w);
    if (e.doubleSided) cosE = std::abs(cosE);
    if (!(cosE > 0) || r.geometry.tracer().occluded(detail::makeRay(x, w, 0.f, float(dist * (1 - 1e-4))))) return {};
    return contribution(r, ray, Path{t, x, w, &e, ti, dist, cosE}, &eq);
}

// A direction in the cone the bounding sphere of `lb` subtends from x (any
// direction from inside it), from two uniform numbers.
Vec3 coneDirection(const LightBound& lb, const Vec3& x, double u1, double u2) {
    const Vec3 toC = lb.centre - x;
    const double r2 = dot(toC, toC);
    const double phi = 2 * kPi * u2;
    if (r2 <= lb.radius * lb.radius) {
        const double z = 1 - 2 * u1, sr = std::sqrt(std::max(0.0, 1 - z * z));
        return Vec3(sr * std::cos(phi), sr * std::sin(phi), z);
    }
    const double cosMax = std::sqrt(1 - lb.radius * lb.radius / r2);
    const double z = 1 - u1 * (1 - cosMax), sr = std::sqrt(std::max(0.0, 1 - z * z));
    const Vec3 axis = toC / std::sqrt(r2);
    const Vec3 helper = std::abs(axis.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    const Vec3 b1 = normalize(cross(helper, axis)), b2 = cross(axis, b1);
    return normalize(axis * z + b1 * (sr * std::cos(phi)) + b2 * (sr * std::sin(phi)));
}

// Traces x → w to its first hit; the contribution when that is an emitting
// side of an emitter (of light `onlyLight` unless it is −1).
Vec3 airlightAlong(const ReferenceScene& r, const PixelRay& ray, double t, const Vec3& w, std::int64_t onlyLight) {
    if (!std::isfinite(t)) return {};
    const Vec3 x = r.origin + ray.v * t;
    const scene::Hit lh = r.geometry.tracer().intersect(detail::makeRay(x, w, 0.f, detail::kInfinity));
    if (!lh.hit()) return {};
    const std::int32_t ei = r.emitters.triangleIndex[lh.geometryId][lh.primitiveId];
    if (ei < 0) return {};
    const EmitterTriangle& eh = r.emitters.triangles[std::size_t(ei)];
    if (onlyLight >= 0 && eh.light != std::uint32_t(onlyLight)) return {};
    double cosE = -dot(eh.normal, w);
    if (eh.doubleSided) cosE = std::abs(cosE);
    if (!(cosE > 0 && (lh.frontFacing || eh.doubleSided))) return {};
    return contribution(r, ray, Path{t, x, w, &eh, std::size_t(ei), double(lh.t), cosE});
}

// Airlight, strategy B: a light by power, t equiangular toward its bounding
// sphere, a direction in the cone it subtends.
Vec3 airlightByCone(const ReferenceScene& r, const PixelRay& ray, const double* u) {
    const std::size_t l = r.emitters.pickLight(u[0]);
    const Equiangular& eq = ray.toCentre[l];
    if (!eq.valid()) return {};
    const double t = eq.sample(u[3]);
    const Vec3 x = r.origin + ray.v * t;
    return airlightAlong(r, ray, t, coneDirection(r.emitters.lights[l], x, u[1], u[2]), std::int64_t(l));
}

// Airlight, strategy C: a light by power, t by its phase distance, w by the
// Henyey–Greenstein lobe around v; a hit on any light counts.
Vec3 airlightByPhase(const ReferenceScene& r, const PixelRay& ray, const double* u) {
    const PhaseDistance& q = ray.byPhase[r.emitters.pickLight(u[0])];
    if (!q.valid()) return {};
    return airlightAlong(r, ray, q.sample(u[1]), aroundAxis(ray.v, sampleHenyeyGreenstein(r.g, u[2]), u[3]), -1);
}

// Airlight, strategy D: a light by power, t by its phase distance, w in the
// cone of its bounding sphere.
Vec3 airlightByPhaseCone(const ReferenceScene& r, const PixelRay& ray, const double* u) {
    const std::size_t l = r.emitters.pickLight(u[0]);
    const PhaseDistance& q = ray.byPhase[l];
    if (!q.valid()) return {};
    const double t = q.sample(u[1]);
    const Vec3 x = r.origin + ray.v * t;
    return airlightAlong(r, ray, t, coneDirection(r.emitters.lights[l], x, u[2], u[3]), std::int64_t(l));
}

// Surface: direct light from y at the surface point xs (unscaled by albedo).
Vec3 surfaceFromPoint(const ReferenceScene& r, const Vec3& xs, const Vec3& normal, double eps,
                      const EmitterTriangle& e, const Vec3& y, double pdfY) {
    // From the offset origin, so that the shadow ray ends exactly at y.
    const Vec3 o = xs + normal * eps;
    Vec3 w = y - o;
    const double dist = length(w);
    if (!(dist > 0)) return {};
    w = w / dist;
    const double cosS = dot(normal, w);
    double cosE = -dot(e.normal, w);
    if (e.doubleSided) cosE = std::abs(cosE);
    if (!(cosS > 0 && cosE > 0)) return {};
    const float tFar = float(dist * (1 - 1e-4));
    if (r.geometry.tracer().occluded(detail::makeRay(o, w, 0.f, tFar))) return {};
    const double f = cosS * cosE * std::exp(-r.sigmaT * dist) / (kPi * dist * dist * pdfY);
    return e.emission * f;
}

/// The four layers of one pixel.
struct PixelValue {
    Vec3 airlight, surface;
    float depth = detail::kInfinity;
};

PixelValue shadePixel(const ReferenceScene& r, const PinholeCamera& camera, int px, int py, std::size_t pixel,
                      int spp, std::uint64_t seedHash) {
    const Vec3 v = camera.pixelDirection(px, py);
    const scene::Hit h = r.geometry.tracer().intersect(detail::makeRay(r.origin, v, 0.f, detail::kInfinity));
    PrimaryHit hit;
    if (h.hit() && std::isfinite(h.t)) {
        hit.t = h.t;
        hit.object = h.geometryId;
        hit.triangle = h.primitiveId;
        hit.frontFacing = h.frontFacing;
    }
    const bool surfaceHit = hit.object != scene::Hit::kInvalidId;
    Vec3 xs, normal, albedo, sDirect;
    double eps = 0;
    if (surfaceHit) {
        xs = r.origin + v * double(hit.t);
        normal = detail::shadingNormal(r.geometry, hit, v);
        const scene::Material& m = r.geometry.material(hit.object, hit.triangle);
        albedo = m.baseColor;
        eps = 1e-4 * (1 + std::max({std::abs(xs.x), std::abs(xs.y), std::abs(xs.z)}));
        if (detail::seesEmittingSide(m, hit.frontFacing)) sDirect = m.emission;
    }
    // A and B alone draw u0..u3 with the shifts they always had.
    const bool onlyAB = (r.strategies & ~unsigned(detail::kStrategyArea | detail::kStrategyCone)) == 0;
    const int dimensions = onlyAB ? kLatticeDimensions : kDimensions;
    double shift[kDimensions];
    for (int k = 0; k < dimensions; ++k)
        shift[k] = toUnit(mix64(seedHash ^ mix64(pixel * std::uint64_t(dimensions) + std::uint64_t(k))));

    Vec3 air, surf;
    if (!r.emitters.empty()) {
        const PixelRay ray(r, v, double(hit.t));
        for (int s = 0; s < spp; ++s) {
            double u[kDimensions];
            for (int k = 0; k < dimensions; ++k) {
                const double x = shift[k] + double(s + 1) * kAlpha[k % kLatticeDimensions];
                u[k] = x - std::floor(x);
            }
            double rest;
            const std::size_t ti = r.emitters.pick(u[0], rest);
            const EmitterTriangle& e = r.emitters.triangles[ti];
            const double su = std::sqrt(u[1]);
            const Vec3 y = e.p0 + e.e1 * (su * (1 - u[2])) + e.e2 * (su * u[2]);
            const double pdfY = r.emitters.probability[ti] / e.area;
            if (has(r.strategies, detail::kStrategyArea)) air += airlightByArea(r, ray, ti, y, u[3]);
            if (has(r.strategies, detail::kStrategyCone)) air += airlightByCone(r, ray, u);
            if (has(r.strategies, detail::kStrategyPhase)) air += airlightByPhase(r, ray, u + 4);
            if (has(r.strategies, detail::kStrategyPhaseCone)) air += airlightByPhaseCone(r, ray, u + 8);
            if (surfaceHit) surf += surfaceFromPoint(r, xs, normal, eps, e, y, pdfY);
        }
    }
    const double invSpp = 1.0 / spp;
    PixelValue out;
    out.airlight = air * invSpp;
    if (surfaceHit) {
        out.surface = Vec3(surf.x * albedo.x, surf.y * albedo.y, surf.z * albedo.z) * invSpp + sDirect;
        out.surface *= std::exp(-r.sigmaT * double(hit.t));
    }
    out.depth = hit.t;
    return out;
}

} // namespace

namespace detail {

Image renderReference(const scene::Scene& scene, const RenderSettings& settings, unsigned strategies,
                      const RenderCallbacks& callbacks) {
    checkSettings(settings);
    if ((strategies & ~unsigned(kStrategyAll)) != 0 || (strategies & (kStrategyArea | kStrategyCone)) == 0)
        throw Error("render: reference strategies " + std::to_string(strategies) +
                    " are not a set of A, B, C, D containing A or B");
    const Medium medium = resolveMedium(scene, settings);
    const PinholeCamera camera(selectCamera(scene, settings.camera), settings.width, settings.height);
    const int width = settings.width, height = settings.height;
    const SceneGeometry geometry(scene);
    const Emitters emitters = collectEmitters(geometry);
    const ReferenceScene r{geometry, emitters, camera.origin(), medium.sigmaT, medium.sigmaS, medium.g, strategies};
    const std::uint64_t seedHash = mix64(settings.seed ^ 0x68617a652d726566ull); // "haze-ref"

    Image image = makeImage(width, height);
    float* airlight = image.find("airlight")->pixels.data();
    float* surface = image.find("surface")->pixels.data();
    float* combined = image.find("combined")->pixels.data();
    float* depth = image.find("depth")->pixels.data();
    parallelFor(std::size_t(height), stageOptions(settings.threads, 1, callbacks, "reference"),
                [&](std::size_t begin, std::size_t end, int) {
        for (std::size_t py = begin; py < end; ++py)
            for (int px = 0; px < width; ++px) {
                const std::size_t pixel = py * std::size_t(width) + std::size_t(px);
                const PixelValue value = shadePixel(r, camera, px, int(py), pixel, settings.spp, seedHash);
                for (int k = 0; k < 3; ++k) {
                    airlight[pixel * 3 + k] = float(value.airlight[k]);
                    surface[pixel * 3 + k] = float(value.surface[k]);
                    combined[pixel * 3 + k] = float(value.airlight[k] + value.surface[k]);
                }
                depth[pixel] = value.depth;
            }
    });
    return image;
}

} // namespace detail

Image renderReference(const scene::Scene& scene, const RenderSettings& settings, const RenderCallbacks& callbacks) {
    return detail::renderReference(scene, settings, detail::kStrategyDefault, callbacks);
}

} // namespace haze::view
