#pragma once
/// \file slice.h
/// One shell of a field asset as a latitude–longitude image
/// (`haze-view slice`), for looking at what was baked.
///
/// The image is nPhi × nTheta pixels, one per stored sample of the shell:
/// pixel (x = k, y = j) is sample (shell, j, k), so row 0 is the polar row
/// nearest +Y (θ_0 = ½·π/nTheta) and column 0 is φ_0 = ½·2π/nPhi (from +Z
/// toward +X), following the layout of field.h. No interpolation.

#include <optional>
#include <string>

#include "haze/format/field.h"
#include "haze/format/math.h"
#include "haze/view/image.h"

namespace haze::view {

struct SliceOptions {
    int shell = 0; ///< 0 … nShells−1
    /// Empty: the DC term, coefficient 0 of every channel times y0 = 1/(2√π).
    /// Since f_0 = ∫ f y0 dω, f_0·y0 is the mean of f over the sphere of
    /// directions: an SRF's mean incident radiance, an OOF's unoccluded
    /// fraction. Layer "dc".
    /// Set: the reconstruction Σ_i c_i y_i(dir) toward this direction (field
    /// frame; normalised here; must be non-zero and finite): the SRF's
    /// radiance arriving from `dir`, an OOF's visibility toward `dir`.
    /// Layer "reconstruction".
    std::optional<Vec3> direction;
};

/// Builds the slice image: one layer with field.channelCount() channels
/// (3 for an SRF, 1 for an OOF). `context` (normally the file's path) prefixes
/// error messages. Throws haze::Error for a shell out of range (naming the
/// valid range), a zero or non-finite direction, or a field whose coefficient
/// array does not match its layout.
Image sliceShell(const Field& field, const SliceOptions& options, const std::string& context);

/// Writes a slice by the extension of `path`: ".exr" (float) or ".png"
/// (tone-mapped with `exposureEv`, see writePng; one channel becomes grey).
/// Throws haze::Error for another extension or a failed write.
void writeSliceImage(const Image& slice, const std::string& path, double exposureEv = 0.0);

/// The `haze-view slice` subcommand: argv[0] is the subcommand name, the
/// options follow. Prints to stdout/stderr; returns 0 when written, 1 for an
/// unreadable asset, a bad shell or a failed write, 2 for a usage error.
int runSlice(int argc, char** argv);

} // namespace haze::view
