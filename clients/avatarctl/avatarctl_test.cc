// Runs the built avatarctl binaries as subprocesses (embedded server, temp --data_dir; or a
// server this test starts on loopback) and checks exit codes, stdout and the "CODE: message"
// lines on stderr.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "common/util/ids.h"
#include "gmock/gmock.h"
#include "services/avatard/server.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace avatar {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::MatchesRegex;
using ::testing::Not;
using ::testing::StartsWith;

constexpr char kClip[] = AVATAR_SOURCE_DIR "/tests/data/grid/bbaf2n.mpg";

struct RunResult {
  int exit_code = -1;
  std::string out;
  std::string err;
  std::string LastOutLine() const {
    std::vector<std::string> lines =
        absl::StrSplit(absl::StripTrailingAsciiWhitespace(out), '\n');
    return lines.empty() ? "" : lines.back();
  }
};

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string Quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

class AvatarctlTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/avatarctl_test.XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  // Runs binary (avatarctl by default) with args, after the shell assignments in env
  // (stdin from /dev/null; stdout/stderr are files, not TTYs).
  RunResult Run(const std::vector<std::string>& args, const std::string& env = "",
                const char* binary = AVATARCTL_PATH) {
    std::string cmd = absl::StrCat(env, " ", Quote(binary));
    for (const auto& a : args) absl::StrAppend(&cmd, " ", Quote(a));
    const std::string out = dir_ + "/stdout", err = dir_ + "/stderr";
    absl::StrAppend(&cmd, " </dev/null >", Quote(out), " 2>", Quote(err));
    RunResult r;
    const int raw = std::system(cmd.c_str());
    r.exit_code = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
    r.out = ReadFile(out);
    r.err = ReadFile(err);
    return r;
  }
  // With the embedded server on this test's data dir.
  RunResult RunEmbedded(std::vector<std::string> args) {
    args.insert(args.begin(), "--data_dir=" + dir_ + "/data");
    return Run(args);
  }

  std::string dir_;
};

TEST_F(AvatarctlTest, NoCommandIsAUsageError) {
  RunResult r = Run({});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("usage: avatarctl"));
  EXPECT_THAT(r.err, HasSubstr("INVALID_ARGUMENT: no command given"));
}

