// avatarctl's server commands, each taking an Options struct filled by main() from the
// command line and an AvatarClient connected to the embedded or remote server.
#ifndef AVATAR_CLIENTS_AVATARCTL_COMMANDS_H_
#define AVATAR_CLIENTS_AVATARCTL_COMMANDS_H_

#include <cstdio>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "avatar/v1/avatar_service.pb.h"
#include "clients/cpp/avatar_client.h"

namespace avatar {

// Where command output goes and whether each stream is a terminal (for progress bars).
struct Terminal {
  FILE* out = stdout;
  FILE* err = stderr;
  bool out_tty = false;
  bool err_tty = false;
  // Stdout and stderr are terminals as reported by isatty().
  static Terminal Detect();
};

struct CreateAvatarOptions {
  std::vector<std::string> files;     // Videos to upload (at least one).
  std::string output = "avatar.glb";  // Where the GLB is written.
  bool detach = false;                // Print the job id and exit without waiting.
  std::string idempotency_key;        // Optional, see CreateAvatarRequest.
  v1::AvatarOptions avatar;           // 0 fields: server defaults.
  absl::Status Validate() const;
};

struct TrackOptions {
  std::string video;                       // A file to upload, or an existing video id.
  std::string avatar_id;                   // Empty: the template head.
  std::string output = "performance.glb";  // Where the animated GLB is written.
  bool detach = false;
  std::string idempotency_key;
  v1::MotionOptions motion;
  absl::Status Validate() const;
};

struct DownloadOptions {
  std::string job_id;
  std::string artifact;  // Artifact.name, e.g. "avatar.glb".
  std::string output;    // Required.
  absl::Status Validate() const;
};

struct JobsOptions {
  int limit = 50;  // Newest first; 0 lists all.
  absl::Status Validate() const;
};

// Artifact names the job commands download.
inline constexpr char kAvatarArtifact[] = "avatar.glb";
inline constexpr char kPerformanceArtifact[] = "performance.glb";
inline constexpr char kEvaluationArtifact[] = "export/evaluation.json";

absl::Status RunCreateAvatar(AvatarClient& client, const CreateAvatarOptions& options,
                             const Terminal& term);
absl::Status RunTrack(AvatarClient& client, const TrackOptions& options, const Terminal& term);
absl::Status RunUpload(AvatarClient& client, const std::string& file, const Terminal& term);
absl::Status RunStatus(AvatarClient& client, const std::string& job_id, bool json,
                       const Terminal& term);
absl::Status RunWatch(AvatarClient& client, const std::string& job_id, const Terminal& term);
absl::Status RunDownload(AvatarClient& client, const DownloadOptions& options,
                         const Terminal& term);
absl::Status RunJobs(AvatarClient& client, const JobsOptions& options, const Terminal& term);
// Prints a finished CreateAvatar job's held-out evaluation (export/evaluation.json): PSNR and
// SSIM of the avatar vs the no-deepfake baseline. --json prints the file itself.
absl::Status RunEvaluateAvatar(AvatarClient& client, const std::string& job_id, bool json,
                               const Terminal& term);
absl::Status RunCancel(AvatarClient& client, const std::string& job_id, const Terminal& term);
absl::Status RunDeleteVideo(AvatarClient& client, const std::string& id, const Terminal& term);
absl::Status RunDeleteAvatar(AvatarClient& client, const std::string& id, const Terminal& term);

// The status a finished job reports: OK for SUCCEEDED; for FAILED its error_code (parsed
// back from the code name) and message; CANCELLED for a cancelled job.
absl::Status JobOutcome(const v1::Job& job);

}  // namespace avatar

#endif  // AVATAR_CLIENTS_AVATARCTL_COMMANDS_H_
