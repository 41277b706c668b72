// libFuzzer entry point; the work is gltf_loader_target.h, shared with the corpus
// replay test of the ordinary suite.
#include "fuzz/gltf_loader_target.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    return haze::fuzz::fuzzGltfLoader(data, size);
}
