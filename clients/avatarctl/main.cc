// avatarctl: command-line client of the avatar backend. Without --server it starts the
// all-in-one server in this process (data under --data_dir) and talks to it over loopback
// through the SDK; with --server=HOST:PORT it talks to a remote server. All flags are read
// here, into Options structs, before anything runs. Built twice (embedded.h): avatarctl
// hands the command lines that need the embedded server or a local command to
// avatarctl-embedded, which runs everything itself.
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "clients/avatarctl/cli_args.h"
#include "clients/avatarctl/commands.h"
#include "clients/avatarctl/embedded.h"
#include "clients/avatarctl/local_commands.h"
#include "clients/avatarctl/session.h"
#include "common/util/allocator.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

using Action = std::function<absl::Status(AvatarClient&, const Terminal&)>;

struct CommandDef {
  const char* name;
  const char* usage;
  const char* help;
  cli::FlagSpec spec;
  // Turns the parsed command line into an Options struct and the action to run on it;
  // INVALID_ARGUMENT for a bad command line (nothing is started).
  std::function<absl::StatusOr<Action>(const cli::ParsedArgs&)> parse;
};

constexpr char kGlobalUsage[] =
    "usage: avatarctl [--server=HOST:PORT] [--token=T] [--data_dir=DIR] [--tls "
    "[--tls_ca_file=PEM]] [--max_retries=N] COMMAND [ARGS...]\n";

constexpr char kGlobalHelp[] =
    "Without --server, avatarctl runs the all-in-one server inside this process, listening\n"
    "on loopback only, with its data under --data_dir (default $AVATAR_DATA_DIR, else\n"
    "~/.local/share/avatar). Jobs left running when it exits resume the next time a server\n"
    "opens the same data dir. --token (default $AVATAR_TOKEN) is sent as a bearer token.\n"
    "\n"
    "Exit codes: 0 success; 1 the operation or the job failed; 2 bad command line or a\n"
    "command not in this build. Errors are printed on stderr as CODE: message.\n";

absl::Status Expect(const cli::ParsedArgs& args, const char* name, int min, int max,
                    const char* usage) {
  return cli::ExpectPositional(args, name, min, max, usage);
}

