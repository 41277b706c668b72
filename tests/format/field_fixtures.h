#pragma once
// Small fields built in code for the format tests.

#include <cmath>
#include <functional>

#include "haze/format/field.h"
#include "test_util.h"

namespace haze::testing {

/// A valid field of the given shape whose coefficient (sample (i,j,k), channel
/// c, index n) is value(i, j, k, c, n).
inline Field makeField(FieldKind kind, int order, int nShells, int nTheta, int nPhi,
                       const std::function<float(int, int, int, int, int)>& value) {
    Field f;
    f.kind = kind;
    f.shOrder = order;
    f.layout = haze::test::shellLayout(Vec3(0.5, -1.25, 2.0), 0.75, nShells, nTheta, nPhi, 0.8, 12.5);
    f.metadata.generator = "haze format tests";
    f.metadata.sourceFile = "scenes/test.gltf";
    f.metadata.nodeName = kind == FieldKind::SourceRadiance ? "Lamp" : "Table";
    f.metadata.sourceMeshHash = "0123456789abcdef";
    f.metadata.bakeParametersHash = "fedcba9876543210";
    f.metadata.bakeParametersJson = R"({"rays_per_sample":256,"sh_order":2})";
    f.metadata.worldFromObject.linear.m = {{{0, -1, 0}, {1, 0, 0}, {0, 0, 1}}};
    f.metadata.worldFromObject.translation = Vec3(0.1, 0.2, 1.0 / 3.0);
    f.metadata.sigmaT = kind == FieldKind::SourceRadiance ? 0.05 : 0.0;
    f.metadata.raysPerSample = 256;
    f.metadata.projectionNoise = 0.01;
    f.allocate();
    const int nCoeff = f.coefficientCount();
    for (int i = 0; i < nShells; ++i)
        for (int j = 0; j < nTheta; ++j)
            for (int k = 0; k < nPhi; ++k)
                for (int c = 0; c < f.channelCount(); ++c)
                    for (int n = 0; n < nCoeff; ++n) f.sample(i, j, k)[c * nCoeff + n] = value(i, j, k, c, n);
    return f;
}

/// Deterministic, irregular coefficients (no two alike, signs mixed).
inline float wiggle(int i, int j, int k, int c, int n) {
    return float(std::sin(1.3 * i + 0.7 * j + 0.37 * k + 2.1 * c + 0.9 * n) * (1 + n) + 0.001 * (i - k));
}

/// The point whose continuous lattice coordinates are (s, u, v):
/// s = shell index, u = polar index, v = azimuth index (SPEC §5).
inline Vec3 latticePoint(const ShellLayout& g, double s, double u, double v) {
    const double pi = 3.14159265358979323846;
    const double r = g.rMin * std::pow(g.rMax / g.rMin, s / (g.nShells - 1));
    const double theta = (u + 0.5) * pi / g.nTheta;
    const double phi = (v + 0.5) * 2 * pi / g.nPhi;
    return g.centre + Vec3(std::sin(theta) * std::sin(phi), std::cos(theta), std::sin(theta) * std::cos(phi)) * r;
}

} // namespace haze::testing