TEST_F(AvatarctlTest, UnknownCommandIsAUsageError) {
  RunResult r = RunEmbedded({"frobnicate", "x"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err, "INVALID_ARGUMENT: unknown command 'frobnicate'; run avatarctl --help "
                   "for the list\n");
  EXPECT_EQ(r.out, "");
}

TEST_F(AvatarctlTest, BadFlagsAndArgumentsAreUsageErrors) {
  RunResult r = RunEmbedded({"status", "--bogus", "job_0123456789abcdef"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, StartsWith("INVALID_ARGUMENT: unknown flag '--bogus' for status"));

  r = RunEmbedded({"download", "job_0123456789abcdef"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, StartsWith("INVALID_ARGUMENT: download: expected 2 argument(s), got 1"));

  r = RunEmbedded({"jobs", "--limit", "many"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, StartsWith("INVALID_ARGUMENT: --limit needs an integer, got 'many'"));

  r = Run({"render", "--pitch", "up", "-o", dir_ + "/x.png"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, StartsWith("INVALID_ARGUMENT: --pitch needs a number, got 'up'"));
  EXPECT_FALSE(fs::exists(dir_ + "/x.png"));
}

TEST_F(AvatarctlTest, HelpExitsZero) {
  RunResult r = Run({"create-avatar", "--help"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("usage: avatarctl [global flags] create-avatar FILE..."));
  r = Run({"--help"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("Exit codes:"));
}

TEST_F(AvatarctlTest, UnknownJobIsNotFoundWithExitCode1) {
  RunResult r = RunEmbedded({"status", "job_0123456789abcdef"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err, "NOT_FOUND: job 'job_0123456789abcdef' not found\n");
  EXPECT_EQ(r.out, "");
  r = RunEmbedded({"download", "job_0123456789abcdef", "avatar.glb", "-o", dir_ + "/a.glb"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, StartsWith("NOT_FOUND: "));
  EXPECT_FALSE(fs::exists(dir_ + "/a.glb"));
}

TEST_F(AvatarctlTest, MissingFileFailsBeforeAnyUpload) {
  RunResult r = RunEmbedded({"upload", dir_ + "/nope.mp4"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, StartsWith("NOT_FOUND: "));
  EXPECT_THAT(r.err, HasSubstr("nope.mp4"));
}

TEST_F(AvatarctlTest, UploadDetachStatusJsonAndCancel) {
  RunResult up = RunEmbedded({"upload", kClip});
  ASSERT_EQ(up.exit_code, 0) << up.err;
  EXPECT_TRUE(IsWellFormedId(up.LastOutLine(), "vid")) << up.out;

  RunResult created = RunEmbedded({"create-avatar", "--detach", kClip});
  ASSERT_EQ(created.exit_code, 0) << created.err;
  const std::string job_id = created.LastOutLine();
  ASSERT_TRUE(IsWellFormedId(job_id, "job")) << created.out;

  RunResult status = RunEmbedded({"status", job_id, "--json"});
  ASSERT_EQ(status.exit_code, 0) << status.err;
  nlohmann::json job = nlohmann::json::parse(status.out);
  EXPECT_EQ(job["jobId"], job_id);
  EXPECT_EQ(job["kind"], "CREATE_AVATAR");
  ASSERT_TRUE(job["stages"].is_array());
  ASSERT_FALSE(job["stages"].empty());
  EXPECT_EQ(job["stages"][0]["name"], "ingest");

  RunResult jobs = RunEmbedded({"jobs"});
  ASSERT_EQ(jobs.exit_code, 0) << jobs.err;
  EXPECT_THAT(jobs.out, HasSubstr(job_id));

  RunResult cancel = RunEmbedded({"cancel", job_id});
  ASSERT_EQ(cancel.exit_code, 0) << cancel.err;
  EXPECT_THAT(cancel.out, StartsWith(job_id));

  // The job ends cancelled (or failed at a stage this build lacks, if that came first):
  // either way watch exits 1 with the code on stderr, one progress line per change on stdout.
  RunResult watch = RunEmbedded({"watch", job_id});
  EXPECT_EQ(watch.exit_code, 1);
  EXPECT_THAT(watch.err, MatchesRegex("(CANCELLED|FAILED_PRECONDITION): job " + job_id +
                                      " (was cancelled|failed: .*)\n"));
  RunResult last{0, watch.out, ""};
  EXPECT_THAT(last.LastOutLine(), MatchesRegex("(CANCELLED|FAILED) .*")) << watch.out;
}

// Local commands: wired to their libraries when those are in the build, else UNIMPLEMENTED.
TEST_F(AvatarctlTest, RenderWritesAPngOrSaysItIsNotInThisBuild) {
  const std::string png = dir_ + "/head.png";
  RunResult r = Run({"render", "--pitch", "10", "--yaw", "-20", "--weights", "jawOpen=0.8",
                     "--size", "64", "-o", png});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(ReadFile(png).substr(0, 4), "\x89PNG");
  r = Run({"render", "--weights", "noSuchShape=1", "-o", png + "2"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, StartsWith("INVALID_ARGUMENT: "));
  EXPECT_THAT(r.err, HasSubstr("noSuchShape"));
}

TEST_F(AvatarctlTest, ExportTemplateWritesAGlbOrSaysItIsNotInThisBuild) {
  const std::string glb = dir_ + "/head.glb";
  RunResult r = Run({"export-template", "-o", glb});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(ReadFile(glb).substr(0, 4), "glTF");
}

TEST_F(AvatarctlTest, AnalyzeOfAMissingFileIsNotFound) {
  RunResult r = Run({"analyze", dir_ + "/missing.mp4", "--json"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, StartsWith("NOT_FOUND: "));
}

// avatarctl runs the remote commands itself, so they work without avatarctl-embedded; the
// command lines that need the embedded server or a local command are handed to it, and
// without it they fail with the reason before anything is started.
TEST_F(AvatarctlTest, RemoteCommandsNeedNoEmbeddedBinary) {
  ServerOptions options;
  options.mode = "all";
  options.listen = "127.0.0.1:0";
  options.data_dir = dir_ + "/server";
  absl::StatusOr<std::unique_ptr<AvatarServer>> server = StartAvatarServer(options);
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string remote = "--server=" + (*server)->address();
  const std::string none = "AVATARCTL_EMBEDDED=" + Quote(dir_ + "/no-such-binary");

  RunResult up = Run({remote, "upload", kClip}, none);
  ASSERT_EQ(up.exit_code, 0) << up.err;
  EXPECT_TRUE(IsWellFormedId(up.LastOutLine(), "vid")) << up.out;
  RunResult status = Run({remote, "status", "job_0123456789abcdef"}, none);
  EXPECT_EQ(status.exit_code, 1);
  EXPECT_EQ(status.err, "NOT_FOUND: job 'job_0123456789abcdef' not found\n");

  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"--data_dir=" + dir_ + "/data", "jobs"},
        std::vector<std::string>{"export-template", "-o", dir_ + "/head.glb"}}) {
    RunResult r = Run(args, none);
    EXPECT_EQ(r.exit_code, 2) << args.back();
    EXPECT_THAT(r.err, StartsWith("UNIMPLEMENTED: this command needs the embedded server"));
    EXPECT_THAT(r.err, HasSubstr(dir_ + "/no-such-binary"));
  }
  EXPECT_FALSE(fs::exists(dir_ + "/data"));
  EXPECT_FALSE(fs::exists(dir_ + "/head.glb"));
  // A bad command line is still reported by avatarctl itself.
  RunResult bad = Run({"--data_dir=" + dir_ + "/data", "jobs", "--limit", "many"}, none);
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_THAT(bad.err, StartsWith("INVALID_ARGUMENT: --limit needs an integer"));
  (*server)->Shutdown();
}

// The dynamic loader lists what each binary loads (LD_TRACE_LOADED_OBJECTS, as ldd does).
TEST_F(AvatarctlTest, OnlyTheEmbeddedBinaryLoadsTheBackendLibraries) {
  RunResult thin = Run({}, "LD_TRACE_LOADED_OBJECTS=1");
  RunResult full = Run({}, "LD_TRACE_LOADED_OBJECTS=1", AVATARCTL_EMBEDDED_PATH);
  ASSERT_EQ(thin.exit_code, 0) << thin.err;
  ASSERT_EQ(full.exit_code, 0) << full.err;
  EXPECT_THAT(thin.out, HasSubstr("libgrpc++"));
  for (const char* lib : {"libtorch", "libopencv", "libdlib", "libOpenImageIO"}) {
    EXPECT_THAT(thin.out, Not(HasSubstr(lib))) << lib;
  }
  EXPECT_THAT(full.out, HasSubstr("libtorch"));
  EXPECT_THAT(full.out, HasSubstr("libopencv"));
}

}  // namespace
}  // namespace avatar