std::vector<CommandDef> Commands() {
  std::vector<CommandDef> commands;
  commands.push_back(
      {"create-avatar",
       "create-avatar FILE... [-o avatar.glb] [--detach] [--idempotency_key K] "
       "[--extract_fps F] [--train_resolution N] [--train_steps N] [--texture_size N] "
       "[--turntable_count N] [--texture_views N] [--min_usable_frames N] "
       "[--min_yaw_coverage_deg D] [--holdout_fraction F]",
       "Uploads the videos (one person), starts a CreateAvatar job, shows its progress,\n"
       "waits and downloads the avatar.glb artifact to -o. With --detach it prints the job\n"
       "id as the last line of stdout and exits (follow it with `watch`).\n"
       "Input gates: the job fails unless >= --min_usable_frames (50) frames show a usable\n"
       "face and some frame turns |yaw| >= --min_yaw_coverage_deg (15; negative accepts a\n"
       "frontal-only video, whose head sides are then extrapolated). --holdout_fraction\n"
       "(0.1) of the frames is kept for `evaluate-avatar`.",
       {{"o", "idempotency_key", "extract_fps", "train_resolution", "train_steps",
         "texture_size", "turntable_count", "texture_views", "min_usable_frames",
         "min_yaw_coverage_deg", "holdout_fraction"},
        {"detach"}},
       [](const cli::ParsedArgs& a) -> absl::StatusOr<Action> {
         CreateAvatarOptions o;
         o.files = a.positional;
         o.output = a.Get("o", o.output);
         o.detach = a.Bool("detach");
         o.idempotency_key = a.Get("idempotency_key");
         ASSIGN_OR_RETURN(double fps, a.GetDouble("extract_fps", 0));
         ASSIGN_OR_RETURN(int64_t res, a.GetInt("train_resolution", 0));
         ASSIGN_OR_RETURN(int64_t steps, a.GetInt("train_steps", 0));
         ASSIGN_OR_RETURN(int64_t tex, a.GetInt("texture_size", 0));
         ASSIGN_OR_RETURN(int64_t turns, a.GetInt("turntable_count", 0));
         o.avatar.set_extract_fps(fps);
         o.avatar.set_train_resolution(static_cast<int32_t>(res));
         o.avatar.set_train_steps(static_cast<int32_t>(steps));
         o.avatar.set_texture_size(static_cast<int32_t>(tex));
         o.avatar.set_turntable_count(static_cast<int32_t>(turns));
         ASSIGN_OR_RETURN(int64_t views, a.GetInt("texture_views", 0));
         ASSIGN_OR_RETURN(int64_t min_frames, a.GetInt("min_usable_frames", 0));
         ASSIGN_OR_RETURN(double min_yaw, a.GetDouble("min_yaw_coverage_deg", 0));
         ASSIGN_OR_RETURN(double holdout, a.GetDouble("holdout_fraction", 0));
         o.avatar.set_texture_views(static_cast<int32_t>(views));
         o.avatar.set_min_usable_frames(static_cast<int32_t>(min_frames));
         o.avatar.set_min_yaw_coverage_deg(min_yaw);
         o.avatar.set_holdout_fraction(holdout);
         RETURN_IF_ERROR(o.Validate());
         return Action([o](AvatarClient& c, const Terminal& t) {
           return RunCreateAvatar(c, o, t);
         });
       }});
  commands.push_back(
      {"track",
       "track VIDEO [--avatar ID] [-o performance.glb] [--solver S] [--extract_fps F] "
       "[--synthetic_samples N] [--train_steps N] [--regressor_steps N] [--smooth SIGMA_FRAMES]\n"
       "       [--marker_calibration_renders N] [--inverse_rendering_landmark_weight W]\n"
       "       [--regressor_precision float|int8] [--label_model_renders N]\n"
       "       [--label_model_blend F] [--detach] [--idempotency_key K]",
       "Motion capture of one video (a file, uploaded first, or an uploaded video id) on\n"
       "an avatar (default: the template head). Waits and downloads performance.glb to -o;\n"
       "--detach prints the job id as the last line and exits. --solver: regressor\n"
       "(default: MLPs on the segmentation deepfake's latents, METHOD.md §9),\n"
       "inverse-rendering (segmentation deepfake + differentiable rendering) or landmarks\n"
       "(fit to the 68 detected landmarks; fastest). --synthetic_samples, --train_steps and\n"
       "--regressor_steps size the learned solvers; --smooth S smooths the curves with a\n"
       "zero-phase Gaussian of sigma S frames (default 0: off; 1 suits 25-30 fps).\n"
       "--marker_calibration_renders N: renders of the avatar on which the landmark\n"
       "markers are calibrated to the face detector (default 0: the server's, 150; -1: off).\n"
       "--inverse_rendering_landmark_weight W: inverse rendering's pull toward the detected\n"
       "landmarks against its image term (default 0: the server's; -1: off, image alone).\n"
       "--regressor_precision: the regressor chain's arithmetic, float or int8 (the\n"
       "segmentation decoder in int8; default: the server's).\n"
       "--label_model_renders N: renders of the avatar on which the model behind the\n"
       "regressor's pseudo-label weights is trained (default 0: the server's, 3000; -1: off,\n"
       "the landmark solver's weights).\n"
       "--label_model_blend F: how far the regressor's 52 weights move toward that model's\n"
       "answer for each frame, in (0, 1] (default 0: the server's, 0.5; -1: none, the\n"
       "MLPs' weights alone).",
       {{"avatar", "o", "solver", "extract_fps", "synthetic_samples", "train_steps",
         "regressor_steps", "smooth", "marker_calibration_renders",
         "inverse_rendering_landmark_weight", "regressor_precision", "label_model_renders",
         "label_model_blend", "idempotency_key"},
        {"detach"}},
       [](const cli::ParsedArgs& a) -> absl::StatusOr<Action> {
         RETURN_IF_ERROR(Expect(a, "track", 1, 1, "track VIDEO [flags]"));
         TrackOptions o;
         o.video = a.positional[0];
         o.avatar_id = a.Get("avatar");
         o.output = a.Get("o", o.output);
         o.detach = a.Bool("detach");
         o.idempotency_key = a.Get("idempotency_key");
         o.motion.set_solver(a.Get("solver"));
         ASSIGN_OR_RETURN(double fps, a.GetDouble("extract_fps", 0));
         ASSIGN_OR_RETURN(int64_t samples, a.GetInt("synthetic_samples", 0));
         o.motion.set_extract_fps(fps);
         o.motion.set_synthetic_samples(static_cast<int32_t>(samples));
         ASSIGN_OR_RETURN(int64_t steps, a.GetInt("train_steps", 0));
         o.motion.set_train_steps(static_cast<int32_t>(steps));
         ASSIGN_OR_RETURN(int64_t rsteps, a.GetInt("regressor_steps", 0));
         o.motion.set_regressor_steps(static_cast<int32_t>(rsteps));
         ASSIGN_OR_RETURN(double smooth, a.GetDouble("smooth", 0));
         o.motion.set_temporal_smoothing_frames(smooth);
         ASSIGN_OR_RETURN(int64_t calib, a.GetInt("marker_calibration_renders", 0));
         o.motion.set_marker_calibration_renders(static_cast<int32_t>(calib));
         ASSIGN_OR_RETURN(double irw, a.GetDouble("inverse_rendering_landmark_weight", 0));
         o.motion.set_inverse_rendering_landmark_weight(irw);
         o.motion.set_regressor_precision(a.Get("regressor_precision"));
         ASSIGN_OR_RETURN(int64_t label_renders, a.GetInt("label_model_renders", 0));
         o.motion.set_label_model_renders(static_cast<int32_t>(label_renders));
         ASSIGN_OR_RETURN(double blend, a.GetDouble("label_model_blend", 0));
         o.motion.set_label_model_blend(blend);
         RETURN_IF_ERROR(o.Validate());
         return Action([o](AvatarClient& c, const Terminal& t) { return RunTrack(c, o, t); });
       }});
  commands.push_back(
      {"upload", "upload FILE",
       "Uploads a video (resuming after a dropped connection) and prints its id as the\n"
       "last line.",
       {},
       [](const cli::ParsedArgs& a) -> absl::StatusOr<Action> {
         RETURN_IF_ERROR(Expect(a, "upload", 1, 1, "upload FILE"));
         std::string file = a.positional[0];
         return Action([file](AvatarClient& c, const Terminal& t) {
           return RunUpload(c, file, t);
         });
       }});
  commands.push_back(
      {"status", "status JOB [--json]",
       "Shows a job: state, stages, artifacts, error. --json prints the Job message in\n"
       "protobuf's JSON mapping.",
       {{}, {"json"}},
       [](const cli::ParsedArgs& a) -> absl::StatusOr<Action> {
         RETURN_IF_ERROR(Expect(a, "status", 1, 1, "status JOB [--json]"));
         std::string job = a.positional[0];
         bool json = a.Bool("json");
         return Action([job, json](AvatarClient& c, const Terminal& t) {
           return RunStatus(c, job, json, t);
         });
       }});
  commands.push_back(
      {"evaluate-avatar", "evaluate-avatar JOB [--json]",
       "Prints a finished CreateAvatar job's held-out evaluation: the avatar's pose fitted\n"
       "to each held-out frame, PSNR and SSIM inside the face mask for our texture and for\n"
       "the baseline (real pixels splatted without the deepfake).",
       {{}, {"json"}},
       [](const cli::ParsedArgs& a) -> absl::StatusOr<Action> {
         RETURN_IF_ERROR(Expect(a, "evaluate-avatar", 1, 1, "evaluate-avatar JOB [--json]"));
         std::string job = a.positional[0];
         bool json = a.Bool("json");
         return Action([job, json](AvatarClient& c, const Terminal& t) {
           return RunEvaluateAvatar(c, job, json, t);
         });
       }});
  commands.push_back(
      {"watch", "watch JOB",
       "Follows a job until it finishes: a progress bar (stage, percent, ETA) on a\n"
       "terminal, one line per change otherwise. Exits 0 only if the job succeeded.",
       {},
       [](const cli::ParsedArgs& a) -> absl::StatusOr<Action> {
         RETURN_IF_ERROR(Expect(a, "watch", 1, 1, "watch JOB"));
         std::string job = a.positional[0];
         return Action([job](AvatarClient& c, const Terminal& t) { return RunWatch(c, job, t); });
       }});
  commands.push_back(
      {"download", "download JOB ARTIFACT -o FILE",
       "Downloads a job artifact (resuming after a dropped connection, verified by\n"
       "SHA-256); FILE appears only once complete.",
       {{"o"}, {}},
       [](const cli::ParsedArgs& a) -> absl::StatusOr<Action> {
         RETURN_IF_ERROR(Expect(a, "download", 2, 2, "download JOB ARTIFACT -o FILE"));
         DownloadOptions o;
         o.job_id = a.positional[0];
         o.artifact = a.positional[1];
         o.output = a.Get("o");
         RETURN_IF_ERROR(o.Validate());
         return Action([o](AvatarClient& c, const Terminal& t) { return RunDownload(c, o, t); });
       }});
  commands.push_back(
      {"jobs", "jobs [--limit N]", "Lists your jobs, newest first (--limit 0: all; default 50).",
       {{"limit"}, {}},
       [](const cli::ParsedArgs& a) -> absl::StatusOr<Action> {
         RETURN_IF_ERROR(Expect(a, "jobs", 0, 0, "jobs [--limit N]"));
         JobsOptions o;
         ASSIGN_OR_RETURN(int64_t limit, a.GetInt("limit", o.limit));
         o.limit = static_cast<int>(limit);
         RETURN_IF_ERROR(o.Validate());
         return Action([o](AvatarClient& c, const Terminal& t) { return RunJobs(c, o, t); });
       }});
  commands.push_back(
      {"cancel", "cancel JOB", "Requests cancellation of a job and prints its state.", {},
       [](const cli::ParsedArgs& a) -> absl::StatusOr<Action> {
         RETURN_IF_ERROR(Expect(a, "cancel", 1, 1, "cancel JOB"));
         std::string job = a.positional[0];
         return Action([job](AvatarClient& c, const Terminal& t) { return RunCancel(c, job, t); });
       }});
  commands.push_back(
      {"delete-video", "delete-video ID", "Deletes an uploaded video and its frames.", {},
       [](const cli::ParsedArgs& a) -> absl::StatusOr<Action> {
         RETURN_IF_ERROR(Expect(a, "delete-video", 1, 1, "delete-video ID"));
         std::string id = a.positional[0];
         return Action([id](AvatarClient& c, const Terminal& t) {
           return RunDeleteVideo(c, id, t);
         });
       }});
  commands.push_back(
      {"delete-avatar", "delete-avatar ID", "Deletes an avatar and its stored files.", {},
       [](const cli::ParsedArgs& a) -> absl::StatusOr<Action> {
         RETURN_IF_ERROR(Expect(a, "delete-avatar", 1, 1, "delete-avatar ID"));
         std::string id = a.positional[0];
         return Action([id](AvatarClient& c, const Terminal& t) {
           return RunDeleteAvatar(c, id, t);
         });
       }});
  return commands;
}

