#pragma once
/// \file quantize.h
/// Error-bounded quantisation of field coefficients (format/SPEC.md §6.7),
/// used by writeField() with FieldWriteOptions::relativeTolerance, and the
/// per-shell error measure it guarantees.

#include <vector>

#include "haze/format/field.h"

namespace haze {

/// Mean |DC coefficient| of channel `channel` over the samples of shell
/// `shell`: the scale D the quantisation error is measured against.
double shellMeanAbsDc(const Field& field, int shell, int channel);

struct QuantizationResult {
    /// false: float16 cannot meet the bound for some shell and channel (even
    /// plain half rounding is too coarse there); the field is left untouched.
    bool fits = true;
    /// true when some coefficient changed.
    bool changed = false;
};

/// Rounds the coefficients of every shell i, channel c and coefficient n to
/// the nearest multiple of a power-of-two step q ≤ 2·ε·D (D =
/// shellMeanAbsDc(i, c)), so that low significand bits become zero and the
/// file compresses better, while every coefficient keeps |new − old| ≤ ε·D.
/// The step starts at the largest power of two ≤ 2·ε·D and is halved until
/// the bound holds for the values as stored: as float32, or, where
/// `halfGrids[n]` is set, after float16 rounding (OpenVDB's conversion), so
/// the bound includes the half rounding. Each (shell, channel, coefficient)
/// has its own step. A shell and channel whose D is 0 or not finite keeps its
/// values exactly (half: only if they are exact halves, else fits = false).
/// Values already on the grid of the chosen step (float32) or of a step the
/// search could have chosen (half; a quantised field) are left as they are,
/// so quantising twice with the same ε changes nothing (unless the first pass needed plain half rounding, the
/// last resort). ε = 0 changes nothing. Deterministic. `halfGrids` has one
/// entry per coefficient (grid sh_NN). Throws haze::Error for ε < 0 or not
/// finite, or a wrong `halfGrids` size.
QuantizationResult quantizeCoefficients(Field& field, double relativeTolerance, const std::vector<bool>& halfGrids);
/// The same with every grid float16 (`toHalf`) or every grid float32.
QuantizationResult quantizeCoefficients(Field& field, double relativeTolerance, bool toHalf);

/// Per coefficient n (grid sh_NN): true when float16 storage can meet the
/// bound ε·D in every shell and channel, i.e. when quantizeCoefficients with
/// halfGrids[n] set cannot fail because of n. The DC and band-1 grids of an
/// SRF usually cannot: their largest values exceed 2048 steps of ε·D, beyond
/// half's 11-bit significand. Throws haze::Error for ε < 0 or not finite.
std::vector<bool> halfMeetsBound(const Field& field, double relativeTolerance);

/// The worst per-shell error of `stored` against `exact` (same kind, order
/// and layout): for each shell and channel, the largest and the RMS
/// |stored − exact| over all its coefficients, divided by the shell's
/// shellMeanAbsDc of `exact`. A shell with D = 0 and a non-zero error
/// counts as infinite. Throws haze::Error when the fields do not match.
struct ShellError {
    double maxOverDc = 0; ///< max over shells and channels of (max |error|) / D
    double rmsOverDc = 0; ///< max over shells and channels of (RMS error) / D
    int worstShell = -1, worstChannel = -1; ///< where maxOverDc is reached (−1: no error)
};
ShellError measureShellError(const Field& exact, const Field& stored);

} // namespace haze
