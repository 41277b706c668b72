#pragma once
/// \file scalar_srf.h
/// The one-colour SRF rule (format/SPEC.md §6.8), in one place for the
/// baker, the writer, the reader, validation and the renderer: an SRF whose
/// light has one emission colour is colour × one scalar field s, channel c of
/// every coefficient k exactly colour[c] · s_k in float32 (one rounding),
/// where s is the channel whose colour component is 1.

#include <array>
#include <cstddef>
#include <optional>
#include <vector>

#include "haze/format/field.h"
#include "haze/format/math.h"

namespace haze {

/// A valid `haze:srf_colour`: components finite and ≥ 0, the largest exactly 1.
bool validSrfColour(const std::array<float, 3>& colour);

/// The colour of a light of emission `emission` (linear RGB): emission
/// divided by its largest component, in float32, with that component exactly
/// 1; `reference` receives the largest component's channel (the first of
/// equals). Empty when that component is not finite and > 0.
std::optional<std::array<float, 3>> srfColourOfEmission(const Vec3& emission, int& reference);

/// The scalar field of an RGB SRF: channel `reference` of every sample,
/// coefficientCount() floats per sample in sample order.
std::vector<float> srfScalarChannel(const Field& srf, int reference);

/// Sets every channel c of the SRF `srf` (allocated) to colour[c] · s, s the
/// scalar field given as coefficientCount() floats per sample.
void setSrfChannels(Field& srf, const std::array<float, 3>& colour, const float* scalar);

/// How many coefficients of an SRF are not colour[c] · s for the reference
/// channel's s (srfColourReference); 0 when the rule holds exactly.
std::size_t srfColourMismatches(const Field& srf, const std::array<float, 3>& colour);

} // namespace haze
