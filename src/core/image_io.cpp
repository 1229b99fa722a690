#include "core/image_io.hpp"

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/atomic_write.hpp"
#include "core/error.hpp"
#include "core/image_header.hpp"

namespace e3d {

namespace fs = std::filesystem;

namespace {

// OpenCV reads both settings once, on first use of imgcodecs: EXR support is off unless asked
// for, and the pixel limit defaults to 2^30. Ours is lower (Image::kMaxPixels) so that a hostile
// header is refused before OpenCV allocates for it.
void configure_opencv_codecs() {
  static std::once_flag once;
  std::call_once(once, [] {
    ::setenv("OPENCV_IO_ENABLE_OPENEXR", "1", 0);
    ::setenv("OPENCV_IO_MAX_IMAGE_PIXELS", std::to_string(Image::kMaxPixels).c_str(), 0);
  });
}

Image mat_to_rgb_image(const cv::Mat& decoded) {
  cv::Mat rgb;
  switch (decoded.channels()) {
    case 1:
      rgb = decoded;
      break;
    case 2:
      cv::cvtColor(decoded, rgb, cv::COLOR_GRAY2RGB);
      break;  // grey+alpha decodes rarely
    case 3:
      cv::cvtColor(decoded, rgb, cv::COLOR_BGR2RGB);
      break;
    case 4:
      cv::cvtColor(decoded, rgb, cv::COLOR_BGRA2RGBA);
      break;
    default:
      throw InputError("image with " + std::to_string(decoded.channels()) + " channels");
  }
  return from_mat(rgb);
}

std::string lower_extension(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

// Converts to the cv::Mat OpenCV's encoders expect: BGR(A) order, 8U/16U/32F.
cv::Mat encodable_mat(const Image& image, int cv_depth) {
  cv::Mat m = to_mat(image);
  if (image.channels() == 3) cv::cvtColor(m, m, cv::COLOR_RGB2BGR);
  if (image.channels() == 4) cv::cvtColor(m, m, cv::COLOR_RGBA2BGRA);
  if (cv_depth == CV_32F) return m;
  const double scale = cv_depth == CV_16U ? 65535.0 : 255.0;
  cv::Mat clamped;
  cv::min(cv::max(m, 0.0), 1.0, clamped);
  cv::Mat out;
  clamped.convertTo(out, cv_depth, scale);  // convertTo rounds to nearest
  return out;
}

// Writes `bytes` to `tmp`; the IoError names `target` and the system's reason.
void write_bytes(const fs::path& tmp, const std::vector<std::uint8_t>& bytes,
                 const fs::path& target) {
  const auto fail = [&] {
    return IoError("cannot write image '" + target.string() + "': " + std::strerror(errno));
  };
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw fail();
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      if (n == 0) errno = EIO;
      const IoError e = fail();
      ::close(fd);
      throw e;
    }
    done += static_cast<std::size_t>(n);
  }
  if (::close(fd) != 0) throw fail();
}

// OpenEXR writes through its own stream and imwrite reports only that it failed (errno is gone by
// then, and OpenCV has removed the partial file): the likely cause, from the file size limit
// against what the file could need (`raw_bytes`, its uncompressed pixels) and the free space, or
// nothing.
std::string write_failure_cause(const fs::path& tmp, std::uintmax_t raw_bytes) {
  std::error_code ec;
  std::uintmax_t written = fs::file_size(tmp, ec);
  if (ec) written = raw_bytes;
  rlimit limit{};
  if (::getrlimit(RLIMIT_FSIZE, &limit) == 0 && limit.rlim_cur != RLIM_INFINITY &&
      written + 65536 >= limit.rlim_cur) {
    return ": " + std::string(std::strerror(EFBIG)) + " (the file size limit, ulimit -f, is " +
           std::to_string(limit.rlim_cur) + " bytes)";
  }
  struct statvfs fs_info {};
  const fs::path dir = tmp.parent_path().empty() ? fs::path(".") : tmp.parent_path();
  if (::statvfs(dir.c_str(), &fs_info) == 0 &&
      static_cast<std::uintmax_t>(fs_info.f_bavail) * fs_info.f_frsize < (1u << 20)) {
    return ": " + std::string(std::strerror(ENOSPC)) + " (" +
           std::to_string(static_cast<std::uintmax_t>(fs_info.f_bavail) * fs_info.f_frsize) +
           " bytes free)";
  }
  return "";
}

}  // namespace

