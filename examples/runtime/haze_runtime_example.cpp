// A runtime's use of haze::format alone: read field assets, place them where
// they were baked, and evaluate the in-scattered radiance of the fields
// method at points. It links haze::format and nothing else of haze.
//
//   haze-runtime-example [--sigma-s S] [--g G] ASSET.vdb...  < points
//
// Each line of standard input is "x y z vx vy vz" (a world point and the unit
// view direction, camera toward the point); each output line is the
// in-scattered radiance "r g b" there. Assets are grouped into objects by
// their haze:node_name (an SRF and an OOF for a light, an OOF for an
// occluder) and left in their bake pose.

#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "haze/format/error.h"
#include "haze/format/field_evaluator.h"
#include "haze/format/field_io.h"
#include "haze/format/isa.h"

namespace {

int usage() {
    std::fprintf(stderr, "usage: haze-runtime-example [--sigma-s S] [--g G] ASSET.vdb...  < \"x y z vx vy vz\" lines\n");
    return 2;
}

} // namespace

int main(int argc, char** argv) {
    double sigmaS = 0.1, g = 0.3;
    std::vector<std::string> paths;
    for (int a = 1; a < argc; ++a) {
        const std::string arg = argv[a];
        if ((arg == "--sigma-s" || arg == "--g") && a + 1 < argc) {
            char* end = nullptr;
            const double v = std::strtod(argv[++a], &end);
            if (!end || *end) return usage();
            (arg == "--g" ? g : sigmaS) = v;
        } else if (!arg.empty() && arg[0] == '-') {
            return usage();
        } else {
            paths.push_back(arg);
        }
    }
    if (paths.empty()) return usage();
    try {
        // One object per node name, in the order the files were given.
        std::vector<haze::FieldEvaluator::Object> objects;
        std::map<std::string, std::size_t> byName;
        std::vector<bool> haveOof;
        for (const std::string& path : paths) {
            haze::Field field = haze::readField(path);
            const std::string name = field.metadata.nodeName;
            auto [it, added] = byName.emplace(name, objects.size());
            if (added) {
                objects.emplace_back();
                haveOof.push_back(false);
                objects.back().name = name;
                objects.back().worldFromObject = field.metadata.worldFromObject; // where it was baked
            }
            haze::FieldEvaluator::Object& object = objects[it->second];
            if (field.kind == haze::FieldKind::SourceRadiance) {
                object.srfLabel = path;
                object.srf = std::move(field);
            } else {
                object.oofLabel = path;
                object.oof = std::move(field);
                haveOof[it->second] = true;
            }
        }
        for (std::size_t o = 0; o < objects.size(); ++o)
            if (!haveOof[o]) throw haze::Error("object \"" + objects[o].name + "\": no OOF among the assets given");
        const haze::FieldEvaluator evaluator(std::move(objects));
        haze::FieldEvaluator::Scratch scratch(evaluator);
        std::fprintf(stderr, "haze-runtime-example: %d objects, %d lights, L = %d, kernels %s\n",
                     evaluator.objectCount(), evaluator.lightCount(), evaluator.order(),
                     std::string(haze::toString(haze::activeIsaLevel())).c_str());
        std::vector<haze::Vec3> points, views;
        double x, y, z, vx, vy, vz;
        while (std::scanf("%lf %lf %lf %lf %lf %lf", &x, &y, &z, &vx, &vy, &vz) == 6) {
            points.emplace_back(x, y, z);
            views.emplace_back(vx, vy, vz);
        }
        std::vector<haze::Vec3> radiance(points.size());
        evaluator.inScatteringMany(points.data(), views.data(), int(points.size()), sigmaS, g, scratch,
                                   radiance.data());
        for (const haze::Vec3& r : radiance) std::printf("%.17g %.17g %.17g\n", r.x, r.y, r.z);
    } catch (const haze::Error& e) {
        std::fprintf(stderr, "haze-runtime-example: %s\n", e.what());
        return 1;
    }
    return 0;
}
