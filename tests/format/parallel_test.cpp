// parallelFor (haze/format/parallel.h) and the CPU and memory limits it
// starts from (haze/format/resources.h).
#include <gtest/gtest.h>

#include <sched.h>

#include <atomic>
#include <cmath>
#include <fstream>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

#include "haze/format/parallel.h"
#include "haze/format/resources.h"
#include "test_util.h"

namespace haze {
namespace {

// A sum that depends on the order of its terms: each index writes its own
// slot, the caller reduces in index order, so any thread count gives the
// same bits.
double orderSensitiveSum(int threads, std::size_t grain) {
    const std::size_t n = 10007;
    std::vector<double> terms(n);
    ParallelOptions options;
    options.threads = threads;
    options.grain = grain;
    EXPECT_TRUE(parallelFor(n, options, [&](std::size_t begin, std::size_t end, int) {
        for (std::size_t i = begin; i < end; ++i) terms[i] = std::sin(double(i)) * 1e-3 + 1.0 / double(i + 1);
    }));
    double sum = 0;
    for (double t : terms) sum += t;
    return sum;
}

TEST(ParallelFor, ResultsDoNotDependOnTheThreadCount) {
    const double one = orderSensitiveSum(1, 1);
    for (int threads : {2, 3, 8})
        for (std::size_t grain : {1, 7, 100000}) EXPECT_EQ(orderSensitiveSum(threads, grain), one) << threads << " " << grain;
}

TEST(ParallelFor, EveryIndexOnceWorkersInRangeNeverShared) {
    const std::size_t n = 5000;
    for (int threads : {1, 2, 4}) {
        std::vector<std::atomic<int>> seen(n);
        std::vector<std::atomic<int>> busy(static_cast<std::size_t>(threads));
        std::atomic<bool> overlap{false}, outOfRange{false};
        ParallelOptions options;
        options.threads = threads;
        options.grain = 3;
        parallelFor(n, options, [&](std::size_t begin, std::size_t end, int worker) {
            if (worker < 0 || worker >= threads) {
                outOfRange = true;
                return;
            }
            if (busy[std::size_t(worker)].fetch_add(1) != 0) overlap = true; // two chunks on one slot at once
            for (std::size_t i = begin; i < end; ++i) seen[i].fetch_add(1);
            busy[std::size_t(worker)].fetch_sub(1);
        });
        EXPECT_FALSE(outOfRange) << threads;
        EXPECT_FALSE(overlap) << threads;
        for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(seen[i].load(), 1) << "index " << i << ", " << threads << " threads";
    }
}

TEST(ParallelFor, OneThreadRunsInIndexOrderOnTheCaller) {
    std::vector<std::size_t> order;
    ParallelOptions options;
    options.threads = 1;
    options.grain = 4;
    const std::thread::id caller = std::this_thread::get_id();
    bool elsewhere = false;
    parallelFor(30, options, [&](std::size_t begin, std::size_t end, int) {
        elsewhere = elsewhere || std::this_thread::get_id() != caller;
        for (std::size_t i = begin; i < end; ++i) order.push_back(i);
    });
    EXPECT_FALSE(elsewhere);
    ASSERT_EQ(order.size(), 30u);
    for (std::size_t i = 0; i < order.size(); ++i) EXPECT_EQ(order[i], i);
}

TEST(ParallelFor, ExceptionsReachTheCaller) {
    ParallelOptions options;
    options.threads = 2;
    EXPECT_THROW(parallelFor(100, options,
                             [](std::size_t begin, std::size_t, int) {
                                 if (begin == 37) throw std::runtime_error("index 37");
                             }),
                 std::runtime_error);
}

TEST(ParallelFor, CancelStopsTheChunksNotStarted) {
    std::atomic<bool> cancel{false};
    std::atomic<int> ran{0};
    ParallelOptions options;
    options.threads = 2;
    options.cancel = &cancel;
    const bool finished = parallelFor(1000, options, [&](std::size_t, std::size_t, int) {
        if (ran.fetch_add(1) == 10) cancel = true;
    });
    EXPECT_FALSE(finished);
    EXPECT_LT(ran.load(), 1000);
}

TEST(ParallelFor, ProgressOnTheCallingThreadEndsAtTheCount) {
    const std::thread::id caller = std::this_thread::get_id();
    std::vector<std::size_t> reports;
    bool elsewhere = false;
    ParallelOptions options;
    options.threads = 2;
    options.progressSeconds = 0;
    options.progress = [&](std::size_t done, std::size_t count) {
        elsewhere = elsewhere || std::this_thread::get_id() != caller;
        EXPECT_EQ(count, 64u);
        reports.push_back(done);
    };
    parallelFor(64, options, [](std::size_t, std::size_t, int) {});
    EXPECT_FALSE(elsewhere);
    ASSERT_FALSE(reports.empty());
    EXPECT_EQ(reports.back(), 64u);
    for (std::size_t i = 1; i < reports.size(); ++i) EXPECT_LE(reports[i - 1], reports[i]);
}

TEST(Resources, ThreadsZeroIsTheAffinityMaskCappedByTheQuota) {
    cpu_set_t set;
    ASSERT_EQ(sched_getaffinity(0, sizeof set, &set), 0);
    int expected = CPU_COUNT(&set);
    if (const auto quota = processCgroupLimits().cpus) expected = std::min(expected, int(std::ceil(*quota - 1e-9)));
    EXPECT_EQ(availableCpus(), std::max(1, expected));
    EXPECT_EQ(resolveThreadCount(0), availableCpus());
    EXPECT_EQ(resolveThreadCount(3), 3);
    EXPECT_EQ(memoryBudget(0), availableMemoryBytes() / 2);
    EXPECT_EQ(memoryBudget(12345), 12345u);
}

void writeFile(const std::filesystem::path& path, const std::string& text) {
    std::filesystem::create_directories(path.parent_path());
    std::ofstream(path) << text;
}

// A cgroup v2 tree as Kubernetes or systemd leaves it: the pod's quota on a
// parent, a tighter memory limit on the leaf; "max" means none.
TEST(Resources, CgroupV2LimitsOfTheCgroupAndItsAncestors) {
    const std::filesystem::path root = test::freshDir("resources", "v2");
    for (const auto& [file, text] : {std::pair<const char*, const char*>{"kubepods/cpu.max", "150000 100000\n"},
                                     {"kubepods/memory.max", "max\n"},
                                     {"kubepods/pod1/cpu.max", "max 100000\n"},
                                     {"kubepods/pod1/memory.max", "2147483648\n"}})
        writeFile(root / file, text);
    const std::string mountInfo = "30 20 0:26 / " + root.string() + " rw,nosuid - cgroup2 cgroup2 rw\n";
    const CgroupLimits limits = readCgroupLimits("0::/kubepods/pod1\n", mountInfo);
    ASSERT_TRUE(limits.cpus);
    EXPECT_DOUBLE_EQ(*limits.cpus, 1.5);
    ASSERT_TRUE(limits.memoryBytes);
    EXPECT_EQ(*limits.memoryBytes, 2147483648u);
    // No files, no limits.
    const CgroupLimits none = readCgroupLimits("0::/elsewhere\n", mountInfo);
    EXPECT_FALSE(none.cpus);
    EXPECT_FALSE(none.memoryBytes);
}

// cgroup v1 (Slurm's task/cgroup on older systems): cfs quota and the memory
// controller's limit, "no limit" as −1 and as the huge page-counter value.
TEST(Resources, CgroupV1QuotaAndMemoryLimit) {
    const std::filesystem::path root = test::freshDir("resources", "v1");
    for (const auto& [file, text] : {std::pair<const char*, const char*>{"cpu/slurm/job7/cpu.cfs_quota_us", "50000\n"},
                                     {"cpu/slurm/job7/cpu.cfs_period_us", "100000\n"},
                                     {"cpu/slurm/cpu.cfs_quota_us", "-1\n"},
                                     {"cpu/slurm/cpu.cfs_period_us", "100000\n"},
                                     {"memory/slurm/job7/memory.limit_in_bytes", "1073741824\n"},
                                     {"memory/slurm/memory.limit_in_bytes", "9223372036854771712\n"}})
        writeFile(root / file, text);
    const std::string mountInfo = "33 32 0:30 / " + (root / "cpu").string() + " rw - cgroup cgroup rw,cpu\n" +
                                  "36 32 0:33 / " + (root / "memory").string() + " rw - cgroup cgroup rw,memory\n";
    const CgroupLimits limits = readCgroupLimits("4:memory:/slurm/job7\n1:cpu:/slurm/job7\n", mountInfo);
    ASSERT_TRUE(limits.cpus);
    EXPECT_DOUBLE_EQ(*limits.cpus, 0.5);
    ASSERT_TRUE(limits.memoryBytes);
    EXPECT_EQ(*limits.memoryBytes, 1073741824u);
}

} // namespace
} // namespace haze
