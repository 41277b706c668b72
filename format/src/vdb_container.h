#pragma once
// The OpenVDB container of a field asset, checked byte by byte before
// OpenVDB parses it (format/SPEC.md §2, §6.3, §6.6): the bounds-checked
// pre-scan, the per-grid section hashes, and the writer's finishing steps
// (hash patching, deterministic UUID). Internal to format/.

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

namespace haze::detail {

/// "sh_00" … : the grid of coefficient n.
inline std::string gridName(int n) {
    char name[16];
    std::snprintf(name, sizeof name, "sh_%02d", n);
    return name;
}

/// Cheap checks before OpenVDB sees the file (exists, regular, non-empty,
/// OpenVDB magic), so the common mistakes get a plain message; the size.
std::int64_t checkFile(const std::string& path);

class ContainerScan;

/// checkFile() and the bounds-checked walk over the whole container; then
/// what a reader needs before letting OpenVDB parse a grid.
class ContainerCheck {
public:
    explicit ContainerCheck(const std::string& path); ///< throws haze::Error naming the path
    ~ContainerCheck();
    std::int64_t fileSize() const { return mSize; }
    /// The grid descriptors' names, in file order.
    std::vector<std::string> gridNames() const;
    /// Every grid section against `haze:grid_sha256`; throws haze::Error.
    void verifyGridHashes();

private:
    std::int64_t mSize = 0;
    std::unique_ptr<ContainerScan> mScan;
};

/// Patches the digests of the grid sections of the written `file` into its
/// `haze:grid_sha256` placeholder (same length, so no offset moves); `label`
/// names the asset in messages.
void patchGridHashes(const std::string& file, const std::string& label, int gridCount);

/// Replaces OpenVDB's random file UUID by one derived from the content.
void makeFileUuidDeterministic(const std::string& temporary, const std::string& path);

} // namespace haze::detail
