// FieldEvaluator's batched single-precision path against the normative scalar
// reference (Field::evaluate, double precision) on every ISA level this CPU
// runs, with a float32 error bound derived per point by running error
// analysis (Higham, "Accuracy and Stability of Numerical Algorithms", §3):
// every quantity carries its value in double and a bound on the batched
// path's absolute error, propagated through interpolation, rotation, the
// truncated Gaunt products and the final dot product.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/field.h"
#include "haze/format/field_evaluator.h"
#include "haze/format/isa.h"
#include "haze/format/sh.h"

namespace haze {
namespace {

constexpr double kU = 0x1p-24; // unit roundoff of float32
constexpr double kPi = 3.14159265358979323846;
double gammaOf(int n) { return n * kU / (1 - n * kU); }

// Restores the default ISA level after a test that forces others.
struct IsaLevelGuard {
    IsaLevel saved = activeIsaLevel();
    ~IsaLevelGuard() { setIsaLevel(saved); }
};

ShellLayout layoutAt(const Vec3& centre, double rMin, double rMax, int shells, int theta, int phi) {
    ShellLayout g;
    g.centre = centre;
    g.boundingRadius = rMin;
    g.nShells = shells, g.nTheta = theta, g.nPhi = phi;
    g.rMin = rMin, g.rMax = rMax;
    return g;
}

// A field whose coefficients vary smoothly but not trivially from sample to
// sample (sums of sines of the sample position), so that interpolation,
// rotation and products all see non-zero, non-constant inputs.
Field smoothField(FieldKind kind, int order, const ShellLayout& g, unsigned seed, const Affine& bakePose) {
    Field f;
    f.kind = kind;
    f.shOrder = order;
    f.layout = g;
    f.metadata.worldFromObject = bakePose;
    f.metadata.sigmaT = kind == FieldKind::SourceRadiance ? 0.1 : 0.0;
    f.metadata.generator = "haze format tests";
    f.metadata.nodeName = "object";
    f.metadata.sourceMeshHash = "0123456789abcdef";
    f.allocate();
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> uni(-1, 1);
    const int stride = f.sampleStride();
    std::vector<double> amplitude(static_cast<std::size_t>(stride)), frequency(std::size_t(stride) * 3), offset(static_cast<std::size_t>(stride));
    for (int c = 0; c < stride; ++c) {
        amplitude[std::size_t(c)] = (c % f.coefficientCount() == 0 ? 2.0 : 0.5) * (1 + 0.5 * uni(rng));
        for (int a = 0; a < 3; ++a) frequency[std::size_t(3 * c + a)] = 2 * uni(rng);
        offset[std::size_t(c)] = 3 * uni(rng);
    }
    for (int i = 0; i < g.nShells; ++i)
        for (int j = 0; j < g.nTheta; ++j)
            for (int k = 0; k < g.nPhi; ++k) {
                const Vec3 p = g.samplePosition(i, j, k) - g.centre;
                float* s = f.sample(i, j, k);
                for (int c = 0; c < stride; ++c) {
                    const double phase = frequency[std::size_t(3 * c)] * p.x + frequency[std::size_t(3 * c + 1)] * p.y +
                                         frequency[std::size_t(3 * c + 2)] * p.z + offset[std::size_t(c)];
                    double v = amplitude[std::size_t(c)] * std::sin(phase);
                    if (c % f.coefficientCount() == 0) v = std::abs(v) + 0.5; // a positive DC term
                    s[c] = float(v);
                }
            }
    return f;
}

// A value with a bound on the batched path's absolute error, per element.
struct Bounded {
    std::vector<double> value, error;
    explicit Bounded(std::size_t n = 0) : value(n, 0.0), error(n, 0.0) {}
};

// Field::evaluate at x (field frame) and the bound on the batched path's
// interpolation error there: the single-precision lattice coordinates are
// off by at most ε_s, ε_u, ε_v lattice units (derivation below), which moves
// the trilinear value by at most ε·(largest difference between neighbouring
// samples along that axis, over the cell and the cells next to it); the
// weights carry ≤ 4 roundings and the 8-term blend 4 more (γ_8·Σ w|q|); the
// reference itself is rounded once to float (u·|f|). A scalar SRF
// (haze:srf_colour) stores colour[c]·s rounded to float, where the batched
// path multiplies the interpolated s by colour[c] in double: u·|q| more.
Bounded interpolated(const Field& f, const Vec3& x) {
    const std::size_t stride = std::size_t(f.sampleStride());
    Bounded out(stride);
    std::vector<float> value(stride);
    f.evaluate(x, value.data());
    for (std::size_t c = 0; c < stride; ++c) out.value[c] = value[c];
    const ShellLayout& g = f.layout;
    const Vec3 d = x - g.centre;
    const double r2 = dot(d, d), r = std::sqrt(r2);
    if (r > g.rMax) { // far field (evaluated in double by both paths) or exactly 0 / unoccluded
        for (std::size_t c = 0; c < stride; ++c) out.error[c] = kU * std::abs(out.value[c]);
        return out;
    }
    // Coordinates in single precision (lane_kernels.cpp): offsets rounded (u),
    // r² by 3 more roundings, ln by SLEEF (≤ 3.5 ulp ≤ 7u·|ln r²|), then the
    // scaling by rounded constants; θ and φ by SLEEF's atan2 (≤ 3.5 ulp ≤ 7u·π)
    // of arguments with ≤ 3u relative error (which moves the angle by ≤ 3u).
    const double shellScale = (g.nShells - 1) / std::log(g.rMax / g.rMin);
    const double lnR2 = std::log(std::max(r2, 1e-300));
    const double s = std::max(0.0, shellScale * (0.5 * lnR2 - std::log(g.rMin)));
    const double epsS = shellScale * kU * (3 + 4 * std::abs(lnR2) + 2 * std::abs(std::log(g.rMin))) + 3 * kU * s;
    const double epsTheta = (3 + 7 * kPi) * kU, epsPhi = (3 + 7 * kPi + 4 * kPi) * kU; // φ + 2π rounds once more
    const double epsU = g.nTheta / kPi * epsTheta + 3 * kU * g.nTheta;
    const double epsV = g.nPhi / (2 * kPi) * epsPhi + 3 * kU * g.nPhi;
    // The cell (SPEC §5.2) and its neighbours along each axis.
    const double theta = std::atan2(std::hypot(d.x, d.z), d.y);
    double phi = std::atan2(d.x, d.z);
    if (phi < 0) phi += 2 * kPi;
    const int i0 = std::clamp(int(std::floor(std::min(s, g.nShells - 1.0))), 0, g.nShells - 1);
    const int j0 = std::clamp(int(std::floor(theta * g.nTheta / kPi - 0.5)), 0, g.nTheta - 1);
    const int k0 = int(std::floor(phi * g.nPhi / (2 * kPi) - 0.5));
    auto wrap = [&](int k) { return ((k % g.nPhi) + g.nPhi) % g.nPhi; };
    std::vector<double> dS(stride, 0.0), dU(stride, 0.0), dV(stride, 0.0), magnitude(stride, 0.0);
    for (int i = std::max(0, i0 - 1); i <= std::min(g.nShells - 1, i0 + 2); ++i)
        for (int j = std::max(0, j0 - 1); j <= std::min(g.nTheta - 1, j0 + 2); ++j)
            for (int k = k0 - 1; k <= k0 + 2; ++k) {
                const float* q = f.sample(i, j, wrap(k));
                const float* qs = f.sample(std::min(i + 1, g.nShells - 1), j, wrap(k));
                const float* qu = f.sample(i, std::min(j + 1, g.nTheta - 1), wrap(k));
                const float* qv = f.sample(i, j, wrap(k + 1));
                for (std::size_t c = 0; c < stride; ++c) {
                    dS[c] = std::max(dS[c], std::abs(double(qs[c]) - q[c]));
                    dU[c] = std::max(dU[c], std::abs(double(qu[c]) - q[c]));
                    dV[c] = std::max(dV[c], std::abs(double(qv[c]) - q[c]));
                    magnitude[c] = std::max(magnitude[c], std::abs(double(q[c])));
                }
            }
    const double storage = f.metadata.srfColour ? kU : 0.0;
    for (std::size_t c = 0; c < stride; ++c)
        out.error[c] = epsS * dS[c] + epsU * dU[c] + epsV * dV[c] + (gammaOf(8) + storage) * magnitude[c] +
                       kU * std::abs(out.value[c]);
    return out;
}

// Rotates each channel's coefficients by the SH rotation of `rotation`; the
// batched path does it in float: ≤ γ_{2L}·Σ|R||a| more per output.
Bounded rotated(const Bounded& a, int order, const Mat3& rotation) {
    const int n = order * order;
    const sh::Rotation rot(order, rotation);
    Bounded out(a.value.size());
    for (std::size_t ch = 0; ch * std::size_t(n) < a.value.size(); ++ch)
        for (int l = 0; l < order; ++l) {
            const std::span<const double> m = rot.bandMatrix(l);
            const int w = 2 * l + 1, base = l * l;
            for (int row = 0; row < w; ++row) {
                double value = 0, error = 0, magnitude = 0;
                for (int col = 0; col < w; ++col) {
                    const std::size_t at = ch * std::size_t(n) + std::size_t(base + col);
                    const double rc = m[std::size_t(row * w + col)];
                    value += rc * a.value[at];
                    error += std::abs(rc) * a.error[at];
                    magnitude += std::abs(rc) * std::abs(a.value[at]);
                }
                const std::size_t at = ch * std::size_t(n) + std::size_t(base + row);
                out.value[at] = value;
                out.error[at] = error + gammaOf(2 * order) * magnitude;
            }
        }
    return out;
}

// c = a ⊗ b truncated to N (sh::product in double); the batched plan sums
// m_k symmetric terms per output in two accumulators, each term with three
// roundings and a float weight: ≤ γ_{m_k+4}·Σ|Γ||a||b| more than the
// propagated input errors Σ|Γ|(e_a|b| + |a|e_b + e_a e_b).
Bounded product(int order, const Bounded& a, const Bounded& b) {
    const int n = order * order;
    Bounded c(static_cast<std::size_t>(n));
    sh::product(order, a.value.data(), b.value.data(), c.value.data());
    std::vector<double> magnitude(std::size_t(n), 0.0);
    std::vector<int> terms(std::size_t(n), 0);
    for (const sh::GauntEntry& e : sh::gauntTensor(order).entries()) {
        const double g = std::abs(e.value);
        c.error[e.k] += g * (a.error[e.i] * std::abs(b.value[e.j]) + std::abs(a.value[e.i]) * b.error[e.j] +
                             a.error[e.i] * b.error[e.j]);
        magnitude[e.k] += g * std::abs(a.value[e.i]) * std::abs(b.value[e.j]);
        terms[e.k] += e.i <= e.j;
    }
    for (int k = 0; k < n; ++k) c.error[std::size_t(k)] += gammaOf(terms[std::size_t(k)] + 4) * magnitude[std::size_t(k)];
    return c;
}

struct SceneFields {
    std::vector<FieldEvaluator::Object> objects; // as handed to the evaluator
    std::vector<Field> srf, oof;                 // copies for the reference (index = object; srf empty if none)
    std::vector<Affine> renderFromBake;
};

// Two lights (an RGB SRF, and a scalar one-colour SRF that has moved) and two
// occluders (one moved, one with a far-field cap), L = 4, bounds that never
// cull (every point lies inside every bounding sphere), so that the batched
// result is exactly the chained product of the fields at every point.
SceneFields makeScene() {
    SceneFields s;
    const int order = 4;
    const Affine identity;
    Affine moved; // rotated 30° about an oblique axis and translated
    {
        const Vec3 axis = normalize(Vec3(0.3, 1.0, -0.4));
        const double c = std::cos(0.52), sn = std::sin(0.52), t = 1 - c;
        moved.linear.m = {{{t * axis.x * axis.x + c, t * axis.x * axis.y - sn * axis.z, t * axis.x * axis.z + sn * axis.y},
                           {t * axis.x * axis.y + sn * axis.z, t * axis.y * axis.y + c, t * axis.y * axis.z - sn * axis.x},
                           {t * axis.x * axis.z - sn * axis.y, t * axis.y * axis.z + sn * axis.x, t * axis.z * axis.z + c}}};
        moved.translation = Vec3(0.2, -0.1, 0.15);
    }
    struct Spec {
        const char* name;
        Vec3 centre;
        double rMin, rMax;
        bool light, scalar, isMoved, farField;
    };
    const Spec specs[] = {{"LampRgb", {0, 2, 0}, 0.3, 6, true, false, false, false},
                          {"LampScalar", {1.5, 1.5, -0.5}, 0.25, 5, true, true, true, false},
                          {"Ball", {0.3, 0.6, 0.2}, 0.4, 4, false, false, true, false},
                          {"Box", {-0.6, 0.8, -0.3}, 0.35, 3.5, false, false, false, true}};
    unsigned seed = 1;
    for (const Spec& spec : specs) {
        FieldEvaluator::Object o;
        o.name = spec.name;
        const Affine bake = identity; // baked at the origin pose; "moved" is the pose now
        o.worldFromObject = spec.isMoved ? moved : identity;
        o.oof = smoothField(FieldKind::ObjectOcclusion, order, layoutAt(spec.centre, spec.rMin, spec.rMax, 6, 8, 12),
                            seed++, bake);
        if (spec.farField) {
            o.oof.metadata.farField = FarField::Cap;
            o.oof.metadata.farFieldRadius = spec.rMin;
        }
        o.oofLabel = std::string(spec.name) + ".oof.vdb";
        if (spec.light) {
            Field srf = smoothField(FieldKind::SourceRadiance, order, layoutAt(spec.centre, spec.rMin, spec.rMax, 7, 8, 16),
                                    seed++, bake);
            if (spec.scalar) { // channel c = colour[c] · channel 1, exactly as a 2.0 file reads
                const std::array<float, 3> colour = {0.75f, 1.0f, 0.5f};
                srf.metadata.srfColour = colour;
                const int n = srf.coefficientCount();
                for (std::size_t smp = 0; smp < srf.layout.sampleCount(); ++smp) {
                    float* v = srf.coefficients.data() + smp * std::size_t(3 * n);
                    for (int k = 0; k < n; ++k) v[k] = colour[0] * v[n + k], v[2 * n + k] = colour[2] * v[n + k];
                }
            }
            o.srf = srf;
            o.srfLabel = std::string(spec.name) + ".srf.vdb";
        }
        ObjectBounds everywhere;
        everywhere.boxMin = Vec3(-1e6, -1e6, -1e6);
        everywhere.boxMax = Vec3(1e6, 1e6, 1e6);
        everywhere.sphereRadius = 1e6;
        o.bounds = everywhere;
        s.srf.push_back(o.srf ? *o.srf : Field{});
        s.oof.push_back(o.oof);
        s.renderFromBake.push_back(o.worldFromObject); // bake pose is the identity
        s.objects.push_back(std::move(o));
    }
    return s;
}

// The occluders an evaluation applies at x: every OOF but `exclude`'s whose
// point lies within its rMax or that has a far-field model (elsewhere it is
// exactly 1 and skipped).
bool applies(const Field& oof, const Vec3& xField) {
    return oof.metadata.farField != FarField::None || length(xField - oof.layout.centre) <= oof.layout.rMax;
}

Affine inverseRigid(const Affine& m) {
    Affine inv;
    inv.linear = m.linear.transposed();
    inv.translation = -(inv.linear * m.translation);
    return inv;
}

// The reference of integrate(x, k): Σ_lights S · (P ⊗ k) with P the product
// of the other objects' OOFs in the evaluator's association (non-light OOFs
// in order, then the lights' prefix × suffix chain), all in double, plus the
// bound on the batched path's error. `lightOnly` ≥ 0 keeps only that light.
struct Expected {
    Vec3 value, error;
};
Expected reference(const SceneFields& s, const Vec3& x, const std::vector<double>& kernel, int exclude) {
    const int order = 4, n = 16;
    const int objects = int(s.oof.size());
    std::vector<Bounded> oofAt(static_cast<std::size_t>(objects));
    std::vector<std::uint8_t> on(std::size_t(objects), 0);
    for (int o = 0; o < objects; ++o) {
        const Affine fieldFromRender = inverseRigid(s.renderFromBake[std::size_t(o)]);
        const Vec3 xf = fieldFromRender.applyPoint(x);
        if (o == exclude || !applies(s.oof[std::size_t(o)], xf)) continue;
        on[std::size_t(o)] = 1;
        oofAt[std::size_t(o)] = interpolated(s.oof[std::size_t(o)], xf);
        if (!(s.renderFromBake[std::size_t(o)] == Affine{}))
            oofAt[std::size_t(o)] = rotated(oofAt[std::size_t(o)], order, s.renderFromBake[std::size_t(o)].linear);
    }
    std::vector<int> lights, nonLights;
    for (int o = 0; o < objects; ++o) (s.srf[std::size_t(o)].coefficients.empty() ? nonLights : lights).push_back(o);
    // base = product of the non-light OOFs; chain = lights whose OOF applies.
    const Bounded* base = nullptr;
    Bounded baseValue;
    for (int o : nonLights)
        if (on[std::size_t(o)]) {
            baseValue = base ? product(order, baseValue, oofAt[std::size_t(o)]) : oofAt[std::size_t(o)];
            base = &baseValue;
        }
    std::vector<int> chain;
    for (int l : lights)
        if (on[std::size_t(l)]) chain.push_back(l);
    Bounded k(static_cast<std::size_t>(n));
    k.value = kernel;
    Expected out;
    for (int l : lights) {
        if (l == exclude) continue;
        const Affine fieldFromRender = inverseRigid(s.renderFromBake[std::size_t(l)]);
        const Field& srf = s.srf[std::size_t(l)];
        const Vec3 xf = fieldFromRender.applyPoint(x);
        if (length(xf - srf.layout.centre) > srf.layout.rMax) continue;
        Bounded S = interpolated(srf, xf);
        if (!(s.renderFromBake[std::size_t(l)] == Affine{})) S = rotated(S, order, s.renderFromBake[std::size_t(l)].linear);
        // P_{t−1} ⊗ Q_{t+1}: the chain before l (onto base), times the chain after l (right-associated).
        std::optional<Bounded> P = base ? std::optional<Bounded>(*base) : std::nullopt;
        const auto at = std::find(chain.begin(), chain.end(), l);
        const std::size_t t = std::size_t(at - chain.begin()); // chain.size() if l is not in it
        for (std::size_t q = 0; q < std::min(t, chain.size()); ++q)
            P = P ? product(order, *P, oofAt[std::size_t(chain[q])]) : oofAt[std::size_t(chain[q])];
        if (t < chain.size() && t + 1 < chain.size()) {
            Bounded Q = oofAt[std::size_t(chain.back())];
            for (std::size_t q = chain.size() - 1; q-- > t + 1;) Q = product(order, oofAt[std::size_t(chain[q])], Q);
            P = P ? product(order, *P, Q) : Q;
        }
        const Bounded Pk = P ? product(order, *P, k) : k;
        for (int ch = 0; ch < 3; ++ch) {
            double value = 0, error = 0, magnitude = 0;
            for (int c = 0; c < n; ++c) {
                const std::size_t sc = std::size_t(ch * n + c);
                value += S.value[sc] * Pk.value[std::size_t(c)];
                error += std::abs(S.value[sc]) * Pk.error[std::size_t(c)] + S.error[sc] * std::abs(Pk.value[std::size_t(c)]) +
                         S.error[sc] * Pk.error[std::size_t(c)];
                magnitude += std::abs(S.value[sc] * Pk.value[std::size_t(c)]);
            }
            out.value[ch] += value;
            out.error[ch] += error + gammaOf(n + 1) * magnitude;
        }
    }
    return out;
}

std::vector<Vec3> testPoints(const SceneFields& s) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> uni(-1, 1);
    std::vector<Vec3> points;
    // Points near an rMax boundary are left out: there float and double may
    // decide inside/outside differently, a jump no rounding bound covers.
    auto nearBoundary = [&](const Vec3& x) {
        for (std::size_t o = 0; o < s.oof.size(); ++o) {
            const Vec3 xf = inverseRigid(s.renderFromBake[o]).applyPoint(x);
            for (const Field* f : {&s.oof[o], &s.srf[o]}) {
                if (f->coefficients.empty()) continue;
                const double r = length(xf - f->layout.centre);
                if (std::abs(r - f->layout.rMax) < 1e-4 * f->layout.rMax) return true;
            }
        }
        return false;
    };
    while (points.size() < 400) {
        const Vec3 x(3 * uni(rng), 1.5 + 3 * uni(rng), 3 * uni(rng));
        if (!nearBoundary(x)) points.push_back(x);
    }
    // Exactly on samples of the RGB lamp's SRF (between shells too), at its
    // poles and on the φ seam, and inside rMin.
    const ShellLayout& g = s.srf[0].layout;
    for (int i = 0; i < g.nShells; i += 2) {
        points.push_back(g.samplePosition(i, 0, 0));
        points.push_back(g.samplePosition(i, 3, 5));
        points.push_back(g.centre + Vec3(0, g.shellRadius(i), 0));                   // +Y pole
        points.push_back(g.centre + Vec3(1e-9, -g.shellRadius(i), 0));              // −Y pole
        points.push_back(g.centre + Vec3(-1e-7, 0.1, g.shellRadius(i)));            // φ seam (φ ≈ 2π)
    }
    points.push_back(g.centre + Vec3(0.05, 0.02, -0.03)); // inside rMin
    return points;
}

TEST(FieldEvaluator, BatchedEqualsTheScalarReferenceWithinTheDerivedBoundOnEveryIsaLevel) {
    IsaLevelGuard guard;
    const SceneFields s = makeScene();
    const FieldEvaluator evaluator(s.objects);
    const std::vector<Vec3> points = testPoints(s);
    const int n = evaluator.coefficientCount();
    std::vector<float> kernels(points.size() * std::size_t(n));
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> uni(-1, 1);
    for (std::size_t p = 0; p < points.size(); ++p)
        evaluator.phaseCoefficients(normalize(Vec3(uni(rng), uni(rng), uni(rng))), 0.3 + 0.6 * std::abs(uni(rng)),
                                    kernels.data() + p * std::size_t(n));

    for (IsaLevel level : compiledIsaLevels()) {
        const std::vector<IsaLevel> supported = supportedIsaLevels();
        if (std::find(supported.begin(), supported.end(), level) == supported.end()) {
            std::printf("[ SKIPPED  ] ISA level %s: this CPU cannot run it\n", std::string(toString(level)).c_str());
            continue;
        }
        setIsaLevel(level);
        SCOPED_TRACE("ISA level " + std::string(toString(level)));
        std::printf("[ RUN      ] ISA level %s\n", std::string(toString(level)).c_str());
        for (int exclude : {-1, 2}) {
            FieldEvaluator::Scratch scratch(evaluator);
            std::vector<Vec3> many(points.size());
            evaluator.integrateMany(points.data(), int(points.size()), kernels.data(), n, exclude, scratch, many.data());
            double worstRatio = 0, largestRelativeBound = 0;
            int nonZero = 0;
            for (std::size_t p = 0; p < points.size(); ++p) {
                const float* k = kernels.data() + p * std::size_t(n);
                const Expected e = reference(s, points[p], std::vector<double>(k, k + n), exclude);
                const Vec3 one = evaluator.integrate(points[p], k, exclude, scratch);
                for (int c = 0; c < 3; ++c) {
                    EXPECT_EQ(one[c], many[p][c]) << "integrate and integrateMany differ at point " << p;
                    EXPECT_LE(std::abs(many[p][c] - e.value[c]), e.error[c])
                        << "point " << p << " (" << points[p].x << ", " << points[p].y << ", " << points[p].z
                        << ") channel " << c << " exclude " << exclude << ": batched " << many[p][c]
                        << ", reference " << e.value[c] << ", bound " << e.error[c];
                    if (e.error[c] > 0) worstRatio = std::max(worstRatio, std::abs(many[p][c] - e.value[c]) / e.error[c]);
                    if (std::abs(e.value[c]) > 1e-3)
                        largestRelativeBound = std::max(largestRelativeBound, e.error[c] / std::abs(e.value[c]));
                    nonZero += e.value[c] != 0;
                }
            }
            // The test must exercise something: most points see a light.
            EXPECT_GT(nonZero, int(points.size()));
            std::printf("  exclude %2d: largest |batched − reference| / bound = %.3g, largest bound / |value| = %.3g "
                        "(values above 1e-3), %zu points\n",
                        exclude, worstRatio, largestRelativeBound, points.size());
        }
    }
}

TEST(FieldEvaluator, LevelsAreNamedAndUnrunnableOnesRefused) {
    EXPECT_EQ(parseIsaLevel("x86-64-v3", "test"), IsaLevel::X86_64_V3);
    EXPECT_EQ(parseIsaLevel("baseline", "test"), IsaLevel::Baseline);
    try {
        (void)parseIsaLevel("avx9", "HAZE_ISA=avx9");
        FAIL() << "no error";
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "HAZE_ISA=avx9: unknown ISA level \"avx9\" (levels: baseline, x86-64-v3, x86-64-v4)");
    }
    const std::vector<IsaLevel> supported = supportedIsaLevels();
    ASSERT_FALSE(supported.empty());
    EXPECT_EQ(supported.front(), IsaLevel::Baseline);
    EXPECT_EQ(activeIsaLevel(), supported.back()) << "the default is the highest level the CPU runs";
    for (IsaLevel level : compiledIsaLevels()) {
        if (std::find(supported.begin(), supported.end(), level) != supported.end()) continue;
        try {
            setIsaLevel(level);
            FAIL() << "no error for " << toString(level);
        } catch (const Error& e) {
            EXPECT_NE(std::string(e.what()).find("this CPU cannot run " + std::string(toString(level))),
                      std::string::npos)
                << e.what();
        }
    }
    EXPECT_EQ(activeIsaLevel(), supported.back()) << "a refused level changes nothing";
}

