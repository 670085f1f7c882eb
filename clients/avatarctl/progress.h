// Terminal progress for avatarctl: a redrawn one-line bar (stage, percent, ETA) on a TTY, or
// one plain line per meaningful change when the output is a pipe or file.
#ifndef AVATAR_CLIENTS_AVATARCTL_PROGRESS_H_
#define AVATAR_CLIENTS_AVATARCTL_PROGRESS_H_

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>

#include "avatar/v1/avatar_service.pb.h"

namespace avatar {

// "1h02m", "3m07s", "42s"; "?" for negative (unknown).
std::string FormatDuration(double seconds);
// "12.3 MiB".
std::string FormatBytes(int64_t bytes);
// The text of one job progress line (without the bar): "train 45% ETA 3m07s  message".
std::string JobProgressText(const v1::Job& job);

class ProgressDisplay {
 public:
  // tty: redraw in place; otherwise print lines. quiet: print nothing.
  ProgressDisplay(FILE* out, bool tty, bool quiet = false);
  ~ProgressDisplay();

  // Byte transfer ("upload clip.mp4"). total may be < 0 when unknown.
  void Transfer(const std::string& label, int64_t done, int64_t total);
  // A job update from WatchJob.
  void Job(const v1::Job& job);
  // Ends the current bar line (TTY) so later output starts on a fresh line.
  void Done();

 private:
  void Draw(const std::string& line, double fraction);

  FILE* out_;
  bool tty_;
  bool quiet_;
  bool line_open_ = false;
  std::string last_key_;  // What the last non-TTY line said (to skip repeats).
  std::chrono::steady_clock::time_point last_draw_{};
};

}  // namespace avatar

#endif  // AVATAR_CLIENTS_AVATARCTL_PROGRESS_H_
