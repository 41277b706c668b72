// Google Benchmark micro-benchmarks of the per-point and per-sample kernels
// (bench/README.md): SH evaluation, the Gaunt product and triple product,
// field interpolation, the renderer's per-point evaluation, one shell's bake, the
// lobe and irradiance integrals over light proxies and their occluder clipping.
// Run: build/release/bench/haze_bench [--benchmark_filter=REGEX]

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <optional>
#include <random>
#include <vector>

#include "haze/format/field.h"
#include "haze/format/isa.h"
#include "haze/format/light_integral.h"
#include "haze/format/occluder_clip.h"
#include "haze/format/sh.h"
#include "haze/format/sh_plan.h"
#include "haze/view/render.h"
#include "kernels/lobe_kernels.h"
#include "projection.h"
#include "bench_scenes.h"

namespace {

using namespace haze;

constexpr int kOrder = 4;
constexpr int kN = kOrder * kOrder;

std::vector<Vec3> randomDirections(int count, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> normal;
    std::vector<Vec3> out;
    for (int i = 0; i < count; ++i) out.push_back(normalize(Vec3(normal(rng), normal(rng), normal(rng))));
    return out;
}

std::vector<float> randomCoefficients(std::size_t count, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-1, 1);
    std::vector<float> out(count);
    for (float& f : out) f = u(rng);
    return out;
}

void EvaluateBasisDouble(benchmark::State& state) {
    const std::vector<Vec3> dirs = randomDirections(1024, 1);
    double y[kN];
    std::size_t i = 0;
    for (auto _ : state) {
        sh::evaluateBasis(kOrder, dirs[i++ & 1023], y);
        benchmark::DoNotOptimize(y);
    }
    state.SetItemsProcessed(state.iterations());
}
BENCHMARK(EvaluateBasisDouble);

void EvaluateBasisFloat(benchmark::State& state) {
    const std::vector<Vec3> dirs = randomDirections(1024, 1);
    float y[kN];
    std::size_t i = 0;
    for (auto _ : state) {
        const Vec3& d = dirs[i++ & 1023];
        sh::evaluateBasis(kOrder, float(d.x), float(d.y), float(d.z), y);
        benchmark::DoNotOptimize(y);
    }
    state.SetItemsProcessed(state.iterations());
}
BENCHMARK(EvaluateBasisFloat);

// The in-scattering triple product of one light (RGB), one occluder and the
// phase, per point, three ways.
void TripleProductReference(benchmark::State& state) { // sh::tripleProduct, double, per channel
    std::vector<float> f = randomCoefficients(5 * kN, 2);
    std::vector<double> d(f.begin(), f.end());
    for (auto _ : state) {
        double sum = 0;
        for (int c = 0; c < 3; ++c) sum += sh::tripleProduct(kOrder, d.data() + c * kN, d.data() + 3 * kN, d.data() + 4 * kN);
        benchmark::DoNotOptimize(sum);
    }
    state.SetItemsProcessed(state.iterations());
}
BENCHMARK(TripleProductReference);

void TripleProductShProduct(benchmark::State& state) { // (O·ρ)_N with sh::product, then 3 dots
    std::vector<float> f = randomCoefficients(5 * kN, 2);
    float w[kN];
    for (auto _ : state) {
        sh::product(kOrder, f.data() + 3 * kN, f.data() + 4 * kN, w);
        float sum = 0;
        for (int i = 0; i < 3 * kN; ++i) sum += f[std::size_t(i)] * w[i % kN];
        benchmark::DoNotOptimize(sum);
    }
    state.SetItemsProcessed(state.iterations());
}
BENCHMARK(TripleProductShProduct);

