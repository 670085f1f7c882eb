#include "clients/avatarctl/progress.h"

#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace avatar {

namespace {

constexpr int kBarWidth = 24;
// Redraw a TTY bar at most this often; the final 100% is always drawn.
constexpr auto kMinRedraw = std::chrono::milliseconds(100);
// Without a TTY, a transfer prints a line every this many percent.
constexpr int kTransferLineStepPercent = 10;

std::string Bar(double fraction) {
  fraction = std::clamp(fraction, 0.0, 1.0);
  const int filled = static_cast<int>(std::lround(fraction * kBarWidth));
  return absl::StrCat("[", std::string(filled, '#'), std::string(kBarWidth - filled, '.'), "]");
}

}  // namespace

std::string FormatDuration(double seconds) {
  if (!(seconds >= 0)) return "?";
  const int64_t s = static_cast<int64_t>(std::lround(seconds));
  if (s >= 3600) return absl::StrFormat("%dh%02dm", s / 3600, (s % 3600) / 60);
  if (s >= 60) return absl::StrFormat("%dm%02ds", s / 60, s % 60);
  return absl::StrFormat("%ds", s);
}

std::string FormatBytes(int64_t bytes) {
  if (bytes < 1024) return absl::StrCat(bytes, " B");
  if (bytes < (int64_t{1} << 20)) return absl::StrFormat("%.1f KiB", bytes / 1024.0);
  if (bytes < (int64_t{1} << 30)) return absl::StrFormat("%.1f MiB", bytes / 1048576.0);
  return absl::StrFormat("%.2f GiB", bytes / 1073741824.0);
}

std::string JobProgressText(const v1::Job& job) {
  const std::string stage = job.current_stage().empty() ? "-" : job.current_stage();
  std::string text = absl::StrFormat("%s %s %3d%%", v1::JobState_Name(job.state()), stage,
                                     static_cast<int>(std::floor(job.fraction_done() * 100)));
  if (job.state() == v1::RUNNING || job.state() == v1::PENDING) {
    absl::StrAppend(&text, " ETA ", FormatDuration(job.eta_seconds()));
  }
  if (!job.message().empty()) absl::StrAppend(&text, "  ", job.message());
  return text;
}

ProgressDisplay::ProgressDisplay(FILE* out, bool tty, bool quiet)
    : out_(out), tty_(tty), quiet_(quiet) {}

ProgressDisplay::~ProgressDisplay() { Done(); }

void ProgressDisplay::Draw(const std::string& line, double fraction) {
  // A wrapped line could not be redrawn with "\r": keep it within the terminal width.
  int columns = 80;
  winsize ws{};
  if (ioctl(fileno(out_), TIOCGWINSZ, &ws) == 0 && ws.ws_col > 0) columns = ws.ws_col;
  std::string text = absl::StrCat(Bar(fraction), " ", line);
  if (static_cast<int>(text.size()) >= columns) text.resize(std::max(columns - 1, 0));
  // "\r\033[K" returns to column 0 and clears the old, possibly longer, line.
  std::fprintf(out_, "\r\033[K%s", text.c_str());
  std::fflush(out_);
  line_open_ = true;
}

void ProgressDisplay::Transfer(const std::string& label, int64_t done, int64_t total) {
  if (quiet_) return;
  const double fraction = total > 0 ? static_cast<double>(done) / total : 0.0;
  const bool complete = total >= 0 && done >= total;
  if (tty_) {
    const auto now = std::chrono::steady_clock::now();
    if (!complete && now - last_draw_ < kMinRedraw) return;
    last_draw_ = now;
    Draw(absl::StrFormat("%3d%% %s  %s / %s", static_cast<int>(fraction * 100), label,
                         FormatBytes(done), total >= 0 ? FormatBytes(total) : "?"),
         fraction);
    return;
  }
  const int step = static_cast<int>(fraction * 100) / kTransferLineStepPercent;
  const std::string key = absl::StrCat(label, "/", step);
  if (key == last_key_) return;
  last_key_ = key;
  std::fprintf(out_, "%s: %s / %s (%d%%)\n", label.c_str(), FormatBytes(done).c_str(),
               total >= 0 ? FormatBytes(total).c_str() : "?", static_cast<int>(fraction * 100));
  std::fflush(out_);
}

void ProgressDisplay::Job(const v1::Job& job) {
  if (quiet_) return;
  const std::string text = JobProgressText(job);
  if (tty_) {
    Draw(text, job.fraction_done());
    return;
  }
  // One line per change of what a reader sees, ETA aside (it changes on every update).
  const std::string key =
      absl::StrCat(job.state(), "/", job.current_stage(), "/",
                   static_cast<int>(std::floor(job.fraction_done() * 100)), "/", job.message());
  if (key == last_key_) return;
  last_key_ = key;
  std::fprintf(out_, "%s\n", text.c_str());
  std::fflush(out_);
}

void ProgressDisplay::Done() {
  if (line_open_) {
    std::fprintf(out_, "\n");
    std::fflush(out_);
    line_open_ = false;
  }
  last_key_.clear();
}

}  // namespace avatar
