#include "fuzz/fuzz_files.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <string>
#include <string_view>
#include <system_error>

namespace e3d::fuzz {

namespace fs = std::filesystem;

namespace {

// Removed with everything in it when the process exits normally.
struct Scratch {
  fs::path dir;
  Scratch() {
    std::error_code ec;
    const fs::path base =
        fs::is_directory("/dev/shm", ec) ? fs::path("/dev/shm") : fs::temp_directory_path();
    dir = base / ("e3d_fuzz_" + std::to_string(::getpid()));
    fs::remove_all(dir, ec);
    fs::create_directories(dir);
  }
  ~Scratch() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

bool valid_name(std::string_view name) {
  if (name.empty() || name.size() > 32 || name[0] == '.') return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '-' || c == '.';
  });
}

void write(const fs::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

}  // namespace

fs::path write_parts(std::span<const std::uint8_t> input, const char* model_name) {
  static Scratch scratch;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(scratch.dir, ec)) fs::remove_all(e.path(), ec);
  const std::string_view all(reinterpret_cast<const char*>(input.data()), input.size());
  constexpr std::string_view kCut = "\n--8<-- ";
  std::string_view name = model_name;
  std::size_t start = 0;
  while (true) {
    const std::size_t cut = all.find(kCut, start);
    const std::string_view part =
        all.substr(start, cut == std::string_view::npos ? all.npos : cut - start);
    if (valid_name(name) && !fs::exists(scratch.dir / std::string(name), ec)) {
      write(scratch.dir / std::string(name), part);
    }
    if (cut == std::string_view::npos) break;
    const std::size_t name_start = cut + kCut.size();
    const std::size_t eol = all.find('\n', name_start);
    if (eol == std::string_view::npos) break;
    name = all.substr(name_start, eol - name_start);
    start = eol + 1;
  }
  return scratch.dir / model_name;
}

}  // namespace e3d::fuzz
