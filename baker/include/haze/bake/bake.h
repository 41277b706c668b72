#pragma once
/// \file bake.h
/// haze::bake — turns a scene into field assets: one SRF per light and one
/// OOF per object (a light gets both: it shadows other lights). The haze-bake
/// tool is a thin main over bake(); a DCC plug-in or pipeline service can call
/// it in-process.

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "haze/format/field.h"
#include "haze/scene/repair.h"
#include "haze/scene/scene.h"

namespace haze::bake {

/// Every parameter of a bake. Absent optionals take the documented defaults.
struct BakeParameters {
    std::optional<double> sigmaT;   ///< extinction (1/m); else scene.medium.sigmaT; required with lights
    int nShells = 32;               ///< 2..1024
    int nTheta = 32;                ///< 1..1024
    int nPhi = 32;                  ///< 1..2048
    int shOrder = 4;                ///< L, 2..8
    int raysPerSample = 0;          ///< 0: chosen from the layout (see bake.cpp)
    std::optional<double> rMin;     ///< metres; default 0.2·R
    std::optional<double> rMax;     ///< metres; default 8·R (OOF), from the cutoff (SRF)
    double srfCutoff = 1e-3;        ///< SRF r_max: where the light's peak falls below this fraction
    bool repair = true;
    bool halfStorage = false;
    int threads = 0;                ///< 0: all cores
    std::vector<std::string> only;  ///< object names to bake; empty: all
};

enum class LogLevel { Detail, Info, Warning };

/// Reported while baking; the callback runs on the calling thread.
struct Progress {
    std::string objectName;
    FieldKind kind = FieldKind::ObjectOcclusion;
    int assetIndex = 0, assetCount = 0; ///< which asset of how many
    double assetFraction = 0;           ///< 0..1 within this asset
    double overallFraction = 0;         ///< 0..1 over the whole bake (by estimated cost)
    double elapsedSeconds = 0;
};

/// One written asset.
struct AssetRecord {
    std::string objectName;
    std::string nodeName;
    FieldKind kind = FieldKind::ObjectOcclusion;
    std::string path;            ///< as written
    std::string fileSha256;
    std::string meshHash;
    std::string parametersHash;
    std::string parametersJson;  ///< canonical JSON of the parameters that shaped this asset
    bool repairEnabled = true;
    scene::RepairReport repair;
    std::int64_t raysPerSample = 0;
    std::int64_t raysTraced = 0;
    double projectionNoise = 0;
    double bakeSeconds = 0;
    double writeSeconds = 0;
    std::int64_t fileSizeBytes = 0;
};

struct BakeCallbacks {
    std::function<void(const Progress&)> progress;
    std::function<void(LogLevel, const std::string&)> log;
    std::function<void(const AssetRecord&)> assetWritten;
    /// Polled often; when it becomes true the bake stops, removes any
    /// temporary file and throws haze::Error("... cancelled"). Already
    /// written assets stay (each is complete).
    const std::atomic<bool>* cancel = nullptr;
};

struct BakeReport {
    std::vector<AssetRecord> assets;
    std::string manifestPath;
    double totalSeconds = 0;
};

/// Rays per sample when BakeParameters::raysPerSample is 0. Chosen so that
/// the projection noise of the default layout stays below 1e-3 of the DC
/// term on the example scene (README, "Bake accuracy"); every asset records
/// its own estimate (`haze:projection_noise`).
constexpr int kDefaultRaysPerSample = 2048;

/// `<objectName>.srf.vdb` / `<objectName>.oof.vdb`.
std::string assetFileName(const std::string& objectName, FieldKind kind);

/// One asset as the JSON object of manifest.json's "assets" array (and of
/// haze-bake --json), on one line.
std::string assetRecordJson(const AssetRecord& record);

/// Bakes `scene` into `outputDirectory` (created if missing):
/// `<name>.srf.vdb`, `<name>.oof.vdb`, then `manifest.json`, each written
/// atomically. Throws haze::Error naming the file, object and problem for
/// bad input (no objects, zero-area emitter, missing σt with lights, bad
/// parameters) before anything is written.
BakeReport bake(const scene::Scene& scene, const BakeParameters& parameters,
                const std::string& outputDirectory, const BakeCallbacks& callbacks = {});

} // namespace haze::bake
