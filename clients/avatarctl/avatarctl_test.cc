// Runs the built avatarctl binary as a subprocess (embedded server, temp --data_dir) and
// checks exit codes, stdout and the "CODE: message" lines on stderr.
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
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace avatar {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::MatchesRegex;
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

  // Runs avatarctl with args (stdin from /dev/null; stdout/stderr are files, not TTYs).
  RunResult Run(const std::vector<std::string>& args) {
    std::string cmd = Quote(AVATARCTL_PATH);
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

}  // namespace
}  // namespace avatar
