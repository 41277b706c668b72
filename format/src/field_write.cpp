// Writing field assets (format/SPEC.md §6): the storage decisions (scalar
// SRF, per-grid precision, error-bounded quantisation), the grids, the file
// metadata from the key table, then the container's finishing steps.
#include "haze/format/field_io.h"

#include <openvdb/io/File.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "haze/format/atomic_file.h"
#include "haze/format/hash.h"
#include "haze/format/quantize.h"
#include "haze/format/scalar_srf.h"
#include "vdb_container.h"
#include "vdb_internal.h"

namespace haze {
namespace detail {

std::string coefficientHash(const std::vector<float>& values, const std::vector<bool>& roundToHalf) {
    const std::size_t nCoeff = roundToHalf.size();
    Sha256 hash;
    constexpr std::size_t kChunk = 4096;
    std::uint32_t words[kChunk];
    std::uint8_t bytes[kChunk * 4];
    for (std::size_t start = 0; start < values.size(); start += kChunk) {
        const std::size_t count = std::min(kChunk, values.size() - start);
        for (std::size_t n = 0; n < count; ++n) {
            float v = values[start + n];
            if (roundToHalf[(start + n) % nCoeff]) v = float(openvdb::math::half(v)); // the conversion OpenVDB's writer applies
            std::memcpy(&words[n], &v, 4);
            for (int b = 0; b < 4; ++b) bytes[4 * n + b] = std::uint8_t(words[n] >> (8 * b));
        }
        hash.update(bytes, count * 4);
    }
    return hash.hexDigest();
}

} // namespace detail

namespace {

/// A zeroed field of `kind` with the order, layout and metadata of `like`.
Field allocatedLike(const Field& like, FieldKind kind) {
    Field f;
    f.kind = kind;
    f.shOrder = like.shOrder;
    f.layout = like.layout;
    f.metadata = like.metadata;
    f.allocate();
    return f;
}

/// The scalar field s of an SRF with srfColour as a one-channel field (kind
/// OOF only so that Field's channel count is 1; it is never written as an OOF).
Field scalarOfSrf(const Field& srf) {
    Field scalar = allocatedLike(srf, FieldKind::ObjectOcclusion);
    scalar.coefficients = srfScalarChannel(srf, srfColourReference(*srf.metadata.srfColour));
    return scalar;
}

void checkWritable(const Field& input, const std::string& path, const FieldWriteOptions& options) {
    const auto issues = validate(input);
    if (!issues.empty()) {
        std::string message = path + ": refusing to write an invalid field: " + issues.front().where + ": " +
                              issues.front().message;
        if (issues.size() > 1) message += " (and " + std::to_string(issues.size() - 1) + " more)";
        throw Error(message);
    }
    for (const auto& [key, value] : input.metadata.extra)
        if (detail::isReservedKey(key))
            throw Error(path + ": metadata extra key " + key + " collides with a key the format defines");
    const double epsilon = options.relativeTolerance;
    if (!std::isfinite(epsilon) || epsilon < 0)
        throw Error(path + ": relative tolerance " + std::to_string(epsilon) + " must be finite and ≥ 0");
}

/// The values to store: `source` (the field, or a scalar SRF's scalar
/// field) quantised within ε (SPEC §6.7) on a copy, with the per-grid
/// precision in result.gridSavedAsHalf.
Field quantised(const Field& input, const Field& source, bool scalarSrf, double epsilon, bool wantHalf,
                FieldWriteResult& result, const std::string& path) {
    // A scalar SRF's bound must hold for the channels a reader rebuilds
    // (colour · s, rounded once): checked, and the scalar quantised again
    // with a slightly smaller ε where that rounding tips a value over it.
    double epsilonUsed = epsilon;
    Field quantized;
    for (int attempt = 0;; ++attempt) {
        quantized = source;
        // A grid where half rounding alone breaks the bound in some shell is
        // stored as float32 (the bound wins); the others as half.
        if (wantHalf) result.gridSavedAsHalf = halfMeetsBound(source, epsilonUsed);
        const QuantizationResult q = quantizeCoefficients(quantized, epsilonUsed, result.gridSavedAsHalf);
        if (!q.fits) throw Error(path + ": internal error: quantisation missed the bound of a float16 grid");
        result.quantizationChangedValues = q.changed;
        if (!scalarSrf ||
            measureShellError(input, expandScalarSrf(input, quantized, result.gridSavedAsHalf)).maxOverDc <= epsilon)
            break;
        if (attempt == 8) throw Error(path + ": internal error: quantisation of the scalar SRF missed the bound");
        epsilonUsed *= 1 - 1.0 / 256;
    }
    // Second rounding of an already quantised field: the errors add, and
    // its D moved by at most ε₀·D, hence ε₀ + ε + ε₀·ε.
    const double before = input.metadata.quantizationTolerance;
    if (result.quantizationChangedValues) result.quantizationTolerance = before + epsilon + before * epsilon;
    return quantized;
}

/// Beyond ±65504 a half is infinite and the file would fail validation on read.
void checkHalfRange(const Field& field, const std::vector<bool>& halfGrids, const std::string& path) {
    const std::size_t nCoeff = std::size_t(field.coefficientCount());
    for (std::size_t n = 0; n < field.coefficients.size(); ++n)
        if (halfGrids[n % nCoeff] && !std::isfinite(float(openvdb::math::half(field.coefficients[n]))))
            throw Error(path + ": coefficient " + std::to_string(field.coefficients[n]) +
                        " is outside the float16 range (|x| < 65520); write float32 storage");
}

/// One grid per coefficient: Vec3 for an RGB SRF, float otherwise.
openvdb::GridPtrVec coefficientGrids(const Field& field, const std::vector<bool>& halfGrids) {
    const ShellLayout& g = field.layout;
    const int nCoeff = field.coefficientCount();
    openvdb::GridPtrVec grids;
    for (int n = 0; n < nCoeff; ++n) {
        openvdb::GridBase::Ptr base;
        auto fill = [&](auto grid, auto valueAt) {
            auto accessor = grid->getAccessor();
            for (int i = 0; i < g.nShells; ++i)
                for (int j = 0; j < g.nTheta; ++j)
                    for (int k = 0; k < g.nPhi; ++k)
                        accessor.setValue(openvdb::Coord(i, j, k), valueAt(field.sample(i, j, k)));
            // Exact-equality pruning folds constant leaves into active tiles:
            // smaller files, identical values.
            grid->pruneGrid(0.0f);
            base = grid;
        };
        if (field.kind == FieldKind::SourceRadiance)
            fill(openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f)), [&](const float* s) {
                return openvdb::Vec3s(s[0 * nCoeff + n], s[1 * nCoeff + n], s[2 * nCoeff + n]);
            });
        else
            fill(openvdb::FloatGrid::create(0.0f), [&](const float* s) { return s[n]; });
        base->setName(detail::gridName(n));
        base->setSaveFloatAsHalf(halfGrids[std::size_t(n)]);
        grids.push_back(base);
    }
    return grids;
}