void TripleProductPlanLanes(benchmark::State& state) { // the sparse plan, 16 points per pass (per point)
    const sh::ProductPlan& plan = sh::productPlan(kOrder);
    std::vector<float> o = randomCoefficients(16 * kN, 3), rho = randomCoefficients(16 * kN, 4),
                       s = randomCoefficients(3 * 16 * kN, 5);
    std::vector<float> w(16 * kN);
    for (auto _ : state) {
        plan.productLanes(o.data(), rho.data(), w.data(), 16);
        float acc[3][16] = {};
        for (int c = 0; c < 3; ++c)
            for (int k = 0; k < kN; ++k)
                for (int p = 0; p < 16; ++p) acc[c][p] += s[std::size_t((c * kN + k) * 16 + p)] * w[std::size_t(k * 16 + p)];
        benchmark::DoNotOptimize(acc);
    }
    state.SetItemsProcessed(state.iterations() * 16);
}
BENCHMARK(TripleProductPlanLanes);

Field syntheticField(FieldKind kind) {
    Field f;
    f.kind = kind;
    f.shOrder = kOrder;
    f.layout.centre = {0, 0, 0};
    f.layout.boundingRadius = 1;
    f.layout.nShells = f.layout.nTheta = f.layout.nPhi = 32;
    f.layout.rMin = 0.2;
    f.layout.rMax = 8;
    f.coefficients = randomCoefficients(f.layout.sampleCount() * std::size_t(f.sampleStride()), 6);
    return f;
}

void FieldInterpolation(benchmark::State& state) {
    const Field field = syntheticField(state.range(0) ? FieldKind::SourceRadiance : FieldKind::ObjectOcclusion);
    std::vector<Vec3> points = randomDirections(4096, 7);
    for (std::size_t i = 0; i < points.size(); ++i) points[i] *= 0.3 + 7.0 * double(i) / points.size();
    std::vector<float> out(std::size_t(field.sampleStride()));
    std::size_t i = 0;
    for (auto _ : state) {
        benchmark::DoNotOptimize(field.evaluate(points[i++ & 4095], out.data()));
        benchmark::ClobberMemory();
    }
    state.SetItemsProcessed(state.iterations());
    state.SetLabel(state.range(0) ? "SRF (RGB)" : "OOF");
}
BENCHMARK(FieldInterpolation)->Arg(0)->Arg(1);

// The renderer's per-point evaluation on a baked scene (one light, `occluders`
// boxes; rays per sample 16: the content does not change the cost).
struct BakedGrid {
    scene::Scene scene;
    std::optional<view::FieldSet> fields;
    BakedGrid(int lights, int occluders) : scene(bench::gridScene(lights, occluders)) {
        const std::string dir = (std::filesystem::temp_directory_path() /
                                 ("haze_bench_grid_" + std::to_string(lights) + "_" + std::to_string(occluders)))
                                    .string();
        bake::BakeParameters p;
        p.raysPerSample = 16;
        p.repair = false;
        bench::bakeQuietly(scene, p, dir, 0);
        view::FieldSet::Options options;
        options.sigmaT = *scene.medium.sigmaT;
        fields = view::FieldSet::load(scene, dir, options);
        std::filesystem::remove_all(dir);
    }
};

std::vector<Vec3> latticeLikePoints(int count) {
    std::vector<Vec3> points;
    std::mt19937 rng(8);
    std::uniform_real_distribution<double> u(-1, 1);
    for (int i = 0; i < count; ++i) points.push_back({u(rng), 1.0 + 0.9 * u(rng), u(rng)});
    return points;
}

void FieldSetIntegrate(benchmark::State& state) {
    static BakedGrid grid(1, 1);
    const view::FieldSet& fields = *grid.fields;
    FieldEvaluator::Scratch scratch(fields.evaluator());
    const std::vector<Vec3> points = latticeLikePoints(4096);
    float rho[kN];
    fields.evaluator().phaseCoefficients(normalize(Vec3(0.1, -0.3, -1)), 0.3, rho);
    std::size_t i = 0;
    for (auto _ : state) benchmark::DoNotOptimize(fields.evaluator().integrate(points[i++ & 4095], rho, -1, scratch));
    state.SetItemsProcessed(state.iterations());
    state.SetLabel("1 light, 1 occluder, one point per call");
}
BENCHMARK(FieldSetIntegrate);

