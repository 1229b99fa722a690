// Fuzz target of the refine configuration (targets.hpp).
#include <cstdlib>
#include <string>
#include <string_view>

#include "fuzz/targets.hpp"
#include "pipeline/config.hpp"

namespace e3d::fuzz {

void run_config(std::span<const std::uint8_t> input) {
  const std::string_view all(reinterpret_cast<const char*>(input.data()), input.size());
  constexpr std::string_view kCut = "\n--8<-- set\n";
  const std::size_t cut = all.find(kCut);
  RefineConfig config = parse_config_yaml(std::string(all.substr(0, cut)));
  if (cut != std::string_view::npos) {
    std::string_view sets = all.substr(cut + kCut.size());
    while (!sets.empty()) {
      const std::size_t eol = sets.find('\n');
      apply_override(config, std::string(sets.substr(0, eol)));
      if (eol == std::string_view::npos) break;
      sets.remove_prefix(eol + 1);
    }
  }
  // Whatever was accepted must be written and read back unchanged (the run directory relies on
  // it: a resume compares the stored config.yaml with the new one).
  const std::string yaml = config_to_yaml(config);
  if (config_to_yaml(parse_config_yaml(yaml)) != yaml) std::abort();
  validate_config(config);
}

}  // namespace e3d::fuzz