void PrintUsage(FILE* out, const std::vector<CommandDef>& commands) {
  std::fprintf(out, "%s\nCommands (server):\n", kGlobalUsage);
  for (const auto& c : commands) std::fprintf(out, "  %s\n", c.usage);
  std::fprintf(out, "Commands (local, no server):\n%s\n%s", LocalCommandsHelp().c_str(),
               kGlobalHelp);
  std::fprintf(out, "Run `avatarctl COMMAND --help` for a command's flags.\n");
}

int Usage(const absl::Status& status) {
  cli::PrintError(status);
  return cli::kExitUsage;
}

std::string Env(const char* name) {
  const char* value = std::getenv(name);
  return value == nullptr ? "" : value;
}

int Main(const std::vector<std::string>& args) {
  const std::vector<CommandDef> commands = Commands();
  cli::FlagSpec global_spec{{"server", "token", "data_dir", "tls_ca_file", "max_retries"},
                            {"tls"}};
  auto global = cli::Parse(args, global_spec, "", /*stop_at_positional=*/true);
  if (!global.ok()) return Usage(global.status());
  if (global->positional.empty()) {
    if (global->help) {
      PrintUsage(stdout, commands);
      return cli::kExitOk;
    }
    PrintUsage(stderr, commands);
    return Usage(absl::InvalidArgumentError("no command given"));
  }
  const std::string command = global->positional[0];
  const std::vector<std::string> rest(global->positional.begin() + 1, global->positional.end());
  if (IsLocalCommand(command)) {
    return EmbeddedServerAvailable() ? RunLocalCommand(command, rest) : HandOff(args);
  }

  const CommandDef* def = nullptr;
  for (const auto& c : commands) {
    if (command == c.name) def = &c;
  }
  if (def == nullptr) {
    return Usage(absl::InvalidArgumentError(
        absl::StrCat("unknown command '", command, "'; run avatarctl --help for the list")));
  }
  auto parsed = cli::Parse(rest, def->spec, command);
  if (!parsed.ok()) return Usage(parsed.status());
  if (parsed->help || global->help) {
    std::fprintf(stdout, "usage: avatarctl [global flags] %s\n\n%s\n", def->usage, def->help);
    return cli::kExitOk;
  }
  auto action = def->parse(*parsed);
  if (!action.ok()) return Usage(action.status());

  ConnectionOptions connection;
  connection.server = global->Get("server");
  connection.token = global->Has("token") ? global->Get("token") : Env("AVATAR_TOKEN");
  connection.data_dir = global->Get("data_dir");
  if (connection.data_dir.empty()) connection.data_dir = Env("AVATAR_DATA_DIR");
  if (connection.data_dir.empty() && !Env("HOME").empty()) {
    connection.data_dir = Env("HOME") + "/.local/share/avatar";
  }
  connection.tls = global->Bool("tls");
  connection.tls_ca_file = global->Get("tls_ca_file");
  auto retries = global->GetInt("max_retries", connection.max_retries);
  if (!retries.ok()) return Usage(retries.status());
  connection.max_retries = static_cast<int>(*retries);
  if (absl::Status st = connection.Validate(); !st.ok()) return Usage(st);
  // The command line is valid and needs the embedded server: avatarctl hands it over.
  if (connection.server.empty() && !EmbeddedServerAvailable()) return HandOff(args);

  auto session = Session::Open(connection);
  if (!session.ok()) {
    cli::PrintError(session.status());
    return session.status().code() == absl::StatusCode::kUnimplemented ? cli::kExitUsage
                                                                      : cli::kExitFailure;
  }
  absl::Status status = (*action)((*session)->client(), Terminal::Detect());
  std::fflush(stdout);
  if (!status.ok()) {
    cli::PrintError(status);
    return cli::kExitFailure;
  }
  return cli::kExitOk;
}

}  // namespace
}  // namespace avatar

int main(int argc, char** argv) {
  // Uploads and downloads stream through this process (and, in avatarctl-embedded, through
  // its embedded server): the same heap settings as avatard's defaults
  // (common/util/allocator.h).
  avatar::ConfigureAllocator(avatar::AllocatorOptions()).IgnoreError();
  avatar::InitProcess();
  return avatar::Main(std::vector<std::string>(argv + 1, argv + argc));
}
