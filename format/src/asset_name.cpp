#include "haze/format/asset_name.h"

#include <filesystem>

namespace haze {

std::string assetFileName(const std::string& objectName, FieldKind kind) {
    return objectName + "." + std::string(toString(kind)) + ".vdb";
}

std::string assetPath(const std::string& directory, const std::string& objectName, FieldKind kind) {
    return (std::filesystem::path(directory) / assetFileName(objectName, kind)).string();
}

bool parseAssetFileName(const std::string& path, std::string& objectName, FieldKind& kind) {
    const std::string file = std::filesystem::path(path).filename().string();
    for (FieldKind k : {FieldKind::SourceRadiance, FieldKind::ObjectOcclusion}) {
        const std::string suffix = assetFileName("", k);
        if (file.size() > suffix.size() && file.compare(file.size() - suffix.size(), suffix.size(), suffix) == 0) {
            objectName = file.substr(0, file.size() - suffix.size());
            kind = k;
            return true;
        }
    }
    return false;
}

} // namespace haze
