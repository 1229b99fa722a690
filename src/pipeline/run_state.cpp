#include "pipeline/run_state.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>

#include "core/atomic_write.hpp"
#include "core/error.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

constexpr std::uint64_t kFnvOffset = 0xcbf29ce484222325ULL;
constexpr std::uint64_t kFnvPrime = 0x100000001b3ULL;

struct Fnv1a {
  std::uint64_t h = kFnvOffset;
  void bytes(const void* p, std::size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ b[i]) * kFnvPrime;
  }
  template <typename T>
  void vec(const std::vector<T>& v) {
    const std::uint64_t n = v.size();
    bytes(&n, sizeof n);
    if (!v.empty()) bytes(v.data(), v.size() * sizeof(T));
  }
  void str(const std::string& s) {
    const std::uint64_t n = s.size();
    bytes(&n, sizeof n);
    bytes(s.data(), s.size());
  }
  [[nodiscard]] std::string hex() const {
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
    return buf;
  }
};

std::string errno_text() { return std::strerror(errno); }

// ---- Raw binary encoding: a magic, then length-prefixed arrays.

constexpr char kImageMagic[8] = {'E', '3', 'D', 'I', 'M', 'G', '1', '\n'};
constexpr char kMeshMagic[8] = {'E', '3', 'D', 'M', 'S', 'H', '1', '\n'};

class Writer {
 public:
  void raw(const void* p, std::size_t n) {
    const auto* c = static_cast<const char*>(p);
    out_.insert(out_.end(), c, c + n);
  }
  template <typename T>
  void pod(const T& v) {
    raw(&v, sizeof v);
  }
  template <typename T>
  void vec(const std::vector<T>& v) {
    pod(static_cast<std::uint64_t>(v.size()));
    if (!v.empty()) raw(v.data(), v.size() * sizeof(T));
  }
  void str(const std::string& s) {
    pod(static_cast<std::uint64_t>(s.size()));
    raw(s.data(), s.size());
  }
  void image(const Image& im) {
    pod(static_cast<std::int32_t>(im.height()));
    pod(static_cast<std::int32_t>(im.width()));
    pod(static_cast<std::int32_t>(im.channels()));
    if (!im.empty()) raw(im.data().data(), im.data().size() * sizeof(float));
  }
  [[nodiscard]] const std::vector<char>& bytes() const { return out_; }

 private:
  std::vector<char> out_;
};

class Reader {
 public:
  Reader(std::string bytes, std::string what) : in_(std::move(bytes)), what_(std::move(what)) {}
  void raw(void* p, std::size_t n) {
    if (n > in_.size() - pos_) fail("truncated");
    std::memcpy(p, in_.data() + pos_, n);
    pos_ += n;
  }
  template <typename T>
  T pod() {
    T v{};
    raw(&v, sizeof v);
    return v;
  }
  template <typename T>
  std::vector<T> vec() {
    const auto n = pod<std::uint64_t>();
    if (n > (in_.size() - pos_) / sizeof(T)) fail("an array is longer than the file");
    std::vector<T> v(static_cast<std::size_t>(n));
    if (n > 0) raw(v.data(), v.size() * sizeof(T));
    return v;
  }
  std::string str() {
    const auto n = pod<std::uint64_t>();
    if (n > in_.size() - pos_) fail("a string is longer than the file");
    std::string s(static_cast<std::size_t>(n), '\0');
    raw(s.data(), s.size());
    return s;
  }
  Image image() {
    const auto h = pod<std::int32_t>();
    const auto w = pod<std::int32_t>();
    const auto c = pod<std::int32_t>();
    if (h == 0 && w == 0 && c == 0) return {};
    if (h < 1 || w < 1 || c < 1 || c > 4 ||
        static_cast<std::size_t>(h) * static_cast<std::size_t>(w) > Image::kMaxPixels) {
      fail("bad image size");
    }
    Image im(h, w, c);
    raw(im.data().data(), im.data().size() * sizeof(float));
    return im;
  }
  void magic(const char (&m)[8]) {
    char got[8];
    raw(got, sizeof got);
    if (std::memcmp(got, m, sizeof got) != 0) fail("not a file of this format");
  }
  void end() const {
    if (pos_ != in_.size()) fail("trailing bytes");
  }
  [[noreturn]] void fail(const std::string& why) const {
    throw InputError("run directory file '" + what_ + "': " + why +
                     " (the file is damaged; start a new run directory)");
  }

 private:
  std::string in_;
  std::string what_;
  std::size_t pos_ = 0;
};

}  // namespace

namespace {

// The mesh's lossless record, also what its fingerprint hashes (one list of its buffers).
std::vector<char> raw_mesh_bytes(const Mesh& mesh) {
  Writer w;
  w.raw(kMeshMagic, sizeof kMeshMagic);
  w.vec(mesh.positions);
  w.vec(mesh.faces);
  w.vec(mesh.uvs);
  w.vec(mesh.uv_faces);
  w.vec(mesh.normals);
  w.vec(mesh.normal_faces);
  w.vec(mesh.colors);
  w.vec(mesh.face_materials);
  w.pod(static_cast<std::uint64_t>(mesh.materials.size()));
  for (const Material& m : mesh.materials) {
    w.str(m.name);
    w.raw(m.base_color_factor.data(), 4 * sizeof(float));
    w.str(m.texture_name);
    w.pod(static_cast<std::int32_t>(m.wrap_u));
    w.pod(static_cast<std::int32_t>(m.wrap_v));
    w.image(m.base_color_texture ? *m.base_color_texture : Image());
  }
  return w.bytes();
}

}  // namespace