Image read_image(const fs::path& path) {
  configure_opencv_codecs();
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    throw IoError("cannot read image '" + path.string() + "': no such file");
  }
  cv::Mat decoded;
  try {
    decoded = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw InputError("cannot decode image '" + path.string() + "': " + e.what());
  }
  if (decoded.empty()) {
    throw InputError("'" + path.string() +
                     "' is not an image OpenCV can decode (PNG, JPEG, EXR, ...), or it is corrupt");
  }
  return mat_to_rgb_image(decoded);
}

Image decode_image(std::span<const std::uint8_t> bytes, const std::string& what) {
  configure_opencv_codecs();
  if (bytes.empty()) throw InputError(what + ": image data is empty");
  // OpenCV checks its own limit too, but only for the decoders that report a size first.
  if (const auto h = read_image_header(bytes)) {
    const std::string declared = "the " + h->format + " header declares " +
                                 std::to_string(h->width) + "x" + std::to_string(h->height) +
                                 " pixels";
    if (static_cast<std::size_t>(h->width) * static_cast<std::size_t>(h->height) >
        Image::kMaxPixels) {
      throw InputError(what + ": " + declared + ", more than the " +
                       std::to_string(Image::kMaxPixels) +
                       " an image may have; the file is corrupt or hostile");
    }
    if (declares_more_than_it_holds(*h, bytes.size())) {
      throw InputError(what + ": " + declared + ", more than " + std::to_string(bytes.size()) +
                       " bytes of " + h->format +
                       " can hold; the file is truncated or its header lies");
    }
  }
  cv::Mat decoded;
  try {
    const cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8U,
                         const_cast<std::uint8_t*>(bytes.data()));
    decoded = cv::imdecode(buffer, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw InputError(what + ": cannot decode image: " + e.what());
  }
  if (decoded.empty()) throw InputError(what + ": data is not a decodable image, or it is corrupt");
  return mat_to_rgb_image(decoded);
}

void write_image(const fs::path& path, const Image& image, BitDepth depth) {
  configure_opencv_codecs();
  if (image.empty()) throw InputError("cannot write an empty image to '" + path.string() + "'");
  const std::string ext = lower_extension(path);
  int cv_depth = CV_8U;
  if (ext == ".exr") {
    cv_depth = CV_32F;
  } else if (ext == ".png") {
    cv_depth = depth == BitDepth::k16 ? CV_16U : CV_8U;
  } else if (ext == ".jpg" || ext == ".jpeg") {
    if (image.channels() == 4) {
      throw InputError("cannot write '" + path.string() + "': JPEG has no alpha channel");
    }
  } else {
    throw InputError("cannot write '" + path.string() + "': unknown image extension '" + ext +
                     "' (use .png, .jpg or .exr)");
  }
  const cv::Mat m = encodable_mat(image, cv_depth);
  if (ext != ".exr") {
    // Encoded in memory and written here, so that a full disk's error (errno) reaches the
    // message; imwrite reports only that libpng or libjpeg failed.
    std::vector<std::uint8_t> bytes;
    bool ok = false;
    try {
      ok = cv::imencode(ext, m, bytes);
    } catch (const cv::Exception& e) {
      throw IoError("cannot encode image '" + path.string() + "': " + e.what());
    }
    if (!ok) throw IoError("cannot encode image '" + path.string() + "'");
    write_atomically(path, [&](const fs::path& tmp) { write_bytes(tmp, bytes, path); });
    return;
  }
  write_atomically(path, [&](const fs::path& tmp) {
    bool ok = false;
    try {
      ok = cv::imwrite(tmp.string(), m);
    } catch (const cv::Exception& e) {
      throw IoError("cannot write image '" + path.string() + "': " + e.what());
    }
    if (!ok) {
      const std::uintmax_t raw = m.total() * m.elemSize();
      throw IoError("cannot write image '" + path.string() + "'" + write_failure_cause(tmp, raw));
    }
  });
}

std::vector<std::uint8_t> encode_png(const Image& image, BitDepth depth) {
  configure_opencv_codecs();
  if (image.empty()) throw InputError("cannot encode an empty image as PNG");
  const cv::Mat m = encodable_mat(image, depth == BitDepth::k16 ? CV_16U : CV_8U);
  std::vector<std::uint8_t> bytes;
  // zlib level 6 (OpenCV's default is 1): embedded textures are written once and shipped, so
  // size matters more than the extra encoding time (about 3x smaller on photographic textures).
  const std::vector<int> params{cv::IMWRITE_PNG_COMPRESSION, 6};
  if (!cv::imencode(".png", m, bytes, params)) throw IoError("PNG encoding failed");
  return bytes;
}

}  // namespace e3d
