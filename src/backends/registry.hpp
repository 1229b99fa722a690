#pragma once
// The backend registry (DESIGN.md section 8): a Backend (backends/backend.hpp) created by name
// from a BackendConfig. Adding a backend: one .cpp file with its factory, and one entry in
// registry.cpp's table.

#include <memory>
#include <string>
#include <vector>

#include "backends/backend.hpp"

namespace e3d {

// The registered names, in the table's order: builtin, remote, identity, reference.
[[nodiscard]] std::vector<std::string> backend_names();
// "builtin|remote|identity|reference", for option help and config docs.
[[nodiscard]] std::string backend_choices();

// Creates the backend `name`. Throws InputError for an unknown name (listing the valid ones) or a
// config the backend cannot use (builtin without any exemplar or self-exemplars; reference
// without a reference mesh; bad options); for remote, BackendError when the server is down or
// breaks the contract.
[[nodiscard]] std::unique_ptr<Backend> make_backend(const std::string& name,
                                                    const BackendConfig& config);

// The built-in prior's sampler defaults, from the issue-3 prototype (a local prior cannot carry
// structure through FLUX's near-pure start noise): N = 30, no time shift (μ = 0), strength 0.5,
// HFS with the swap on for the first 12 executed steps. With strength 0.5 the run starts at
// i = int(30 − 15) = 15, so the paper's t_stop = 18 (swap iff i < 12) would never swap; the swap
// limit is therefore set relative to the start: t_stop = N − (start + 12) = 3 (steps 15 … 26).
// Filter σ = 4 at latent height 128 (the same image fraction as the paper), blend until step 25.
// Used by the builtin backend, by remote when it talks to `elevate3d serve`, and by the identity
// and reference backends (whose velocity is exact, so the cheaper schedule loses nothing).
[[nodiscard]] SamplerOptions builtin_sampler_defaults();

// The built-in patch prior's: builtin_sampler_defaults() with the colour fix on
// (SamplerOptions::color_fix_sigma). Used by the builtin backend and by remote when it talks to
// `elevate3d serve`; not by identity and reference, whose velocity is exact and whose output must
// arrive unchanged.
[[nodiscard]] SamplerOptions builtin_prior_sampler_defaults();

}  // namespace e3d
