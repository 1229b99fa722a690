#include "core/atomic_write.hpp"

#include <unistd.h>
#include <atomic>
#include <string>
#include <system_error>

#include "core/error.hpp"

namespace e3d {

namespace fs = std::filesystem;

namespace {

fs::path temporary_sibling(const fs::path& target) {
  static std::atomic<unsigned> counter{0};
  const std::string stem = target.stem().string();
  const std::string tag = ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
  return target.parent_path() / ("." + stem + tag + target.extension().string());
}

}  // namespace

void write_atomically(const fs::path& target,
                      const std::function<void(const fs::path& tmp)>& write) {
  const fs::path dir = target.parent_path().empty() ? fs::path(".") : target.parent_path();
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    throw IoError("cannot write '" + target.string() + "': directory '" + dir.string() +
                  "' does not exist");
  }
  const fs::path tmp = temporary_sibling(target);
  try {
    write(tmp);
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
  fs::rename(tmp, target, ec);
  if (ec) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw IoError("cannot rename '" + tmp.string() + "' to '" + target.string() +
                  "': " + ec.message());
  }
}

void write_directory_atomically(const fs::path& target,
                                const std::function<void(const fs::path& tmp)>& write) {
  const fs::path absolute = fs::absolute(target);
  const fs::path dir = absolute.parent_path();
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    throw IoError("cannot write '" + target.string() + "': directory '" + dir.string() +
                  "' does not exist");
  }
  if (fs::exists(absolute, ec) && !fs::is_directory(absolute, ec)) {
    throw IoError("cannot write directory '" + target.string() + "': a file of that name exists");
  }
  const fs::path tmp = temporary_sibling(absolute);
  if (!fs::create_directory(tmp, ec)) {
    throw IoError("cannot create '" + tmp.string() + "': " + ec.message());
  }
  try {
    write(tmp);
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
  fs::path aside;
  if (fs::exists(absolute, ec)) {
    aside = temporary_sibling(absolute);
    fs::rename(absolute, aside, ec);
    if (ec) {
      std::error_code ignored;
      fs::remove_all(tmp, ignored);
      throw IoError("cannot replace '" + target.string() + "': " + ec.message());
    }
  }
  fs::rename(tmp, absolute, ec);
  if (ec) {
    std::error_code ignored;
    if (!aside.empty()) fs::rename(aside, absolute, ignored);
    fs::remove_all(tmp, ignored);
    throw IoError("cannot rename '" + tmp.string() + "' to '" + target.string() +
                  "': " + ec.message());
  }
  if (!aside.empty()) fs::remove_all(aside, ec);
}

bool same_file(const fs::path& a, const fs::path& b) {
  std::error_code ec;
  if (fs::exists(a, ec) && fs::exists(b, ec)) return fs::equivalent(a, b, ec);
  return fs::weakly_canonical(a, ec) == fs::weakly_canonical(b, ec);
}

}  // namespace e3d
