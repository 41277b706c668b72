// parallelFor (parallel.h) over a oneTBB task arena: the one file that
// includes oneTBB's scheduler.
#include "haze/format/parallel.h"

#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/info.h>
#include <tbb/parallel_for.h>
#include <tbb/partitioner.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <memory>
#include <thread>

#include "haze/format/resources.h"

namespace haze {

int resolveThreadCount(int threads) { return threads > 0 ? threads : availableCpus(); }

bool parallelFor(std::size_t count, const ParallelOptions& options,
                 const std::function<void(std::size_t, std::size_t, int)>& body) {
    auto cancelled = [&] { return options.cancel && options.cancel->load(std::memory_order_relaxed); };
    if (count == 0) return !cancelled();
    const std::size_t grain = std::max<std::size_t>(options.grain, 1);
    const std::size_t chunks = (count + grain - 1) / grain;
    const int threads = int(std::min<std::size_t>(std::size_t(resolveThreadCount(options.threads)), chunks));
    // oneTBB starts default_concurrency() − 1 workers (the affinity mask's
    // CPUs); an explicit larger count needs the pool raised while it runs.
    std::unique_ptr<tbb::global_control> raise;
    if (threads > tbb::info::default_concurrency())
        raise = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, std::size_t(threads));

    using Clock = std::chrono::steady_clock;
    const std::thread::id caller = std::this_thread::get_id();
    Clock::time_point lastReport = Clock::now();
    std::atomic<std::size_t> done{0};
    auto runChunk = [&](std::size_t c, int worker) {
        if (cancelled()) return;
        const std::size_t begin = c * grain, end = std::min(count, begin + grain);
        body(begin, end, worker);
        const std::size_t finished = done.fetch_add(end - begin) + (end - begin);
        if (options.progress && std::this_thread::get_id() == caller &&
            std::chrono::duration<double>(Clock::now() - lastReport).count() >= options.progressSeconds) {
            lastReport = Clock::now();
            options.progress(finished, count);
        }
    };
    if (threads <= 1) {
        for (std::size_t c = 0; c < chunks; ++c) runChunk(c, 0);
    } else {
        tbb::task_arena arena(threads);
        arena.execute([&] {
            tbb::parallel_for(
                tbb::blocked_range<std::size_t>(0, chunks, 1),
                [&](const tbb::blocked_range<std::size_t>& range) {
                    const int worker = std::max(0, tbb::this_task_arena::current_thread_index());
                    // Isolated: a worker waiting inside the body (oneTBB work of OpenVDB
                    // or Embree) must not start another chunk on the same worker slot.
                    tbb::this_task_arena::isolate([&] {
                        for (std::size_t c = range.begin(); c != range.end(); ++c) runChunk(c, worker);
                    });
                },
                tbb::simple_partitioner());
        });
    }
    if (cancelled()) return false;
    if (options.progress) options.progress(count, count);
    return true;
}

} // namespace haze
