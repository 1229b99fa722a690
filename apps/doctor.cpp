// `elevate3d doctor --endpoint URL`: checks a model server before a long job is pointed at it
// (backends/doctor.hpp): the served models against the tensor contract, one call of each kind on
// a rendered sphere with its latency, and the normals' frame. Exit 0 unless a check fails.

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "apps/commands.hpp"
#include "backends/doctor.hpp"
#include "core/error.hpp"
#include "pipeline/config.hpp"

namespace e3d::cli {

namespace {

struct DoctorArgs {
  std::string endpoint;
  std::string config;
  std::vector<std::string> sets;
  int resolution = 128;
};

void run_doctor_command(const DoctorArgs& a) {
  RefineConfig config;
  if (!a.config.empty()) load_config(config, a.config);
  for (const std::string& s : a.sets) apply_override(config, s);
  if (!a.endpoint.empty()) config.run.endpoint = a.endpoint;
  if (config.run.endpoint.empty()) {
    throw InputError("doctor needs --endpoint http://HOST:PORT (or run.endpoint in --config)");
  }
  DoctorOptions o;
  o.remote = remote_options(config);
  o.resolution = a.resolution;
  const DoctorReport report = run_doctor(o);
  std::printf("elevate3d doctor: %s\n", config.run.endpoint.c_str());
  int failed = 0, warned = 0;
  for (const DoctorCheck& c : report.checks) {
    const char* mark = !c.passed ? "FAIL" : (c.warning ? "warn" : "ok");
    std::printf("  %-4s %-55s %8.1f ms\n       %s\n", mark, c.name.c_str(), 1000.0 * c.seconds,
                c.detail.c_str());
    failed += c.passed ? 0 : 1;
    warned += c.warning ? 1 : 0;
  }
  std::printf("%s: %zu checks, %d failed, %d warning(s)\n", report.passed ? "pass" : "FAIL",
              report.checks.size(), failed, warned);
  std::fflush(stdout);
  if (!report.passed) {
    throw BackendError("doctor: " + std::to_string(failed) + " check(s) failed against " +
                       config.run.endpoint + " (see above)");
  }
}

}  // namespace

Command add_doctor(CLI::App& app) {
  auto args = std::make_shared<DoctorArgs>();
  app.add_option("--endpoint", args->endpoint,
                 "Model server to check, e.g. http://GPU-HOST:8000 (run.endpoint)");
  app.add_option("--config", args->config,
                 "YAML config whose remote.* keys name the models, timeouts and token");
  app.add_option("--set", args->sets, "Override one config key, e.g. --set remote.normals=")
      ->take_all();
  app.add_option("--resolution", args->resolution, "Size of the test sphere's image (×16)")
      ->capture_default_str();
  return [args] { run_doctor_command(*args); };
}

}  // namespace e3d::cli
