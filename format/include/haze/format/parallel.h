#pragma once
/// \file parallel.h
/// The one parallel loop of haze (bake, projection, render, benchmarks), over
/// oneTBB. Results must depend only on the index, never on the worker or the
/// thread count: a body writes its index's own output, and any reduction is
/// done afterwards in index order by the caller, so assets and images are
/// bit for bit the same for any thread count.

#include <atomic>
#include <cstddef>
#include <functional>

namespace haze {

/// `threads` when > 0, else availableCpus() (resources.h): `--threads 0`
/// means the CPUs this process may use, not the machine's.
int resolveThreadCount(int threads);

struct ParallelOptions {
    int threads = 0;       ///< workers, the calling thread among them (0: resolveThreadCount(0))
    std::size_t grain = 1; ///< indices per chunk (a chunk is one call of the body)
    /// Polled before every chunk: once set, chunks not yet started are skipped.
    const std::atomic<bool>* cancel = nullptr;
    /// progress(done, count): indices finished of `count`. Called on the
    /// calling thread only, between its chunks, at most every
    /// progressSeconds, and once with done = count when every chunk ran.
    std::function<void(std::size_t done, std::size_t count)> progress;
    double progressSeconds = 0.1;
};

/// Runs body(begin, end, worker) over [0, count) in chunks of options.grain
/// indices on up to options.threads workers (a oneTBB arena of that
/// concurrency; a count above what oneTBB would start by default is granted).
/// With one worker the chunks run in index order on the calling thread.
/// `worker` in [0, threads) tells which worker runs the chunk, for per-worker
/// scratch only; two chunks never run on one worker at once. An exception
/// thrown by the body stops the chunks not yet started and is rethrown here.
/// Returns false when options.cancel stopped it.
bool parallelFor(std::size_t count, const ParallelOptions& options,
                 const std::function<void(std::size_t begin, std::size_t end, int worker)>& body);

} // namespace haze