/// Writes grids and metadata to a temporary beside `path`, then patches the
/// grid hashes and the UUID into it, and renames it onto `path`.
void writeContainer(const std::string& path, const openvdb::GridPtrVec& grids, const openvdb::MetaMap& meta,
                    Compression compression, int gridCount) {
    std::uint32_t flags = openvdb::io::COMPRESS_ACTIVE_MASK;
    if (compression == Compression::Blosc) flags |= openvdb::io::COMPRESS_BLOSC;
    if (compression == Compression::Zip) flags |= openvdb::io::COMPRESS_ZIP;
    writeFileAtomically(path, [&](const std::string& temporary) {
        detail::guarded(path, "write failed", [&] {
            openvdb::io::File file(temporary);
            file.setCompression(flags);
            file.write(grids, meta);
            file.close();
            std::error_code ec;
            const auto size = std::filesystem::file_size(temporary, ec);
            if (size == 0 || ec) throw Error(path + ": write failed: temporary file " + temporary + " is empty");
            detail::patchGridHashes(temporary, path, gridCount);
            detail::makeFileUuidDeterministic(temporary, path);
        });
    });
}

} // namespace

Field expandScalarSrf(const Field& srf, const Field& scalar, const std::vector<bool>& roundToHalf) {
    Field out = allocatedLike(srf, FieldKind::SourceRadiance);
    std::vector<float> values = scalar.coefficients;
    if (!roundToHalf.empty()) {
        const std::size_t n = roundToHalf.size();
        for (std::size_t i = 0; i < values.size(); ++i)
            if (roundToHalf[i % n]) values[i] = float(openvdb::math::half(values[i]));
    }
    setSrfChannels(out, *srf.metadata.srfColour, values.data());
    return out;
}

FieldWriteResult writeField(const Field& input, const std::string& path, const FieldWriteOptions& options) {
    checkWritable(input, path, options);
    detail::initializeOpenVdb();
    const bool wantHalf = options.precision == StoragePrecision::Float16;
    FieldWriteResult result;
    result.quantizationTolerance = input.metadata.quantizationTolerance;
    // An SRF of one colour is stored as its scalar field (format 2.0, SPEC
    // §6.8): quantisation and the grids below see it as a one-channel field.
    result.scalarSrf = input.kind == FieldKind::SourceRadiance && input.metadata.srfColour && options.scalarSrf;
    const Field scalar = result.scalarSrf ? scalarOfSrf(input) : Field{};
    const Field& source = result.scalarSrf ? scalar : input;
    // Precision per grid (SPEC §6.5): OpenVDB records half storage per grid.
    result.gridSavedAsHalf.assign(std::size_t(input.coefficientCount()), wantHalf);
    Field quantizedField;
    if (options.relativeTolerance > 0) {
        quantizedField = quantised(input, source, result.scalarSrf, options.relativeTolerance, wantHalf, result, path);
    } else if (wantHalf && result.quantizationTolerance > 0) {
        // Plain half rounding on top of a quantised field voids its bound,
        // unless every value is already a half.
        for (const float v : source.coefficients)
            if (float(openvdb::math::half(v)) != v) {
                result.quantizationTolerance = 0;
                break;
            }
    }
    const Field& field = options.relativeTolerance > 0 ? quantizedField : source;
    const std::vector<bool>& halfGrids = result.gridSavedAsHalf;
    const bool half = std::find(halfGrids.begin(), halfGrids.end(), true) != halfGrids.end();
    result.precision = half ? StoragePrecision::Float16 : StoragePrecision::Float32;
    checkHalfRange(field, halfGrids, path);

    detail::guarded(path, "write failed", [&] {
        detail::WriteFacts facts;
        facts.scalarSrf = result.scalarSrf;
        facts.half = half;
        facts.compression = options.compression;
        facts.quantizationTolerance = result.quantizationTolerance;
        facts.gridCount = field.coefficientCount();
        facts.coefficientSha256 =
            result.scalarSrf ? detail::coefficientHash(expandScalarSrf(input, field, halfGrids).coefficients,
                                                       std::vector<bool>(halfGrids.size(), false))
                             : detail::coefficientHash(field.coefficients, halfGrids);
        writeContainer(path, coefficientGrids(field, halfGrids), detail::fileMetadata(input, facts), options.compression,
                       facts.gridCount);
    });
    return result;
}

} // namespace haze
