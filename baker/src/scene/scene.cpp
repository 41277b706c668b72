#include "haze/scene/scene.h"

namespace haze::scene {

bool Object::isLight(const std::vector<Material>& materials) const {
    for (std::uint32_t m : triangleMaterials)
        if (m < materials.size() && materials[m].isEmissive()) return true;
    return false;
}

std::vector<Vec3> worldPositions(const Object& object) {
    std::vector<Vec3> world;
    world.reserve(object.positions.size());
    for (const Vec3& p : object.positions) world.push_back(object.worldFromObject.applyPoint(p));
    return world;
}

} // namespace haze::scene
