#pragma once
// `elevate3d batch` (issue 19): refining a collection on many machines at once. A manifest lists
// the objects; each run of `batch` is one shard of it, as a Slurm job array task or a Kubernetes
// Indexed Job pod starts it; `batch --merge` tabulates what every shard wrote. `benchmark`
// (pipeline/benchmark.hpp) is a batch with the evaluation step on, over a folder, one shard.
//
// Output folder OUT, shared by every shard (a shared file system); each file is written under a
// temporary name and renamed into place (core/atomic_write.hpp), and a shard writes only
// OUT/assets/<id>/ of its own objects and its own OUT/shards/ file, so concurrent shards never
// write the same path:
//   OUT/assets/<id>/record.json          the object's completion record (written last): tool
//                                        version, input hash, settings hash, status (ok, failed,
//                                        incomplete), its table rows and failures
//   OUT/assets/<id>/<variant>/run/       the refine run directory (run/refined.glb: the output)
//   OUT/assets/<id>/<variant>/refine.json  seconds, views, and the fingerprints of its input
//                                        and config
//   OUT/assets/<id>/log.txt              the object's log (its child process's stdout and stderr)
//   with evaluation (benchmark, batch --evaluate):
//   OUT/assets/<id>/lq.glb, lq.json      the degraded copy and what it was made from
//   OUT/assets/<id>/LQ/metrics.json      the LQ's metrics against the object
//   OUT/assets/<id>/<variant>/metrics.json, eval/
//   OUT/shards/<i>-of-<N>.json           what shard i of N was given and where it is (objects
//                                        and their status, the whole manifest's ids)
//   OUT/batch.{json,md,csv}              batch --merge's tables (benchmark: benchmark.*)
//
// Skip what is done: an object is done when its record says ok with this tool version, the hash
// of its input files (input_fingerprint) and the hash of its settings (every variant's resolved
// config; with evaluation also the degrade and evaluation settings), and its outputs exist; a
// changed input or setting redoes it. An object that is not done resumes at step level: a
// degraded copy, refine or metrics file whose recorded fingerprints match is kept, an interrupted
// refine resumes after its last finished view (pipeline/refine.hpp: the same bytes as an
// uninterrupted run), anything else is redone.
//
// Failure isolation: with BatchOptions::child_command each object runs in a child process (the
// same binary with `--object ID`), so that a crash, an exhausted memory or the per-object time
// limit (a hard stop: SIGTERM, SIGKILL 5 s later) end that object alone; its failure is recorded
// with the stage and view it had reached, and the shard goes on.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/benchmark.hpp"

