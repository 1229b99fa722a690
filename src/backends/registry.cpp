#include "backends/registry.hpp"

#include "core/error.hpp"

namespace e3d {

// One factory per backend, each defined in its own file of this folder.
std::unique_ptr<Backend> make_builtin_backend(const BackendConfig& config);
std::unique_ptr<Backend> make_remote_backend(const BackendConfig& config);
std::unique_ptr<Backend> make_identity_backend(const BackendConfig& config);
std::unique_ptr<Backend> make_reference_backend(const BackendConfig& config);

namespace {

struct Entry {
  const char* name;
  std::unique_ptr<Backend> (*make)(const BackendConfig&);
};

constexpr Entry kBackends[] = {
    {"builtin", make_builtin_backend},
    {"remote", make_remote_backend},
    {"identity", make_identity_backend},
    {"reference", make_reference_backend},
};

}  // namespace

std::vector<std::string> backend_names() {
  std::vector<std::string> names;
  for (const Entry& e : kBackends) names.emplace_back(e.name);
  return names;
}

std::string backend_choices() {
  std::string s;
  for (const Entry& e : kBackends) s += (s.empty() ? "" : "|") + std::string(e.name);
  return s;
}

std::unique_ptr<Backend> make_backend(const std::string& name, const BackendConfig& config) {
  for (const Entry& e : kBackends) {
    if (name == e.name) return e.make(config);
  }
  std::string valid;
  for (const Entry& e : kBackends) valid += (valid.empty() ? "" : ", ") + std::string(e.name);
  throw InputError("unknown model backend '" + name + "'; valid names: " + valid);
}

SamplerOptions builtin_sampler_defaults() {
  SamplerOptions o;
  o.steps = 30;
  o.strength = 0.5;
  o.method = SamplingMethod::hfs;
  o.time_shift = false;
  o.swap_until = 3;  // start 15 → swaps after steps 15 … 26 (12 steps); see the header
  return o;
}

// σ = 1.5 at latent height 128 (3 px of a 256² view, 6 px at 512²): with it, built-in full on
// the three bundled assets keeps PSNR within 0.1 dB of the input's (bench/RESULTS.md, "The
// colour fix").
SamplerOptions builtin_prior_sampler_defaults() {
  SamplerOptions o = builtin_sampler_defaults();
  o.color_fix_sigma = 1.5;
  return o;
}

}  // namespace e3d