void FieldSetIntegrateMany(benchmark::State& state) {
    static BakedGrid grid(1, 1);
    const view::FieldSet& fields = *grid.fields;
    FieldEvaluator::Scratch scratch(fields.evaluator());
    const std::vector<Vec3> points = latticeLikePoints(4096);
    std::vector<Vec3> out(32);
    float rho[kN];
    fields.evaluator().phaseCoefficients(normalize(Vec3(0.1, -0.3, -1)), 0.3, rho);
    std::size_t i = 0;
    for (auto _ : state) {
        fields.evaluator().integrateMany(points.data() + (i & 4064), 32, rho, 0, -1, scratch, out.data());
        i += 32;
        benchmark::DoNotOptimize(out.data());
    }
    state.SetItemsProcessed(state.iterations() * 32);
    state.SetLabel("1 light, 1 occluder, 32 points per call");
}
BENCHMARK(FieldSetIntegrateMany);

// integrateMany at each ISA level the CPU runs (isa.h): the cost of each
// compiled kernel set on this machine.
void FieldEvaluatorIntegrateManyAtLevel(benchmark::State& state) {
    const IsaLevel level = IsaLevel(state.range(0));
    const std::vector<IsaLevel> supported = supportedIsaLevels();
    if (std::find(supported.begin(), supported.end(), level) == supported.end()) {
        state.SkipWithError("this CPU cannot run the level");
        return;
    }
    const IsaLevel saved = activeIsaLevel();
    setIsaLevel(level);
    static BakedGrid grid(1, 1);
    const FieldEvaluator& evaluator = grid.fields->evaluator();
    FieldEvaluator::Scratch scratch(evaluator);
    const std::vector<Vec3> points = latticeLikePoints(4096);
    std::vector<Vec3> out(32);
    float rho[kN];
    evaluator.phaseCoefficients(normalize(Vec3(0.1, -0.3, -1)), 0.3, rho);
    std::size_t i = 0;
    for (auto _ : state) {
        evaluator.integrateMany(points.data() + (i & 4064), 32, rho, 0, -1, scratch, out.data());
        i += 32;
        benchmark::DoNotOptimize(out.data());
    }
    state.SetItemsProcessed(state.iterations() * 32);
    state.SetLabel(std::string(toString(level)) + ": 1 light, 1 occluder, 32 points per call");
    setIsaLevel(saved);
}
BENCHMARK(FieldEvaluatorIntegrateManyAtLevel)->Arg(int(IsaLevel::Baseline))->Arg(int(IsaLevel::X86_64_V3))->Arg(int(IsaLevel::X86_64_V4));

// One shell (32 × 32 samples, L = 4) of an OOF bake of a 0.25 m box seen from
// 1 m, at `rays` rays per sample, on one thread.
void BakeOneShell(benchmark::State& state) {
    const int rays = int(state.range(0));
    const scene::Scene s = bench::gridScene(0, 1);
    const scene::Object& box = s.objects[0];
    scene::RayTracer tracer;
    tracer.addMesh(0, box.positions, box.triangles);
    tracer.commit();
    bake::ProjectionTarget target;
    target.tracer = &tracer;
    target.centre = {0, 1, 0};
    target.radius = 0.125 * std::sqrt(3.0);
    target.triangleEmission.assign(box.triangles.size(), Vec3{});
    target.triangleDoubleSided.assign(box.triangles.size(), 0);
    Field field;
    field.kind = FieldKind::ObjectOcclusion;
    field.shOrder = kOrder;
    field.layout.centre = target.centre;
    field.layout.boundingRadius = target.radius;
    field.layout.nShells = 2; // the minimum; both shells at 1 m
    field.layout.nTheta = field.layout.nPhi = 32;
    field.layout.rMin = 1;
    field.layout.rMax = 1 + 1e-9;
    field.allocate();
    for (auto _ : state) {
        bake::ProjectionStatistics stats;
        bake::projectField(field, target, rays, 0, 1, {}, nullptr, stats);
        benchmark::DoNotOptimize(field.coefficients.data());
    }
    const double raysPerShell = 32.0 * 32.0 * rays;
    state.SetItemsProcessed(std::int64_t(state.iterations() * 2 * raysPerShell));
    state.counters["shells"] = benchmark::Counter(double(state.iterations()) * 2, benchmark::Counter::kIsRate);
    state.SetLabel("items = rays");
}
BENCHMARK(BakeOneShell)->Arg(256)->Arg(2048)->Unit(benchmark::kMillisecond);


