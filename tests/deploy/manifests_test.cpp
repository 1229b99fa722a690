// The cluster recipes of deploy/ (issue 19) against the tool they start: the Kubernetes manifests
// are parsed (yaml-cpp) and their command lines run with the environment Kubernetes would give
// them; the Slurm scripts run with stand-ins for srun and sbatch. So a renamed option or
// environment variable of `elevate3d batch`, or a worker flag that server.py does not have,
// fails here rather than on a cluster.
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>
#include <nlohmann/json.hpp>

#include "../apps/run_cli.hpp"
#include "../temp_dir.hpp"
#include "pipeline/batch.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const fs::path kDeploy = fs::path(E3D_SOURCE_DIR) / "deploy";
const fs::path kBox = fs::path(E3D_TEST_DATA_DIR) / "BoxTextured" / "BoxTextured.glb";

using e3d::testing_cli::read_text;
const std::string& kTiny = e3d::testing_cli::kTinyRefine;

void write_text(const fs::path& p, const std::string& text, bool executable = false) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
  if (executable) fs::permissions(p, fs::perms::owner_all, fs::perm_options::add);
}

std::string sh_quoted(const std::string& s) { return "'" + s + "'"; }

using e3d::testing_cli::CliRun;
using e3d::testing_cli::run_shell;

// Every document of a YAML file by its kind.
std::map<std::string, YAML::Node> documents(const fs::path& file) {
  std::map<std::string, YAML::Node> m;
  for (const YAML::Node& d : YAML::LoadAllFromFile(file.string())) {
    m[d["kind"].as<std::string>()] = d;
  }
  return m;
}

std::vector<std::string> strings(const YAML::Node& seq) {
  std::vector<std::string> v;
  for (const YAML::Node& n : seq) v.push_back(n.as<std::string>());
  return v;
}

std::map<std::string, std::string> env_of(const YAML::Node& container) {
  std::map<std::string, std::string> m;
  for (const YAML::Node& e : container["env"]) {
    m[e["name"].as<std::string>()] = e["value"].as<std::string>();
  }
  return m;
}

// A manifest of one object, "box"; the indices of `count` shards that do not hold it (a shard
// with no object of its own runs in well under a second, whatever backend it names).
fs::path one_object_manifest(const fs::path& dir) {
  fs::create_directories(dir);
  fs::copy_file(kBox, dir / "box.glb", fs::copy_options::overwrite_existing);
  write_text(dir / "list.txt", "box.glb\n");
  return dir / "list.txt";
}

// The command line of a manifest's container with the cluster's paths replaced by local ones.
std::string local_command(const std::vector<std::string>& command,
                          const std::map<std::string, std::string>& paths) {
  std::string cmd;
  for (std::size_t i = 0; i < command.size(); ++i) {
    std::string a = i == 0 && command[0] == "elevate3d" ? std::string(E3D_CLI) : command[i];
    if (const auto it = paths.find(a); it != paths.end()) a = it->second;
    cmd += sh_quoted(a) + " ";
  }
  return cmd;
}

