// avatarctl server commands: thin sequences of SDK calls plus their terminal output.
#include "clients/avatarctl/commands.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/time/time.h"
#include "clients/avatarctl/progress.h"
#include "common/util/ids.h"
#include "common/util/status_macros.h"
#include "google/protobuf/util/json_util.h"
#include "nlohmann/json.hpp"

namespace avatar {

namespace {

std::string FormatTime(const google::protobuf::Timestamp& t) {
  if (t.seconds() == 0 && t.nanos() == 0) return "-";
  return absl::FormatTime("%Y-%m-%d %H:%M:%S", absl::FromUnixSeconds(t.seconds()),
                          absl::UTCTimeZone());
}

absl::StatusCode CodeFromName(const std::string& name) {
  for (int c = 0; c <= static_cast<int>(absl::StatusCode::kUnauthenticated); ++c) {
    auto code = static_cast<absl::StatusCode>(c);
    if (absl::StatusCodeToString(code) == name) return code;
  }
  return absl::StatusCode::kUnknown;
}

// Uploads one file with a progress display on stderr; returns the Video.
absl::StatusOr<v1::Video> UploadWithProgress(AvatarClient& client, const std::string& file,
                                             const Terminal& term) {
  ProgressDisplay display(term.err, term.err_tty);
  const std::string label = absl::StrCat("upload ", std::filesystem::path(file).filename().string());
  auto video = client.Upload(file, [&](int64_t done, int64_t total) {
    display.Transfer(label, done, total);
  });
  display.Done();
  return video;
}

absl::Status DownloadWithProgress(AvatarClient& client, const std::string& job_id,
                                  const std::string& artifact, const std::string& output,
                                  const Terminal& term) {
  ProgressDisplay display(term.err, term.err_tty);
  const std::string label = absl::StrCat("download ", artifact);
  absl::Status status = client.Download(job_id, artifact, output,
                                        [&](int64_t done, int64_t total) {
                                          display.Transfer(label, done, total);
                                        });
  display.Done();
  return status;
}

// Waits for the job with progress on stderr, then downloads `artifact` to `output`.
absl::Status WaitAndDownload(AvatarClient& client, const v1::Job& started,
                             const std::string& artifact, const std::string& output,
                             const Terminal& term) {
  v1::Job job;
  {
    ProgressDisplay display(term.err, term.err_tty);
    ASSIGN_OR_RETURN(job, client.Wait(started.job_id(),
                                      [&](const v1::Job& j) { display.Job(j); }));
  }
  RETURN_IF_ERROR(JobOutcome(job));
  bool found = false;
  std::vector<std::string> names;
  for (const auto& a : job.artifacts()) {
    names.push_back(a.name());
    found = found || a.name() == artifact;
  }
  if (!found) {
    return absl::NotFoundError(absl::StrCat(
        "job ", job.job_id(), " succeeded but has no artifact '", artifact, "' (it has: ",
        names.empty() ? "none" : absl::StrJoin(names, ", "), ")"));
  }
  RETURN_IF_ERROR(DownloadWithProgress(client, job.job_id(), artifact, output, term));
  if (!job.avatar_id().empty()) std::fprintf(term.out, "avatar %s\n", job.avatar_id().c_str());
  std::fprintf(term.out, "%s\n", output.c_str());
  return absl::OkStatus();
}

absl::Status CheckOutputDir(const std::string& output) {
  const auto parent = std::filesystem::path(output).parent_path();
  std::error_code ec;
  if (!parent.empty() && !std::filesystem::is_directory(parent, ec)) {
    return absl::InvalidArgumentError(
        absl::StrCat("output directory '", parent.string(), "' does not exist"));
  }
  return absl::OkStatus();
}

}  // namespace

Terminal Terminal::Detect() {
  Terminal term;
  term.out_tty = isatty(STDOUT_FILENO) == 1;
  term.err_tty = isatty(STDERR_FILENO) == 1;
  return term;
}

absl::Status CreateAvatarOptions::Validate() const {
  if (files.empty()) return absl::InvalidArgumentError("create-avatar: give at least one FILE");
  if (!detach && output.empty()) return absl::InvalidArgumentError("create-avatar: empty -o");
  return detach ? absl::OkStatus() : CheckOutputDir(output);
}

absl::Status TrackOptions::Validate() const {
  if (video.empty()) return absl::InvalidArgumentError("track: give a VIDEO file or id");
  if (!detach && output.empty()) return absl::InvalidArgumentError("track: empty -o");
  return detach ? absl::OkStatus() : CheckOutputDir(output);
}

absl::Status DownloadOptions::Validate() const {
  if (job_id.empty() || artifact.empty()) {
    return absl::InvalidArgumentError("download: give JOB and ARTIFACT");
  }
  if (output.empty()) return absl::InvalidArgumentError("download: -o FILE is required");
  return CheckOutputDir(output);
}

absl::Status JobsOptions::Validate() const {
  if (limit < 0) return absl::InvalidArgumentError("jobs: --limit must be >= 0");
  return absl::OkStatus();
}

absl::Status JobOutcome(const v1::Job& job) {
  switch (job.state()) {
    case v1::SUCCEEDED:
      return absl::OkStatus();
    case v1::CANCELLED:
      return absl::CancelledError(absl::StrCat("job ", job.job_id(), " was cancelled"));
    case v1::FAILED:
      return absl::Status(CodeFromName(job.error_code()),
                          absl::StrCat("job ", job.job_id(), " failed: ", job.error_message()));
    default:
      return absl::FailedPreconditionError(absl::StrCat(
          "job ", job.job_id(), " is still ", v1::JobState_Name(job.state())));
  }
}

absl::Status RunUpload(AvatarClient& client, const std::string& file, const Terminal& term) {
  ASSIGN_OR_RETURN(v1::Video video, UploadWithProgress(client, file, term));
  std::fprintf(term.out, "%s: %s, %dx%d, %.2f fps, %.2f s, sha256 %s\n", file.c_str(),
               FormatBytes(video.size_bytes()).c_str(), video.width(), video.height(),
               video.fps(), video.duration_s(), video.sha256().c_str());
  std::fprintf(term.out, "%s\n", video.video_id().c_str());
  return absl::OkStatus();
}

absl::Status RunCreateAvatar(AvatarClient& client, const CreateAvatarOptions& options,
                             const Terminal& term) {
  RETURN_IF_ERROR(options.Validate());
  std::vector<std::string> video_ids;
  for (const auto& file : options.files) {
    ASSIGN_OR_RETURN(v1::Video video, UploadWithProgress(client, file, term));
    std::fprintf(term.out, "uploaded %s as %s\n", file.c_str(), video.video_id().c_str());
    video_ids.push_back(video.video_id());
  }
  ASSIGN_OR_RETURN(v1::Job job,
                   client.CreateAvatar(video_ids, options.avatar, options.idempotency_key));
  if (options.detach) {
    std::fprintf(term.out, "%s\n", job.job_id().c_str());
    return absl::OkStatus();
  }
  std::fprintf(term.out, "job %s\n", job.job_id().c_str());
  std::fflush(term.out);
  return WaitAndDownload(client, job, kAvatarArtifact, options.output, term);
}

absl::Status RunTrack(AvatarClient& client, const TrackOptions& options, const Terminal& term) {
  RETURN_IF_ERROR(options.Validate());
  std::string video_id = options.video;
  std::error_code ec;
  if (std::filesystem::exists(options.video, ec)) {
    ASSIGN_OR_RETURN(v1::Video video, UploadWithProgress(client, options.video, term));
    std::fprintf(term.out, "uploaded %s as %s\n", options.video.c_str(),
                 video.video_id().c_str());
    video_id = video.video_id();
  } else if (!IsWellFormedId(options.video, "vid")) {
    return absl::InvalidArgumentError(absl::StrCat(
        "track: '", options.video, "' is neither a file nor a video id (vid_...)"));
  }
  ASSIGN_OR_RETURN(v1::Job job, client.TrackMotion(video_id, options.avatar_id, options.motion,
                                                   options.idempotency_key));
  if (options.detach) {
    std::fprintf(term.out, "%s\n", job.job_id().c_str());
    return absl::OkStatus();
  }
  std::fprintf(term.out, "job %s\n", job.job_id().c_str());
  std::fflush(term.out);
  return WaitAndDownload(client, job, kPerformanceArtifact, options.output, term);
}

absl::Status RunStatus(AvatarClient& client, const std::string& job_id, bool json,
                       const Terminal& term) {
  ASSIGN_OR_RETURN(v1::Job job, client.GetJob(job_id));
  if (json) {
    google::protobuf::util::JsonPrintOptions print;
    print.add_whitespace = true;
    // Print zero-valued fields too, so empty stages/artifacts lists and 0 progress show.
    print.always_print_primitive_fields = true;
    std::string text;
    auto st = google::protobuf::util::MessageToJsonString(job, &text, print);
    if (!st.ok()) return absl::InternalError(absl::StrCat("JSON: ", st.ToString()));
    std::fprintf(term.out, "%s\n", text.c_str());
    return absl::OkStatus();
  }
  std::fprintf(term.out, "%s  %s  %s\n", job.job_id().c_str(), v1::JobKind_Name(job.kind()).c_str(),
               JobProgressText(job).c_str());
  std::fprintf(term.out, "  videos: %s\n", absl::StrJoin(job.video_ids(), ", ").c_str());
  if (!job.avatar_id().empty()) std::fprintf(term.out, "  avatar: %s\n", job.avatar_id().c_str());
  std::fprintf(term.out, "  created %s  updated %s\n", FormatTime(job.create_time()).c_str(),
               FormatTime(job.update_time()).c_str());
  for (const auto& s : job.stages()) {
    std::fprintf(term.out, "  stage %-12s %-16s %3d%%  attempts %d  %s\n", s.name().c_str(),
                 v1::StageState_Name(s.state()).c_str(),
                 static_cast<int>(s.fraction_done() * 100), s.attempts(), s.message().c_str());
  }
  for (const auto& a : job.artifacts()) {
    std::fprintf(term.out, "  artifact %s  %s  %s  sha256 %s\n", a.name().c_str(),
                 a.media_type().c_str(), FormatBytes(a.size_bytes()).c_str(),
                 a.sha256().c_str());
  }
  if (job.state() == v1::FAILED) {
    std::fprintf(term.out, "  error: %s: %s\n", job.error_code().c_str(),
                 job.error_message().c_str());
  }
  return absl::OkStatus();
}

absl::Status RunWatch(AvatarClient& client, const std::string& job_id, const Terminal& term) {
  v1::Job job;
  {
    ProgressDisplay display(term.out, term.out_tty);
    ASSIGN_OR_RETURN(job, client.Wait(job_id, [&](const v1::Job& j) { display.Job(j); }));
  }
  return JobOutcome(job);
}

absl::Status RunDownload(AvatarClient& client, const DownloadOptions& options,
                         const Terminal& term) {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(DownloadWithProgress(client, options.job_id, options.artifact, options.output,
                                       term));
  std::fprintf(term.out, "%s\n", options.output.c_str());
  return absl::OkStatus();
}

absl::Status RunEvaluateAvatar(AvatarClient& client, const std::string& job_id, bool json,
                               const Terminal& term) {
  ASSIGN_OR_RETURN(v1::Job job, client.GetJob(job_id));
  if (job.kind() != v1::CREATE_AVATAR) {
    return absl::InvalidArgumentError(absl::StrCat(job_id, " is not a CreateAvatar job"));
  }
  if (job.state() != v1::SUCCEEDED) {
    return absl::FailedPreconditionError(absl::StrCat(
        job_id, " is ", v1::JobState_Name(job.state()), "; evaluate a job that succeeded"));
  }
  const std::filesystem::path tmp =
      std::filesystem::temp_directory_path() / absl::StrCat("avatarctl_eval_", getpid(), ".json");
  absl::Status st = client.Download(job_id, kEvaluationArtifact, tmp.string());
  std::stringstream text;
  if (st.ok()) text << std::ifstream(tmp).rdbuf();
  std::error_code ec;
  std::filesystem::remove(tmp, ec);
  RETURN_IF_ERROR(st);
  if (json) {
    std::fprintf(term.out, "%s\n", text.str().c_str());
    return absl::OkStatus();
  }
  nlohmann::json ev = nlohmann::json::parse(text.str(), nullptr, false);
  if (ev.is_discarded()) return absl::DataLossError("evaluation.json is not JSON");
  if (ev.contains("skipped")) {
    std::fprintf(term.out, "no evaluation: %s\n", ev["skipped"].get<std::string>().c_str());
    return absl::OkStatus();
  }
  std::fprintf(term.out, "%s\n", ev.value("metric", "").c_str());
  std::fprintf(term.out, "held-out frames: %d\n", ev.value("held_out_frames", 0));
  std::fprintf(term.out, "%-10s %10s %8s\n", "", "PSNR (dB)", "SSIM");
  std::fprintf(term.out, "%-10s %10.2f %8.4f\n", "ours", ev.value("mean_psnr_ours_db", 0.0),
               ev.value("mean_ssim_ours", 0.0));
  std::fprintf(term.out, "%-10s %10.2f %8.4f\n", "baseline", ev.value("mean_psnr_baseline_db", 0.0),
               ev.value("mean_ssim_baseline", 0.0));
  if (ev.contains("in_sample_reference") && ev["in_sample_reference"].is_object()) {
    const nlohmann::json& ref = ev["in_sample_reference"];
    std::fprintf(term.out, "%-10s %10.2f %8.4f  (the scored frames' own pixels, splatted the same way)\n",
                 "reference", ref.value("mean_psnr_db", 0.0), ref.value("mean_ssim", 0.0));
  }
  std::fprintf(term.out, "gain: %+.2f dB PSNR (goal: +1.5 dB)\n", ev.value("psnr_gain_db", 0.0));
  return absl::OkStatus();
}

absl::Status RunJobs(AvatarClient& client, const JobsOptions& options, const Terminal& term) {
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(std::vector<v1::Job> jobs, client.ListAllJobs(options.limit));
  std::fprintf(term.out, "%-20s  %-13s  %-9s  %-12s  %8s  %-19s\n", "JOB", "KIND", "STATE",
               "STAGE", "PROGRESS", "CREATED (UTC)");
  for (const auto& job : jobs) {
    std::fprintf(term.out, "%-20s  %-13s  %-9s  %-12s  %7d%%  %-19s\n", job.job_id().c_str(),
                 v1::JobKind_Name(job.kind()).c_str(), v1::JobState_Name(job.state()).c_str(),
                 job.current_stage().empty() ? "-" : job.current_stage().c_str(),
                 static_cast<int>(job.fraction_done() * 100),
                 FormatTime(job.create_time()).c_str());
  }
  return absl::OkStatus();
}

absl::Status RunCancel(AvatarClient& client, const std::string& job_id, const Terminal& term) {
  ASSIGN_OR_RETURN(v1::Job job, client.CancelJob(job_id));
  std::fprintf(term.out, "%s %s\n", job.job_id().c_str(), v1::JobState_Name(job.state()).c_str());
  return absl::OkStatus();
}

absl::Status RunDeleteVideo(AvatarClient& client, const std::string& id, const Terminal& term) {
  ASSIGN_OR_RETURN(int64_t n, client.DeleteVideo(id));
  std::fprintf(term.out, "deleted %s (%lld objects)\n", id.c_str(), static_cast<long long>(n));
  return absl::OkStatus();
}

absl::Status RunDeleteAvatar(AvatarClient& client, const std::string& id, const Terminal& term) {
  ASSIGN_OR_RETURN(int64_t n, client.DeleteAvatar(id));
  std::fprintf(term.out, "deleted %s (%lld objects)\n", id.c_str(), static_cast<long long>(n));
  return absl::OkStatus();
}

}  // namespace avatar