// The lobe integrals over light proxies (light_integral.h, occluder_clip.h),
// float kernels at g = 0.9, per call. A 1 m quad light 2 m above the points;
// the argument picks where the points and views are, so that each evaluation
// regime is timed: 0 a mix (points in a 3 m box, random views), 1 views at the
// light (edge tables), 2 views away from it (cubature), 3 points 100 m away
// (the 1-point guard, ρ/R < 0.02).
struct LobeCases {
    std::vector<lobe::Vec3f> x, v;
};
LobeCases lobeCases(int regime, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-1, 1);
    LobeCases c;
    for (int i = 0; i < 1024; ++i) {
        lobe::Vec3f x(1.5f * u(rng), 1.5f * u(rng), 1.5f * u(rng) - 1);
        if (regime == 3) x = x + lobe::Vec3f(0, 0, -100);
        lobe::Vec3f v = lobe::normalize(lobe::Vec3f(u(rng), u(rng), u(rng)));
        const lobe::Vec3f toLight = lobe::normalize(lobe::Vec3f(0, 0, 2) - x);
        if (regime == 1) v = lobe::normalize(toLight + v * 0.1f);
        if (regime == 2) v = lobe::normalize(v - toLight * (1.5f + lobe::dot(v, toLight)));
        c.x.push_back(x);
        c.v.push_back(v);
    }
    return c;
}
const char* lobeRegimeLabel(int regime) {
    static const char* labels[] = {"mixed", "views at the light (edge tables)", "views away (cubature)",
                                   "100 m away (guard)"};
    return labels[regime];
}
lobe::LightPolygonF benchQuad() {
    const std::vector<Vec3> quad = {{-0.5, -0.5, 2}, {-0.5, 0.5, 2}, {0.5, 0.5, 2}, {0.5, -0.5, 2}};
    return lobe::toFloat(lobe::makeLightPolygon(quad, false, "bench quad"));
}

void LobePolygonQuad(benchmark::State& state) {
    const int regime = int(state.range(0));
    const LobeCases c = lobeCases(regime, 5);
    const lobe::LightPolygonF light = benchQuad();
    const lobe::HgEdgeTable& table = lobe::HgEdgeTable::get(0.9);
    std::size_t i = 0;
    for (auto _ : state) {
        const lobe::LobeF l = lobe::polygonLobe(light, c.x[i & 1023], c.v[i & 1023], table);
        ++i;
        benchmark::DoNotOptimize(l);
    }
    state.SetItemsProcessed(state.iterations());
    state.SetLabel(lobeRegimeLabel(regime));
}
BENCHMARK(LobePolygonQuad)->Arg(0)->Arg(1)->Arg(2)->Arg(3);

void LobeSphere(benchmark::State& state) {
    const int regime = int(state.range(0));
    const LobeCases c = lobeCases(regime, 6);
    const lobe::HgCapTable& table = lobe::HgCapTable::get(0.9);
    std::size_t i = 0;
    for (auto _ : state) {
        const lobe::LobeF l = lobe::sphereLobe(lobe::Vec3f(0, 0, 2), 0.5f, c.x[i & 1023], c.v[i & 1023], table);
        ++i;
        benchmark::DoNotOptimize(l);
    }
    state.SetItemsProcessed(state.iterations());
    state.SetLabel(lobeRegimeLabel(regime));
}
BENCHMARK(LobeSphere)->Arg(0)->Arg(3);