TEST(FieldEvaluator, NonRigidMotionMixedOrdersAndInvalidFieldsAreRefused) {
    SceneFields s = makeScene();
    {
        std::vector<FieldEvaluator::Object> objects = s.objects;
        objects[2].worldFromObject.linear.m[0][0] = 1.5; // scaled since the bake
        try {
            FieldEvaluator evaluator(std::move(objects));
            FAIL() << "no error";
        } catch (const Error& e) {
            EXPECT_STREQ(e.what(), "Ball.oof.vdb: object \"Ball\" moved non-rigidly since the bake (scale/shear); rebake it");
        }
    }
    {
        std::vector<FieldEvaluator::Object> objects = s.objects;
        objects[3].oof = smoothField(FieldKind::ObjectOcclusion, 3, objects[3].oof.layout, 99, Affine{});
        try {
            FieldEvaluator evaluator(std::move(objects));
            FAIL() << "no error";
        } catch (const Error& e) {
            EXPECT_STREQ(e.what(), "Box.oof.vdb: SH order L = 3 differs from LampRgb.srf.vdb (L = 4); bake every asset "
                                   "with one order");
        }
    }
    {
        std::vector<FieldEvaluator::Object> objects = s.objects;
        objects[1].srf->coefficients.pop_back();
        try {
            FieldEvaluator evaluator(std::move(objects));
            FAIL() << "no error";
        } catch (const Error& e) {
            EXPECT_EQ(std::string(e.what()).rfind("LampScalar.srf.vdb: invalid field: ", 0), 0u) << e.what();
        }
    }
}

} // namespace
} // namespace haze