TEST(DeployKubernetes, TheIndexedJobGivesBatchTheIndexAndCountItReads) {
  auto docs = documents(kDeploy / "kubernetes" / "batch-job.yaml");
  ASSERT_EQ(docs.count("Job"), 1u);
  const YAML::Node job = docs["Job"];
  EXPECT_EQ(job["spec"]["completionMode"].as<std::string>(), "Indexed");
  const int completions = job["spec"]["completions"].as<int>();
  const YAML::Node container = job["spec"]["template"]["spec"]["containers"][0];
  const std::vector<std::string> command = strings(container["command"]);
  ASSERT_GE(command.size(), 4u);
  EXPECT_EQ(command[0], "elevate3d");
  EXPECT_EQ(command[1], "batch");
  // The count is the completions: every index has its shard, and no shard is left out.
  const auto env = env_of(container);
  ASSERT_EQ(env.count(e3d::kShardCountEnv), 1u);
  EXPECT_EQ(std::stoi(env.at(e3d::kShardCountEnv)), completions);
  // The endpoint the pods call is the worker's Service.
  const auto worker = documents(kDeploy / "kubernetes" / "worker.yaml");
  const std::string service = worker.at("Service")["metadata"]["name"].as<std::string>();
  const int port = worker.at("Service")["spec"]["ports"][0]["port"].as<int>();
  const std::string endpoint = "run.endpoint=http://" + service + ":" + std::to_string(port);
  EXPECT_NE(std::find(command.begin(), command.end(), endpoint), command.end()) << endpoint;

  // Run the pod's command for an index that does not hold the one object, as Kubernetes would
  // start it: batch reads the index and the count and says so.
  const fs::path d = testing_fixture::fresh_dir("e3d_deploy", "k8s");
  const fs::path manifest = one_object_manifest(d / "in");
  int index = 0;
  while (e3d::shard_of("box", completions) == index) ++index;
  const std::map<std::string, std::string> paths = {{"/data/manifest.csv", manifest.string()},
                                                    {"/data/out", (d / "out").string()}};
  for (const std::string& a : command) {
    if (a.rfind("/data/", 0) == 0) {
      ASSERT_EQ(paths.count(a), 1u) << a << " not mapped";
    }
  }
  const CliRun r =
      run_shell("env -u SLURM_ARRAY_TASK_ID -u SLURM_ARRAY_TASK_COUNT JOB_COMPLETION_INDEX=" +
                std::to_string(index) + " " + e3d::kShardCountEnv + "=" +
                env.at(e3d::kShardCountEnv) + " " + local_command(command, paths));
  EXPECT_EQ(r.code, 0) << r.out;
  const std::string source = "JOB_COMPLETION_INDEX=" + std::to_string(index) + ", " +
                             e3d::kShardCountEnv + "=" + std::to_string(completions);
  EXPECT_NE(r.out.find(source), std::string::npos) << r.out;
  const fs::path shard_file =
      d / "out" / "shards" /
      (std::to_string(index) + "-of-" + std::to_string(completions) + ".json");
  ASSERT_TRUE(fs::exists(shard_file)) << r.out;
  EXPECT_EQ(json::parse(read_text(shard_file))["source"], source);

  // The merge Job's command merges that folder.
  const auto merge = documents(kDeploy / "kubernetes" / "merge-job.yaml");
  const std::vector<std::string> merge_command =
      strings(merge.at("Job")["spec"]["template"]["spec"]["containers"][0]["command"]);
  ASSERT_GE(merge_command.size(), 4u);
  EXPECT_EQ(merge_command[1], "batch");
  EXPECT_EQ(merge_command[2], "--merge");
  EXPECT_EQ(merge_command[3], "/data/out");
  fs::remove_all(d);
}

TEST(DeployKubernetes, TheWorkerDeploymentUsesFlagsTheWorkerHasAndTheServiceReachesIt) {
  const auto docs = documents(kDeploy / "kubernetes" / "worker.yaml");
  ASSERT_EQ(docs.count("Deployment"), 1u);
  ASSERT_EQ(docs.count("Service"), 1u);
  const YAML::Node deployment = docs.at("Deployment");
  const YAML::Node pod = deployment["spec"]["template"];
  const YAML::Node container = pod["spec"]["containers"][0];
  const std::vector<std::string> command = strings(container["command"]);
  ASSERT_GE(command.size(), 2u);
  EXPECT_EQ(fs::path(command[1]).filename(), "server.py");
  const std::string server = read_text(kDeploy / "flux-worker" / "server.py");
  std::string port_arg;
  for (std::size_t i = 0; i < command.size(); ++i) {
    if (command[i].rfind("--", 0) != 0) continue;
    EXPECT_NE(server.find("add_argument(\"" + command[i] + "\""), std::string::npos)
        << command[i] << " is not an option of server.py";
    if (command[i] == "--port" && i + 1 < command.size()) port_arg = command[i + 1];
  }
  // The probes ask paths the worker answers.
  for (const char* probe : {"readinessProbe", "livenessProbe"}) {
    const std::string path = container[probe]["httpGet"]["path"].as<std::string>();
    EXPECT_NE(server.find(path), std::string::npos) << probe << " " << path;
  }
  // Service → pods (selector ⊆ labels) → the named container port → the port server.py binds.
  const YAML::Node service = docs.at("Service");
  for (const auto& kv : service["spec"]["selector"]) {
    const std::string key = kv.first.as<std::string>();
    EXPECT_EQ(pod["metadata"]["labels"][key].as<std::string>(), kv.second.as<std::string>());
  }
  const std::string target = service["spec"]["ports"][0]["targetPort"].as<std::string>();
  bool found = false;
  for (const YAML::Node& p : container["ports"]) {
    if (p["name"].as<std::string>() != target) continue;
    found = true;
    EXPECT_EQ(p["containerPort"].as<std::string>(), port_arg);
  }
  EXPECT_TRUE(found) << "no container port named " << target;
}

