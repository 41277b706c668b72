// The lane forms of the lobe integrals (format/src/kernels/lobe_kernels.cpp)
// against the scalar float forms of light_integral.cpp, on every ISA level
// this CPU runs.
//
// The bound is zero, and this is derived, not hoped for: every lane performs
// the scalar float form's sequence of IEEE-754 single-precision operations in
// the same order (+, −, ×, ÷ and √ are each correctly rounded, so each has one
// result; int ↔ float conversions of the table lookups are exact; comparisons,
// selects, sign operations and table loads do not round), and neither
// translation unit contracts a·b + c into an FMA (-ffp-contract=off on both).
// Where the scalar form branches, the lane form computes both sides and
// selects, which changes no value. So each lane must give the scalar form's
// bits exactly, on every level, and the tests compare bits. The scalar float
// form's distance to the double and exact forms is light_integral_test.cpp's
// (FloatLobeAgainstDouble, SphereLobe, PolygonLobeHybridAgainstExact).

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/isa.h"
#include "haze/format/light_integral.h"
#include "kernels/lobe_kernels.h"

namespace haze::lobe {
namespace {

using detail::kLanes;
constexpr double kPi = std::numbers::pi;
constexpr std::array<double, 6> kGs = {-0.5, 0.0, 0.3, 0.6, 0.9, 0.95};

struct IsaLevelGuard {
    IsaLevel saved = activeIsaLevel();
    ~IsaLevelGuard() { setIsaLevel(saved); }
};

// Runs f(kernels) at every compiled level the CPU runs; prints the others as skipped.
template <class F> void onEveryLevel(const F& f) {
    IsaLevelGuard guard;
    const std::vector<IsaLevel> supported = supportedIsaLevels();
    for (IsaLevel level : compiledIsaLevels()) {
        const std::string name(toString(level));
        if (std::find(supported.begin(), supported.end(), level) == supported.end()) {
            std::printf("[ SKIPPED  ] ISA level %s: this CPU cannot run it\n", name.c_str());
            continue;
        }
        setIsaLevel(level);
        SCOPED_TRACE("ISA level " + name);
        std::printf("[ RUN      ] ISA level %s\n", name.c_str());
        const detail::LobeKernels& kernels = detail::lobeKernels();
        ASSERT_EQ(kernels.level, level);
        f(kernels);
    }
}

std::uint32_t bitsOf(float f) {
    return std::bit_cast<std::uint32_t>(f);
}

struct Point {
    Vec3f x, v;
};

// 16 lanes in structure-of-arrays form, and their results.
struct Batch {
    float x[kLanes], y[kLanes], z[kLanes], vx[kLanes], vy[kLanes], vz[kLanes];
    float integral[kLanes], solidAngle[kLanes];
    explicit Batch(const std::vector<Point>& points) {
        for (int p = 0; p < kLanes; ++p) {
            const Point& q = points[std::size_t(p)];
            x[p] = q.x.x, y[p] = q.x.y, z[p] = q.x.z, vx[p] = q.v.x, vy[p] = q.v.y, vz[p] = q.v.z;
            integral[p] = solidAngle[p] = std::numeric_limits<float>::quiet_NaN(); // must be overwritten
        }
    }
};

void runPolygon(const detail::LobeKernels& k, const detail::LobeLanePolygon& light,
                const detail::LobeLaneTable& table, Batch& b) {
    k.polygonLobeLanes(light, table, b.x, b.y, b.z, b.vx, b.vy, b.vz, b.integral, b.solidAngle);
}
void runSphere(const detail::LobeKernels& k, const detail::LobeLaneSphere& light,
               const detail::LobeLaneCapTable& table, Batch& b) {
    k.sphereLobeLanes(light, table, b.x, b.y, b.z, b.vx, b.vy, b.vz, b.integral, b.solidAngle);
}

Vec3 randomUnit(std::mt19937& rng) {
    std::normal_distribution<double> n;
    return normalize(Vec3(n(rng), n(rng), n(rng)));
}

// A convex planar light of n vertices on an ellipse of radii size·[0.3, 1.3] in
// a random plane, centred within size/2 of the origin (the lights' frame).
LightPolygon randomLight(std::mt19937& rng, int n, double size, bool twoSided) {
    std::uniform_real_distribution<double> u(0, 1);
    for (;;) {
        std::vector<double> angles;
        for (int i = 0; i < n; ++i)
            angles.push_back(u(rng) * 2 * kPi);
        std::sort(angles.begin(), angles.end());
        const Vec3 normal = randomUnit(rng);
        const Vec3 e1 = normalize(cross(normal, std::abs(normal.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0)));
        const Vec3 e2 = cross(normal, e1); // e1 × e2 = normal: counter-clockwise about it
        const Vec3 centre = randomUnit(rng) * (0.5 * size * u(rng));
        const double ax = size * (0.3 + u(rng)), ay = size * (0.3 + u(rng));
        std::vector<Vec3> v;
        for (double a : angles)
            v.push_back(centre + e1 * (ax * std::cos(a)) + e2 * (ay * std::sin(a)));
        try {
            return makeLightPolygon(v, twoSided, "random light");
        } catch (const Error&) { // nearly repeated angles: draw again
        }
    }
}

// Where a point sits relative to a light of size `size` about `centre` with
// front normal `normal`, and where it looks.
enum class Place { Front, Behind, Grazing, Anywhere };
enum class Look { Toward, Away, Random };

Point randomPoint(std::mt19937& rng, const Vec3& centre, const Vec3& normal, double size, double minDist,
                  double maxDist, Place place, Look look) {
    std::uniform_real_distribution<double> u(0, 1);
    Vec3 dir = randomUnit(rng);
    const double side = dot(dir, normal);
    if (place == Place::Front && side < 0)
        dir = dir - normal * (2 * side);
    if (place == Place::Behind && side > 0)
        dir = dir - normal * (2 * side);
    if (place == Place::Grazing)
        dir = normalize(dir - normal * side + normal * (0.02 * (u(rng) - 0.5)));
    const double dist = minDist * std::pow(maxDist / minDist, u(rng));
    const Vec3 x = centre + dir * dist;
    const Vec3 toLight = normalize(centre - x);
    Vec3 v = randomUnit(rng);
    const double spread = std::min(1.0, size / dist) * u(rng);
    if (look == Look::Toward)
        v = normalize(toLight + randomUnit(rng) * spread);
    if (look == Look::Away)
        v = normalize(-toLight + randomUnit(rng) * spread);
    return {Vec3f(x), Vec3f(v)};
}

// Which of the hybrid's evaluations a lane used (from the double form's
// weights; the float ones can differ only within rounding of a band's edge).
struct Coverage {
    int behind = 0, guard = 0, guardBlend = 0, cubature = 0, tableBlend = 0, table = 0;
    int nearEdges = 0, blendEdges = 0, farEdges = 0, nearestInside = 0;
    int mixedBatches = 0;
};

// The near/far form of each edge (light_integral.h: an arc within kNearPeak·θ_s
// of the peak takes the near table, beyond twice that the far one).
void countEdges(const LightPolygon& light, const Vec3& x, const Vec3& v, double g, Coverage& c) {
    const SphericalPolygon p = sphericalPolygon(light, x);
    const Vec3 peak = g < 0 ? -v : v;
    const double d0 = kNearPeak * std::log(1 / std::abs(g));
    for (int i = 0; i < p.count; ++i) {
        const Vec3& a = p.dirs[std::size_t(i)];
        const Vec3& b = p.dirs[std::size_t((i + 1) % p.count)];
        const Vec3 m = cross(a, b);
        const double len = length(m);
        const double cc = dot(m, peak) / len;
        const double ta = std::atan2(dot(peak, cross(a, m)) / len, dot(a, peak));
        const double tb = ta + std::atan2(len, dot(a, b));
        const bool inside = ta < 0 && tb > 0;
        const double muNear =
            inside ? std::sqrt(std::max(0.0, 1 - cc * cc)) : std::max(dot(a, peak), dot(b, peak));
        const double chord2 = 2 * (1 - muNear);
        c.nearestInside += inside;
        if (chord2 <= d0 * d0)
            ++c.nearEdges;
        else if (chord2 >= 4 * d0 * d0)
            ++c.farEdges;
        else
            ++c.blendEdges;
    }
}

// Compares every lane of a polygon batch with the scalar float form; counts regimes.
void checkPolygonBatch(const detail::LobeKernels& k, const LightPolygon& lightD, const LightPolygonF& light,
                       const HgEdgeTable& table, const std::vector<Point>& points, Coverage& coverage,
                       const char* what) {
    Batch b(points);
    runPolygon(k, detail::lobeLanePolygon(light), detail::lobeLaneTable(table), b);
    int regimes[3] = {0, 0, 0};
    for (int p = 0; p < kLanes; ++p) {
        const Point& q = points[std::size_t(p)];
        const LobeF s = polygonLobe(light, q.x, q.v, table);
        ASSERT_TRUE(std::isfinite(s.integral) && std::isfinite(s.solidAngle));
        EXPECT_EQ(bitsOf(b.integral[p]), bitsOf(s.integral))
            << what << ", g " << table.g() << ", " << light.count << " vertices, lane " << p << ": lanes "
            << b.integral[p] << ", scalar " << s.integral << " (x " << q.x.x << " " << q.x.y << " " << q.x.z
            << ", v " << q.v.x << " " << q.v.y << " " << q.v.z << ")";
        EXPECT_EQ(bitsOf(b.solidAngle[p]), bitsOf(s.solidAngle))
            << what << ", lane " << p << ": lanes " << b.solidAngle[p] << ", scalar " << s.solidAngle;
        if (s.solidAngle == 0) {
            EXPECT_EQ(b.integral[p], 0.0f);
            ++coverage.behind;
            continue;
        }
        const LobeParts parts = polygonLobeParts(lightD, toDouble(q.x), toDouble(q.v), table);
        const LobeRegime& w = parts.weights;
        if (w.guard == 1)
            ++coverage.guard;
        else if (w.guard > 0)
            ++coverage.guardBlend;
        else if (w.cubature == 1)
            ++coverage.cubature;
        else if (w.cubature > 0)
            ++coverage.tableBlend;
        else
            ++coverage.table;
        regimes[0] |= w.guard > 0, regimes[1] |= w.cubature > 0, regimes[2] |= w.table > 0;
        if (w.table > 0)
            countEdges(lightD, toDouble(q.x), toDouble(q.v), table.g(), coverage);
    }
    coverage.mixedBatches += regimes[0] + regimes[1] + regimes[2] >= 2;
}

TEST(LobeLanes, PolygonLanesHaveTheScalarFloatBitsOnEveryLevel) {
    onEveryLevel([](const detail::LobeKernels& k) {
        Coverage c;
        std::mt19937 rng(17);
        std::uniform_real_distribution<double> u(0, 1);
        const int sizes[] = {3, 4, 6, 3, 4, 5, 6, 7, 8};
        for (double g : kGs) {
            const HgEdgeTable& table = HgEdgeTable::get(g);
            for (int light = 0; light < 36; ++light) {
                const int n = sizes[light % 9];
                const double size = std::pow(10.0, -1.5 + 1.8 * u(rng)); // 0.03 .. 2
                const bool twoSided = light % 3 == 0;
                const LightPolygon lightD = randomLight(rng, n, size, twoSided);
                const LightPolygonF lightF = toFloat(lightD);
                const Vec3 centre = lightD.centroid, normal = lightD.normal;
                // Mixed batches: every lane drawn from every place, distance and view.
                for (int batch = 0; batch < 24; ++batch) {
                    std::vector<Point> points;
                    for (int p = 0; p < kLanes; ++p)
                        points.push_back(randomPoint(rng, centre, normal, size, 0.02 * size, 500 * size,
                                                     Place(int(u(rng) * 4)), Look(int(u(rng) * 3))));
                    checkPolygonBatch(k, lightD, lightF, table, points, c, "mixed batch");
                }
                // Sparse batches: 1..8 lanes anywhere in the 16 take the edge form or the
                // cubature among lanes that need neither (far away or behind), so that
                // the kernels pack them into groups (padded, not contiguous).
                for (int few = 1; few <= 8; ++few) {
                    std::vector<Point> points;
                    for (int p = 0; p < kLanes; ++p)
                        points.push_back(randomPoint(rng, centre, normal, size, 300 * size, 3000 * size,
                                                     Place::Anywhere, Look::Random));
                    std::vector<int> order(kLanes);
                    for (int p = 0; p < kLanes; ++p)
                        order[std::size_t(p)] = p;
                    std::shuffle(order.begin(), order.end(), rng);
                    for (int j = 0; j < few; ++j)
                        points[std::size_t(order[std::size_t(j)])] =
                            few % 2 ? randomPoint(rng, centre, normal, size, 0.3 * size, 2 * size,
                                                  Place::Front, Look::Toward)
                                    : randomPoint(rng, centre, normal, size, 3 * size, 10 * size,
                                                  Place::Front, Look::Away);
                    checkPolygonBatch(k, lightD, lightF, table, points, c, "sparse batch");
                }
                // Uniform batches (each regime alone, so that the others are skipped):
                // far (guard), views away at mid range (cubature), views toward near (table).
                struct Uniform {
                    double minDist, maxDist;
                    Look look;
                };
                for (const Uniform& un : {Uniform{300 * size, 3000 * size, Look::Random},
                                          Uniform{3 * size, 10 * size, Look::Away},
                                          Uniform{0.3 * size, 2 * size, Look::Toward}}) {
                    std::vector<Point> points;
                    for (int p = 0; p < kLanes; ++p)
                        points.push_back(randomPoint(rng, centre, normal, size, un.minDist, un.maxDist,
                                                     Place::Front, un.look));
                    checkPolygonBatch(k, lightD, lightF, table, points, c, "uniform batch");
                }
            }
        }
        std::printf(
            "  lanes: %d behind, %d guard, %d guard/cubature, %d cubature, %d cubature/table, %d table; "
            "edges: %d near, %d near/far, %d far, %d about their nearest point; %d mixed batches\n",
            c.behind, c.guard, c.guardBlend, c.cubature, c.tableBlend, c.table, c.nearEdges, c.blendEdges,
            c.farEdges, c.nearestInside, c.mixedBatches);
        // Every path was taken, many times.
        EXPECT_GT(c.behind, 500);
        EXPECT_GT(c.guard, 500);
        EXPECT_GT(c.guardBlend, 50);
        EXPECT_GT(c.cubature, 500);
        EXPECT_GT(c.tableBlend, 200);
        EXPECT_GT(c.table, 500);
        EXPECT_GT(c.nearEdges, 500);
        EXPECT_GT(c.blendEdges, 500);
        EXPECT_GT(c.farEdges, 500);
        EXPECT_GT(c.nearestInside, 500);
        EXPECT_GT(c.mixedBatches, 1000);
    });
}

TEST(LobeLanes, OneAndTwoSidedFromBehind) {
    const std::vector<Vec3> quad = {{-1, -1, 2}, {-1, 1, 2}, {1, 1, 2}, {1, -1, 2}}; // front normal −z
    const HgEdgeTable& table = HgEdgeTable::get(0.6);
    onEveryLevel([&](const detail::LobeKernels& k) {
        for (bool twoSided : {false, true}) {
            const LightPolygonF light = toFloat(makeLightPolygon(quad, twoSided, "quad"));
            std::vector<Point> points;
            for (int p = 0; p < kLanes;
                 ++p) // even lanes in front, odd lanes behind, all looking at the light
                points.push_back(
                    {Vec3f(0.1f * float(p % 5), 0, p % 2 ? 4.0f : 0.0f), Vec3f(0, 0, p % 2 ? -1.0f : 1.0f)});
            Batch b(points);
            runPolygon(k, detail::lobeLanePolygon(light), detail::lobeLaneTable(table), b);
            for (int p = 0; p < kLanes; ++p) {
                const LobeF s = polygonLobe(light, points[std::size_t(p)].x, points[std::size_t(p)].v, table);
                EXPECT_EQ(bitsOf(b.integral[p]), bitsOf(s.integral)) << "lane " << p;
                EXPECT_EQ(bitsOf(b.solidAngle[p]), bitsOf(s.solidAngle)) << "lane " << p;
                if (p % 2 == 0 || twoSided) {
                    EXPECT_GT(b.integral[p], 0.0f) << "lane " << p;
                } else {
                    EXPECT_EQ(b.integral[p], 0.0f) << "one-sided from behind, lane " << p;
                    EXPECT_EQ(b.solidAngle[p], 0.0f) << "one-sided from behind, lane " << p;
                }
            }
        }
    });
}

// Compares every lane of a sphere batch with the scalar float form.
void checkSphereBatch(const detail::LobeKernels& k, const Vec3f& centre, float radius,
                      const HgCapTable& table, const std::vector<Point>& points, int counts[4]) {
    Batch b(points);
    runSphere(k, detail::lobeLaneSphere(centre, radius), detail::lobeLaneCapTable(table), b);
    for (int p = 0; p < kLanes; ++p) {
        const Point& q = points[std::size_t(p)];
        const LobeF s = sphereLobe(centre, radius, q.x, q.v, table);
        ASSERT_TRUE(std::isfinite(s.integral) && std::isfinite(s.solidAngle));
        EXPECT_EQ(bitsOf(b.integral[p]), bitsOf(s.integral))
            << "g " << table.g() << " radius " << radius << " lane " << p << ": lanes " << b.integral[p]
            << ", scalar " << s.integral;
        EXPECT_EQ(bitsOf(b.solidAngle[p]), bitsOf(s.solidAngle))
            << "lane " << p << ": lanes " << b.solidAngle[p] << ", scalar " << s.solidAngle;
        const Vec3f d = centre - q.x;
        if (dot(d, d) <= radius * radius) {
            EXPECT_EQ(b.integral[p], 1.0f) << "inside the sphere";
            EXPECT_EQ(b.solidAngle[p], float(4 * kPi)) << "inside the sphere";
            ++counts[0];
            continue;
        }
        // The scalar form's regime (its sphere guard: α/R, sin α = radius/distance).
        const double sinA = radius / length(d);
        const Vec3 a = normalize(toDouble(d));
        const Vec3 peak = table.g() < 0 ? -a : a;
        const LobeRegime w =
            lobeRegime(table.g(), sinA, std::sqrt(std::max(0.0, 2 * (1 - dot(peak, toDouble(q.v))))));
        ++counts[w.guard == 1 ? 1 : w.guard > 0 ? 2 : 3];
    }
}

TEST(LobeLanes, SphereLanesHaveTheScalarFloatBitsOnEveryLevel) {
    onEveryLevel([](const detail::LobeKernels& k) {
        int counts[4] = {0, 0, 0, 0}; // inside, guard, guard/table, table
        std::mt19937 rng(23);
        std::uniform_real_distribution<double> u(0, 1);
        for (double g : kGs) {
            const HgCapTable& table = HgCapTable::get(g);
            for (int sphere = 0; sphere < 24; ++sphere) {
                const double radius = std::pow(10.0, -3 + 3.3 * u(rng)); // 0.001 .. 2
                const Vec3 centre = randomUnit(rng) * u(rng);
                for (int batch = 0; batch < 24; ++batch) {
                    std::vector<Point> points;
                    const bool mixed = batch % 4 != 0;
                    for (int p = 0; p < kLanes; ++p) {
                        // From inside (0.1 R) to 10⁴ R; a uniform batch at one range.
                        const double lo = mixed ? 0.1 * radius : radius * std::pow(10.0, batch % 16 / 4);
                        const double hi = mixed ? 1e4 * radius : 10 * lo;
                        points.push_back(randomPoint(rng, centre, randomUnit(rng), radius, lo, hi,
                                                     Place::Anywhere, Look(int(u(rng) * 3))));
                    }
                    checkSphereBatch(k, Vec3f(centre), float(radius), table, points, counts);
                }
            }
        }
        std::printf("  lanes: %d inside, %d guard, %d guard/table, %d table\n", counts[0], counts[1],
                    counts[2], counts[3]);
        EXPECT_GT(counts[0], 300);
        EXPECT_GT(counts[1], 1000);
        EXPECT_GT(counts[2], 100);
        EXPECT_GT(counts[3], 1000);
    });
}

// A lane's result depends on its own inputs only: one point in each of the 16
// lanes, beside neighbours that take other regimes (behind, far, near, inside)
// or all copies of itself, always gives the same bits.
TEST(LobeLanes, LanesAreIndependent) {
    onEveryLevel([](const detail::LobeKernels& k) {
        std::mt19937 rng(29);
        std::uniform_real_distribution<double> u(0, 1);
        for (double g : {0.0, 0.6, 0.95}) {
            const HgEdgeTable& table = HgEdgeTable::get(g);
            const HgCapTable& capTable = HgCapTable::get(g);
            const LightPolygon lightD = randomLight(rng, 4 + int(u(rng) * 3), 0.5, false);
            const detail::LobeLanePolygon light = detail::lobeLanePolygon(toFloat(lightD));
            const detail::LobeLaneTable laneTable = detail::lobeLaneTable(table);
            const detail::LobeLaneSphere sphere = detail::lobeLaneSphere(Vec3f(0.2f, 0.1f, 0), 0.3f);
            const detail::LobeLaneCapTable laneCap = detail::lobeLaneCapTable(capTable);
            auto anyPoint = [&] {
                return randomPoint(rng, lightD.centroid, lightD.normal, 0.5, 0.01, 300,
                                   Place(int(u(rng) * 4)), Look(int(u(rng) * 3)));
            };
            for (int trial = 0; trial < 40; ++trial) {
                const Point subject = anyPoint();
                Batch same(std::vector<Point>(kLanes, subject));
                runPolygon(k, light, laneTable, same);
                Batch sameSphere(std::vector<Point>(kLanes, subject));
                runSphere(k, sphere, laneCap, sameSphere);
                for (int p = 1; p < kLanes; ++p) {
                    EXPECT_EQ(bitsOf(same.integral[p]), bitsOf(same.integral[0]));
                    EXPECT_EQ(bitsOf(sameSphere.integral[p]), bitsOf(sameSphere.integral[0]));
                }
                for (int lane = 0; lane < kLanes; ++lane) {
                    std::vector<Point> points;
                    for (int p = 0; p < kLanes; ++p)
                        points.push_back(p == lane ? subject : anyPoint());
                    Batch b(points);
                    runPolygon(k, light, laneTable, b);
                    EXPECT_EQ(bitsOf(b.integral[lane]), bitsOf(same.integral[0])) << "polygon, lane " << lane;
                    EXPECT_EQ(bitsOf(b.solidAngle[lane]), bitsOf(same.solidAngle[0]))
                        << "polygon, lane " << lane;
                    Batch s(points);
                    runSphere(k, sphere, laneCap, s);
                    EXPECT_EQ(bitsOf(s.integral[lane]), bitsOf(sameSphere.integral[0]))
                        << "sphere, lane " << lane;
                    EXPECT_EQ(bitsOf(s.solidAngle[lane]), bitsOf(sameSphere.solidAngle[0]))
                        << "sphere, lane " << lane;
                }
            }
        }
    });
}

TEST(LobeLanes, RefusesAPolygonTheKernelsCannotHold) {
    LightPolygonF light =
        toFloat(makeLightPolygon(std::vector<Vec3>{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, false, "triangle"));
    light.count = 9;
    try {
        (void)detail::lobeLanePolygon(light);
        ADD_FAILURE() << "no error";
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "lobe lane kernels: light polygon has 9 vertices (3..8 supported)");
    }
}

} // namespace
} // namespace haze::lobe
