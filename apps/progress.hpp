#pragma once
// Progress on stderr for the long commands (refine, benchmark, unwrap). On a terminal: status
// lines redrawn in place (bars with k of N, the current stage and an ETA), with permanent lines
// printed above them; elsewhere (a pipe, a log file) no redrawing: the commands print one plain
// line per step instead.

#include <chrono>
#include <string>
#include <vector>

namespace e3d::cli {

using Clock = std::chrono::steady_clock;

[[nodiscard]] double seconds_between(Clock::time_point a, Clock::time_point b);

// "42s", "3m05s", "1h02m"; "?" for a negative or non-finite duration.
[[nodiscard]] std::string format_duration(double seconds);

// "[#####---------------]": `fraction` (clamped to [0, 1]) of `width` cells filled.
[[nodiscard]] std::string progress_bar(double fraction, int width = 20);

// Whether stderr is a terminal.
[[nodiscard]] bool stderr_is_terminal();

// Status lines at the bottom of a terminal. show() replaces the lines it drew before; line()
// prints a permanent line above them. When not a terminal, show() draws nothing and line()
// prints the line.
class StatusLines {
 public:
  explicit StatusLines(bool tty) : tty_(tty) {}
  StatusLines(const StatusLines&) = delete;
  StatusLines& operator=(const StatusLines&) = delete;
  ~StatusLines() { clear(); }

  [[nodiscard]] bool tty() const { return tty_; }
  void show(const std::vector<std::string>& lines);
  void line(const std::string& text);
  // Removes the status lines (before other output, at the end).
  void clear();

 private:
  bool tty_;
  int drawn_ = 0;  // lines on screen
};

// One bar for a sequence of steps: "[###-----] TEXT  ETA 3m05s", the ETA from the time spent so
// far and the fraction done (elapsed × (1 − f) / f, shown once f > 0). Steps are the callers':
// benchmark's (asset, variant) pairs, unwrap's stages.
class ProgressBar {
 public:
  explicit ProgressBar(bool tty) : status_(tty), t0_(Clock::now()) {}

  [[nodiscard]] bool tty() const { return status_.tty(); }
  // Redraws the bar (on a terminal; nothing elsewhere).
  void update(double fraction, const std::string& text);
  // A permanent line: above the bar on a terminal, a plain line elsewhere.
  void line(const std::string& text) { status_.line(text); }
  void done() { status_.clear(); }
  [[nodiscard]] double elapsed() const { return seconds_between(t0_, Clock::now()); }

 private:
  StatusLines status_;
  Clock::time_point t0_;
};

}  // namespace e3d::cli
