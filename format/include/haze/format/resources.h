#pragma once
/// \file resources.h
/// What this process may use of the machine: CPUs and memory as the CPU
/// affinity mask and the cgroup limits (what Slurm, Kubernetes and
/// `docker --cpus` set) allow, not what the machine has. Thread counts and
/// memory budgets of every tool start here.

#include <cstdint>
#include <optional>
#include <string>

namespace haze {

/// Limits of this process's cgroup and its ancestors (the smallest wins).
struct CgroupLimits {
    /// CPU bandwidth in CPUs (cgroup v2 `cpu.max` quota / period, v1
    /// `cpu.cfs_quota_us / cpu.cfs_period_us`); empty: unlimited.
    std::optional<double> cpus;
    /// cgroup v2 `memory.max`, v1 `memory.limit_in_bytes`; empty: unlimited.
    std::optional<std::uint64_t> memoryBytes;
};

/// Reads the limits of the cgroup named in `procSelfCgroup` (the text of
/// /proc/self/cgroup) under the cgroup mounts listed in `mountInfo` (the
/// text of /proc/self/mountinfo), v2 and v1 alike. Unreadable or missing
/// files mean "no limit". Never throws.
CgroupLimits readCgroupLimits(const std::string& procSelfCgroup, const std::string& mountInfo);

/// The limits of this process (readCgroupLimits of /proc/self/…).
CgroupLimits processCgroupLimits();

/// CPUs this process may run on: the CPUs of its affinity mask
/// (sched_getaffinity: taskset, Slurm's cgroup/affinity plugins), capped by
/// the cgroup CPU quota rounded up; at least 1.
int availableCpus();

/// Memory this process may use in bytes: the physical memory, capped by
/// the cgroup memory limit.
std::uint64_t availableMemoryBytes();

/// The memory budget of a bake or a render: `requestedBytes` when non-zero,
/// else half of availableMemoryBytes().
std::uint64_t memoryBudget(std::uint64_t requestedBytes);

/// `bytes` in GiB with two decimals ("1.50 GiB"), as budget messages print it.
std::string formatGiB(std::uint64_t bytes);

} // namespace haze