std::string mesh_fingerprint(const Mesh& mesh) {
  const std::vector<char> bytes = raw_mesh_bytes(mesh);
  Fnv1a h;
  h.bytes(bytes.data(), bytes.size());
  return h.hex();
}

namespace {

// How to reach the model server is not part of what a run computes: a run may resume against a
// server that has moved, with other timeouts or another token. Nor is the thread count, which
// gives the same bytes whatever its value.
bool is_connection_key(const std::string& key) {
  return key == "run.endpoint" || key == "remote.connect_timeout" || key == "remote.timeout" ||
         key == "remote.retries" || key == "remote.token_env" || key == "run.threads";
}

}  // namespace

std::string config_fingerprint(const RefineConfig& config) {
  Fnv1a h;
  for (const ConfigKey& k : config_keys()) {
    if (is_connection_key(k.key)) continue;
    h.str(k.key);
    h.str(config_value(config, k.key));
  }
  return h.hex();
}

std::vector<std::string> differing_config_keys(const RefineConfig& a, const RefineConfig& b) {
  std::vector<std::string> keys;
  for (const ConfigKey& k : config_keys()) {
    if (is_connection_key(k.key)) continue;
    if (config_value(a, k.key) != config_value(b, k.key)) keys.push_back(k.key);
  }
  return keys;
}

void check_writable_directory(const fs::path& dir, const std::string& what) {
  const fs::path probe = dir / (kWriteProbePrefix + std::to_string(::getpid()));
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    throw IoError("cannot write in " + what + " '" + dir.string() + "': " + errno_text());
  }
  const char byte = 'x';
  const bool ok = ::write(fd, &byte, 1) == 1;
  const int err = errno;
  ::close(fd);
  ::unlink(probe.c_str());
  if (!ok) {
    throw IoError("cannot write in " + what + " '" + dir.string() + "': " + std::strerror(err));
  }
}

void write_file_atomically(const fs::path& path, std::span<const char> bytes) {
  write_atomically(path, [&](const fs::path& tmp) {
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) throw IoError("cannot write '" + path.string() + "': " + errno_text());
    std::size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        const std::string why = n < 0 ? errno_text() : "no progress";
        ::close(fd);
        throw IoError("cannot write '" + path.string() + "': " + why);
      }
      done += static_cast<std::size_t>(n);
    }
    // The checkpoint must not name files that a crash could still lose.
    if (::fsync(fd) != 0 || ::close(fd) != 0) {
      throw IoError("cannot write '" + path.string() + "': " + errno_text());
    }
  });
}

void with_write_reason(const std::function<void()>& write) {
  errno = 0;
  try {
    write();
  } catch (const IoError& e) {
    const int err = errno;
    const bool write_error =
        err == EFBIG || err == ENOSPC || err == EDQUOT || err == EIO || err == EROFS;
    const std::string reason = std::strerror(err);
    const std::string what = e.what();
    if (write_error && what.find(reason) == std::string::npos) throw IoError(what + ": " + reason);
    throw;
  }
}

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open '" + path.string() + "': " + errno_text());
  std::ostringstream s;
  s << in.rdbuf();
  if (in.bad()) throw IoError("cannot read '" + path.string() + "': " + errno_text());
  return s.str();
}

void write_raw_image(const fs::path& path, const Image& image) {
  Writer w;
  w.raw(kImageMagic, sizeof kImageMagic);
  w.image(image);
  write_file_atomically(path, w.bytes());
}

Image read_raw_image(const fs::path& path) {
  Reader r(read_file(path), path.string());
  r.magic(kImageMagic);
  Image im = r.image();
  r.end();
  return im;
}

void write_raw_mesh(const fs::path& path, const Mesh& mesh) {
  write_file_atomically(path, raw_mesh_bytes(mesh));
}

Mesh read_raw_mesh(const fs::path& path) {
  Reader r(read_file(path), path.string());
  r.magic(kMeshMagic);
  Mesh m;
  m.positions = r.vec<Eigen::Vector3f>();
  m.faces = r.vec<Eigen::Vector3i>();
  m.uvs = r.vec<Eigen::Vector2f>();
  m.uv_faces = r.vec<Eigen::Vector3i>();
  m.normals = r.vec<Eigen::Vector3f>();
  m.normal_faces = r.vec<Eigen::Vector3i>();
  m.colors = r.vec<Eigen::Vector3f>();
  m.face_materials = r.vec<int>();
  const auto materials = r.pod<std::uint64_t>();
  if (materials > 1'000'000) r.fail("too many materials");
  for (std::uint64_t i = 0; i < materials; ++i) {
    Material mt;
    mt.name = r.str();
    r.raw(mt.base_color_factor.data(), 4 * sizeof(float));
    mt.texture_name = r.str();
    const auto wu = r.pod<std::int32_t>();
    const auto wv = r.pod<std::int32_t>();
    if (wu < 0 || wu > 2 || wv < 0 || wv > 2) r.fail("bad wrap mode");
    mt.wrap_u = static_cast<WrapMode>(wu);
    mt.wrap_v = static_cast<WrapMode>(wv);
    Image t = r.image();
    if (!t.empty()) mt.base_color_texture = std::make_shared<const Image>(std::move(t));
    m.materials.push_back(std::move(mt));
  }
  r.end();
  // Indices are checked by the consumers' own sanitizing; a damaged file fails their checks.
  return m;
}

}  // namespace e3d
