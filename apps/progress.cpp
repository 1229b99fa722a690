#include "apps/progress.hpp"

#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <fmt/format.h>

namespace e3d::cli {

double seconds_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const auto t = static_cast<long>(std::lround(s));
  if (t >= 3600) return fmt::format("{}h{:02}m", t / 3600, (t / 60) % 60);
  if (t >= 60) return fmt::format("{}m{:02}s", t / 60, t % 60);
  return fmt::format("{}s", t);
}

std::string progress_bar(double fraction, int width) {
  const int filled = static_cast<int>(std::lround(std::clamp(fraction, 0.0, 1.0) * width));
  return "[" + std::string(static_cast<std::size_t>(filled), '#') +
         std::string(static_cast<std::size_t>(width - filled), '-') + "]";
}

bool stderr_is_terminal() { return isatty(STDERR_FILENO) != 0; }

namespace {

// A status line longer than the terminal would wrap, and clear() would then erase too few rows.
std::string fit_terminal(const std::string& line) {
  winsize w{};
  if (ioctl(STDERR_FILENO, TIOCGWINSZ, &w) != 0 || w.ws_col == 0) return line;
  const std::size_t columns = w.ws_col - 1u;
  // Count UTF-8 code points (the bars and labels are ASCII, but names need not be).
  std::size_t n = 0;
  for (std::size_t i = 0; i < line.size(); ++i) {
    if ((static_cast<unsigned char>(line[i]) & 0xC0) == 0x80) continue;
    if (n++ == columns) return line.substr(0, i);
  }
  return line;
}

}  // namespace

void StatusLines::clear() {
  if (!tty_ || drawn_ == 0) return;
  // To the start of the first status line, erasing each on the way up.
  std::fputs("\r\033[K", stderr);
  for (int i = 1; i < drawn_; ++i) std::fputs("\033[1A\r\033[K", stderr);
  drawn_ = 0;
  std::fflush(stderr);
}

void StatusLines::show(const std::vector<std::string>& lines) {
  if (!tty_) return;
  clear();
  for (std::size_t i = 0; i < lines.size(); ++i) {
    std::fputs(fit_terminal(lines[i]).c_str(), stderr);
    if (i + 1 < lines.size()) std::fputc('\n', stderr);
  }
  drawn_ = static_cast<int>(lines.size());
  std::fflush(stderr);
}

void StatusLines::line(const std::string& text) {
  clear();
  std::fprintf(stderr, "%s\n", text.c_str());
  std::fflush(stderr);
}

void ProgressBar::update(double fraction, const std::string& text) {
  if (!tty()) return;
  std::string s = progress_bar(fraction) + " " + text;
  const double t = elapsed();
  if (fraction > 0.0 && fraction < 1.0 && t > 1.0) {
    s += "  ETA " + format_duration(t * (1.0 - fraction) / fraction);
  }
  status_.show({s});
}

}  // namespace e3d::cli