namespace e3d {

// One object of a manifest.
struct BatchObject {
  std::string id;                      // unique and folder-safe: OUT/assets/<id>/
  std::filesystem::path path;          // the model file
  std::string prompt;                  // run.prompt for this object; empty: the base config's
  std::vector<std::string> overrides;  // "key=value" (config.hpp), applied after the base's
  std::string where;  // where it was listed, for messages: "list.csv line 4", the folder
};

struct BatchManifest {
  std::filesystem::path source;
  std::vector<BatchObject> objects;  // in manifest order
};

// Reads a manifest:
//   a folder   every model file in it or one subfolder deep (find_benchmark_assets; ids are
//              its asset names);
//   NAME.csv   comma-separated with a header row naming the columns: `path` (required), `id`,
//              `prompt`, `settings` (key=value pairs separated by ';' or spaces) and any config
//              key (config_keys(): `run.resolution`, ...) as a column of its own; fields may be
//              quoted ("a, b" and "" for a quote);
//   other      one object per line: PATH [id=ID] [prompt=TEXT] [KEY=VALUE ...], fields separated
//              by spaces, a field with spaces in double quotes (prompt="a red cow").
// In files, '#' starts a comment line, blank lines are skipped and relative paths are relative
// to the manifest's folder. An id not given is the file's stem (folder-safe). Per-object settings
// are checked here (unknown key, bad value: InputError naming the line). Throws InputError for a
// manifest that does not exist, has no object, a line without a path, a missing model file, or
// an id used twice (naming both lines: give one of them id=...).
[[nodiscard]] BatchManifest read_batch_manifest(const std::filesystem::path& manifest,
                                                const std::filesystem::path& exclude = {});

// Which part of the manifest this run does: the objects with shard_of(id, count) == index.
struct BatchShard {
  int index = 0;
  int count = 1;
  std::string source;  // how it was chosen, for the log: "--shard 1/4", "SLURM_ARRAY_TASK_ID=1 …"
};

// The environment variable with the shard count of a Kubernetes Indexed Job, which exports the
// pod's index (JOB_COMPLETION_INDEX) but not the completion count: set it to spec.completions.
inline constexpr const char* kShardCountEnv = "ELEVATE3D_SHARD_COUNT";

// The shard from `flag` ("i/N", 0 ≤ i < N) when it is not empty, else from the environment
// (`env` returns a variable's value, or nullopt when unset):
//   SLURM_ARRAY_TASK_ID with SLURM_ARRAY_TASK_COUNT: index (ID − SLURM_ARRAY_TASK_MIN) /
//     SLURM_ARRAY_TASK_STEP (both optional, default 0 and 1), so --array=0-(N-1), 1-N and 0-K:S
//     all give the indices 0 … N−1;
//   JOB_COMPLETION_INDEX with ELEVATE3D_SHARD_COUNT;
//   none of them: shard 0 of 1 (every object).
// Throws InputError for a malformed value, an index outside [0, count), or an index variable
// without its count variable (naming the variable to set).
[[nodiscard]] BatchShard resolve_shard(
    const std::string& flag,
    const std::function<std::optional<std::string>(const std::string&)>& env);

// The shard of an object: FNV-1a (64 bit) of its id, modulo `count`. It depends on the id alone,
// so adding, removing or reordering other lines of a manifest moves no object between shards.
[[nodiscard]] int shard_of(const std::string& id, int count);

// 64-bit FNV-1a, as 16 hex digits, of the model file's bytes and of the files it references
// (a .gltf's buffers and images, an .obj's material libraries and their texture maps), each with
// its name relative to the model's folder: a changed texture changes it. Throws IoError when the
// model file cannot be read (a missing referenced file is left out; loading reports it).
[[nodiscard]] std::string input_fingerprint(const std::filesystem::path& model);

// What one shard run did.
struct BatchShardResult {
  BatchShard shard;
  std::vector<std::string> objects;  // this shard's ids, in manifest order
  int done = 0;                      // objects finished by this run
  int skipped = 0;                   // objects already done (their record matched)
  int failed = 0;
  int incomplete = 0;  // refine_missing false: some variant not refined
  std::vector<BenchmarkFailure> failures;
  BenchmarkWork work;
  double seconds = 0.0;
};

// Runs shard `shard` of `manifest` into `out` (created): each of its objects that is not done,
// in manifest order, in a child process when options.child_command is set; writes
// OUT/shards/<i>-of-<N>.json at the start and after every object. Throws InputError for bad
// options or variants (before any work), IoError when `out` cannot be written; an object's
// failure is recorded in its record and the result instead.
BatchShardResult run_batch_shard(const BatchManifest& manifest, const std::filesystem::path& out,
                                 const BatchOptions& options, const BatchShard& shard,
                                 const BenchmarkCallbacks& callbacks = {});

// One object in this process, whatever its shard (what a child process runs): skips it when it
// is done, else runs what is missing and writes its record. Returns true when the object is done
// (ok or skipped), false when it failed or is incomplete. Throws InputError when `id` is not in
// the manifest.
bool run_batch_object(const BatchManifest& manifest, const std::string& id,
                      const std::filesystem::path& out, const BatchOptions& options,
                      const BenchmarkCallbacks& callbacks = {});

// Aggregates every shard's records in `out` into one table: the objects of the newest shard
// files' manifest, their rows (gap closed added), mean ± std per model, the failures, and the
// objects with no record matching their shard's settings listed in not_run ("id: not finished").
// Throws InputError when `out` has no shard file (no batch ran there).
[[nodiscard]] BenchmarkResult merge_batch(const std::filesystem::path& out);

// The tables of a result: OUT/<stem>.md, .json (benchmark_markdown / benchmark_json) and .csv
// (benchmark_csv), written atomically. Throws IoError.
void write_result_tables(const BenchmarkResult& result, const std::filesystem::path& out,
                         const std::string& stem);

}  // namespace e3d