// The lane forms (format/src/kernels/lobe_kernels.h), 16 points per call, at
// each ISA level the CPU runs: the same quad, table and cases as above, in
// batches of 16 consecutive cases (so that a mixed batch mixes regimes).
// Arguments: the ISA level, then the regime as above.
struct LobeLaneCases {
    std::vector<float> x, y, z, vx, vy, vz, integral, solidAngle;
    explicit LobeLaneCases(const LobeCases& c) {
        for (std::size_t i = 0; i < c.x.size(); ++i) {
            x.push_back(c.x[i].x), y.push_back(c.x[i].y), z.push_back(c.x[i].z);
            vx.push_back(c.v[i].x), vy.push_back(c.v[i].y), vz.push_back(c.v[i].z);
        }
        integral.assign(c.x.size(), 0.f);
        solidAngle.assign(c.x.size(), 0.f);
    }
};

bool forceLevel(benchmark::State& state, IsaLevel level) {
    const std::vector<IsaLevel> supported = supportedIsaLevels();
    if (std::find(supported.begin(), supported.end(), level) == supported.end()) {
        state.SkipWithError("this CPU cannot run the level");
        return false;
    }
    setIsaLevel(level);
    return true;
}

template <class Run> void lobeLanesLoop(benchmark::State& state, LobeLaneCases& c, const Run& run) {
    std::size_t i = 0;
    for (auto _ : state) {
        const std::size_t at = (i & 63) * 16;
        run(at);
        ++i;
        benchmark::DoNotOptimize(c.integral.data());
        benchmark::ClobberMemory();
    }
    state.SetItemsProcessed(state.iterations() * 16);
    // CPU time per point (shown as e.g. "20n": 20 ns).
    state.counters["per_point"] =
        benchmark::Counter(double(state.iterations()) * 16, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

void LobePolygonQuadLanes(benchmark::State& state) {
    const IsaLevel level = IsaLevel(state.range(0));
    const int regime = int(state.range(1));
    const IsaLevel saved = activeIsaLevel();
    if (!forceLevel(state, level)) return;
    LobeLaneCases c(lobeCases(regime, 5));
    const detail::LobeLanePolygon light = detail::lobeLanePolygon(benchQuad());
    const detail::LobeLaneTable table = detail::lobeLaneTable(lobe::HgEdgeTable::get(0.9));
    const detail::LobeKernels& k = detail::lobeKernels();
    lobeLanesLoop(state, c, [&](std::size_t at) {
        k.polygonLobeLanes(light, table, &c.x[at], &c.y[at], &c.z[at], &c.vx[at], &c.vy[at], &c.vz[at],
                           &c.integral[at], &c.solidAngle[at]);
    });
    state.SetLabel(std::string(toString(level)) + ": " + lobeRegimeLabel(regime));
    setIsaLevel(saved);
}
BENCHMARK(LobePolygonQuadLanes)->ArgsProduct({{int(IsaLevel::Baseline), int(IsaLevel::X86_64_V3), int(IsaLevel::X86_64_V4)}, {0, 1, 2, 3}});

void LobeSphereLanes(benchmark::State& state) {
    const IsaLevel level = IsaLevel(state.range(0));
    const int regime = int(state.range(1));
    const IsaLevel saved = activeIsaLevel();
    if (!forceLevel(state, level)) return;
    LobeLaneCases c(lobeCases(regime, 6));
    const detail::LobeLaneSphere light = detail::lobeLaneSphere(lobe::Vec3f(0, 0, 2), 0.5f);
    const detail::LobeLaneCapTable table = detail::lobeLaneCapTable(lobe::HgCapTable::get(0.9));
    const detail::LobeKernels& k = detail::lobeKernels();
    lobeLanesLoop(state, c, [&](std::size_t at) {
        k.sphereLobeLanes(light, table, &c.x[at], &c.y[at], &c.z[at], &c.vx[at], &c.vy[at], &c.vz[at],
                          &c.integral[at], &c.solidAngle[at]);
    });
    state.SetLabel(std::string(toString(level)) + ": " + lobeRegimeLabel(regime));
    setIsaLevel(saved);
}
BENCHMARK(LobeSphereLanes)->ArgsProduct({{int(IsaLevel::Baseline), int(IsaLevel::X86_64_V3), int(IsaLevel::X86_64_V4)}, {0, 3}});

void LambertQuad(benchmark::State& state) {
    const LobeCases c = lobeCases(0, 7);
    const lobe::LightPolygonF light = benchQuad();
    std::size_t i = 0;
    for (auto _ : state) {
        const float e = lobe::polygonIrradiance(light, c.x[i & 1023], c.v[i & 1023]);
        ++i;
        benchmark::DoNotOptimize(e);
    }
    state.SetItemsProcessed(state.iterations());
}
BENCHMARK(LambertQuad);

// The shadowed lobe of the quad with one box (0.4 × 0.4 × 0.1 m at 1 m):
// argument 0: points below the box whose cone test passes (the clip is paid),
// 1: points between the box and the light, where it fails (the cone test
// alone), both with views at the light.
void LobeClipOneBox(benchmark::State& state) {
    const bool overlapping = state.range(0) == 0;
    const std::vector<Vec3> quad = {{-0.5, -0.5, 2}, {-0.5, 0.5, 2}, {0.5, 0.5, 2}, {0.5, -0.5, 2}};
    const lobe::LightPolygon lightD = lobe::makeLightPolygon(quad, false, "bench quad");
    const std::vector<lobe::ConvexPolytope> box = {lobe::makeBox({0.1, 0, 1}, Mat3::identity(), {0.2, 0.2, 0.05}, "box")};
    const lobe::LightOccludersF occluders = lobe::toFloat(lobe::prepareOccluders(lightD, box, {}, "bench"));
    const lobe::LightPolygonF light = lobe::toFloat(lightD);
    const lobe::HgEdgeTable& table = lobe::HgEdgeTable::get(0.9);
    std::mt19937 rng(8);
    std::uniform_real_distribution<float> u(-1, 1);
    LobeCases c;
    while (c.x.size() < 1024) { // below the box (its cone overlaps the light's) or above it (not)
        const lobe::Vec3f x(0.8f * u(rng), 0.8f * u(rng), overlapping ? 0.5f * u(rng) : 1.55f + 0.3f * u(rng));
        if (lobe::coneOverlap(light, occluders.front[0], x) != overlapping) continue;
        c.x.push_back(x);
        c.v.push_back(lobe::normalize(lobe::normalize(lobe::Vec3f(0, 0, 2) - x) + lobe::Vec3f(u(rng), u(rng), u(rng)) * 0.1f));
    }
    std::size_t i = 0;
    for (auto _ : state) {
        const lobe::ShadowedF s = lobe::visibleLobe(light, occluders, c.x[i & 1023], c.v[i & 1023], table, nullptr);
        ++i;
        benchmark::DoNotOptimize(s);
    }
    state.SetItemsProcessed(state.iterations());
    state.SetLabel(overlapping ? "cone test passes: clip + 2 lobes" : "cone test fails: 1 lobe");
}
BENCHMARK(LobeClipOneBox)->Arg(0)->Arg(1);

void HgTableBuild(benchmark::State& state) {
    const bool cap = state.range(0) == 1;
    for (auto _ : state) {
        if (cap) {
            const lobe::HgCapTable t(0.9);
            benchmark::DoNotOptimize(&t);
        } else {
            const lobe::HgEdgeTable t(0.9);
            benchmark::DoNotOptimize(&t);
        }
    }
    state.SetLabel(cap ? "HgCapTable g = 0.9" : "HgEdgeTable g = 0.9");
}
BENCHMARK(HgTableBuild)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

} // namespace

BENCHMARK_MAIN();
