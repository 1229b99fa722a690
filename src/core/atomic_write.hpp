#pragma once
// Writing outputs safely: every file the tool produces is first written under a temporary name in
// the same directory and renamed into place once complete, so an interrupted or failed write never
// leaves a half-written output, and a reader never sees one.

#include <filesystem>
#include <functional>

namespace e3d {

// Calls `write(tmp)` with a temporary path beside `target` (same directory, same extension so
// that format-by-extension writers still work), then renames tmp → target. If `write` throws,
// the temporary file is removed and the exception propagates. Throws IoError if the directory
// does not exist or the rename fails.
void write_atomically(const std::filesystem::path& target,
                      const std::function<void(const std::filesystem::path& tmp)>& write);

// True when `a` and `b` name the same existing file (after resolving links), or the same path
// lexically when either does not exist yet. Used to refuse writing an output over an input.
bool same_file(const std::filesystem::path& a, const std::filesystem::path& b);

}  // namespace e3d

namespace e3d {

// Directory outputs: calls `write(tmp_dir)` with a fresh temporary directory beside `target`,
// then replaces `target` by it (an existing target is moved aside first and removed only after
// the new one is in place). If `write` throws, the temporary directory is removed and `target`
// is left as it was.
void write_directory_atomically(const std::filesystem::path& target,
                                const std::function<void(const std::filesystem::path& tmp)>& write);

}  // namespace e3d