TEST(DeploySlurm, ArrayTasksAreTheShardsAndTheMergeDependsOnTheArray) {
  const fs::path d = testing_fixture::fresh_dir("e3d_deploy", "slurm");
  const fs::path manifest = one_object_manifest(d / "in");
  // Stand-ins: srun runs its command here; sbatch records its arguments and prints a job id as
  // `sbatch --parsable` does; elevate3d is the binary under test.
  const fs::path bin = d / "bin";
  write_text(bin / "srun", "#!/bin/sh\nexec \"$@\"\n", true);
  write_text(bin / "sbatch",
             "#!/bin/sh\necho \"$*\" >> '" + (d / "sbatch.calls").string() + "'\nn=$(wc -l < '" +
                 (d / "sbatch.calls").string() + "')\necho \"100$n;cluster\"\n",
             true);
  fs::create_symlink(E3D_CLI, bin / "elevate3d");
  const std::string path = "PATH=" + sh_quoted(bin.string()) + ":\"$PATH\" ";
  const fs::path out = d / "out";
  const int count = 3;
  for (int i = 0; i < count; ++i) {
    // As Slurm starts task i of --array=0-2.
    const CliRun r = run_shell(
        "env -u JOB_COMPLETION_INDEX " + path + "SLURM_ARRAY_TASK_ID=" + std::to_string(i) +
        " SLURM_ARRAY_TASK_COUNT=" + std::to_string(count) + " bash " +
        sh_quoted((kDeploy / "slurm" / "batch.sbatch").string()) + " " +
        sh_quoted(manifest.string()) + " " + sh_quoted(out.string()) + kTiny);
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("SLURM_ARRAY_TASK_ID=" + std::to_string(i) +
                         ", SLURM_ARRAY_TASK_COUNT=" + std::to_string(count)),
              std::string::npos)
        << r.out;
    EXPECT_TRUE(fs::exists(out / "shards" /
                           (std::to_string(i) + "-of-" + std::to_string(count) + ".json")));
  }
  EXPECT_TRUE(fs::exists(out / "assets" / "box" / "full" / "run" / "refined.glb"));
  const CliRun merge =
      run_shell(path + "bash " + sh_quoted((kDeploy / "slurm" / "merge.sbatch").string()) + " " +
                sh_quoted(out.string()));
  EXPECT_EQ(merge.code, 0) << merge.out;
  EXPECT_NE(read_text(out / "batch.md").find("| box | full |"), std::string::npos);
  EXPECT_TRUE(fs::exists(out / "report" / "index.html"));

  // submit.sh: an array of N tasks, then the merge after all of them (afterany: the tables list
  // what failed).
  const CliRun submit =
      run_shell(path + "bash " + sh_quoted((kDeploy / "slurm" / "submit.sh").string()) + " 4 " +
                sh_quoted(manifest.string()) + " " + sh_quoted(out.string()) + " --variants full");
  EXPECT_EQ(submit.code, 0) << submit.out;
  std::ifstream calls(d / "sbatch.calls");
  std::string first, second;
  std::getline(calls, first);
  std::getline(calls, second);
  EXPECT_EQ(first.rfind("--parsable --array=0-3 ", 0), 0u) << first;
  EXPECT_NE(
      first.find("batch.sbatch " + manifest.string() + " " + out.string() + " --variants full"),
      std::string::npos)
      << first;
  EXPECT_EQ(second.rfind("--parsable --dependency=afterany:1001 ", 0), 0u) << second;
  EXPECT_NE(second.find("merge.sbatch " + out.string()), std::string::npos) << second;
  fs::remove_all(d);
}

}  // namespace
