// End-to-end platform tests through the SDK against a real in-process server: upload,
// job DAG through the implemented stages, artifacts, cancel, restart, idempotency,
// paging, health checking and reflection.
#include <gtest/gtest.h>

#include <chrono>
#include <set>
#include <thread>

#include <grpcpp/generic/generic_stub.h>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "common/gltf/gltf_load.h"
#include "common/gltf/gltf_validator.h"
#include "common/util/ids.h"
#include "grpc_wire_test.pb.h"
#include "tests/integration/test_server.h"

namespace avatar::testing {
namespace {

constexpr double kMaxCancelSeconds = 2.0;

int StageIndex(const v1::Job& job, const std::string& name) {
  for (int i = 0; i < job.stages_size(); ++i) {
    if (job.stages(i).name() == name) return i;
  }
  return -1;
}

bool HasArtifact(const v1::Job& job, const std::string& name) {
  for (const auto& a : job.artifacts()) {
    if (a.name() == name) return true;
  }
  return false;
}

TEST(PlatformTest, UploadCreateWatchDownload) {
  TestServer server;
  auto client = server.NewClient();
  const std::string clip = TestDataPath("grid/bbaf2n.mpg");
  auto video = client->Upload(clip);
  ASSERT_TRUE(video.ok()) << video.status();
  EXPECT_EQ(video->sha256(), Sha256OfFile(clip));
  EXPECT_EQ(video->width(), 360);
  EXPECT_EQ(video->height(), 288);
  EXPECT_NEAR(video->duration_s(), 3.0, 0.1);

  auto job = client->CreateAvatar({video->video_id()}, FastAvatarOptions());
  ASSERT_TRUE(job.ok()) << job.status();
  ASSERT_EQ(job->stages_size(), 8);
  const char* kStages[] = {"ingest", "analyze", "geometry", "turntable",
                           "curate", "train",   "texture",  "export"};
  for (int i = 0; i < 8; ++i) EXPECT_EQ(job->stages(i).name(), kStages[i]);
  std::vector<v1::Job> updates;
  auto final_job = client->Wait(job->job_id(), [&](const v1::Job& j) { updates.push_back(j); });
  ASSERT_TRUE(final_job.ok()) << final_job.status();
  ASSERT_FALSE(updates.empty());
  bool saw_ingest_running = false;
  for (const auto& u : updates) {
    saw_ingest_running |= u.current_stage() == "ingest" && u.state() == v1::RUNNING;
  }
  EXPECT_TRUE(saw_ingest_running);
  ASSERT_EQ(final_job->state(), v1::SUCCEEDED) << final_job->DebugString();
  EXPECT_EQ(final_job->stages(StageIndex(*final_job, "ingest")).attempts(), 1);
  EXPECT_TRUE(IsWellFormedId(final_job->avatar_id(), "avt")) << final_job->avatar_id();
  for (const char* name : {"avatar.glb", "texture/texture.png", "texture/baseline_texture.png",
                           "texture/renders_vs_matches.png", "export/turntable.png",
                           "export/evaluation.json", "geometry/report.json"}) {
    EXPECT_TRUE(HasArtifact(*final_job, name)) << name;
  }

  // The ingest manifest is an artifact; download it and check it end to end.
  const std::string name = absl::StrCat("ingest/", video->video_id(), "/manifest.json");
  const v1::Artifact* artifact = nullptr;
  for (const auto& a : final_job->artifacts()) {
    if (a.name() == name) artifact = &a;
  }
  ASSERT_NE(artifact, nullptr) << final_job->DebugString();
  TempDir out;
  const std::string path = out.path() + "/manifest.json";
  ASSERT_TRUE(client->Download(job->job_id(), name, path).ok());
  EXPECT_EQ(Sha256OfFile(path), artifact->sha256());
  auto manifest = nlohmann::json::parse(ReadFileOrDie(path));
  ASSERT_TRUE(manifest.contains("frames"));
  EXPECT_NEAR(static_cast<int>(manifest["frames"].size()), 75, 1);  // 3 s, every frame (25 fps)

  // The avatar: a GLB the Khronos validator accepts, textured, with the 52 ARKit targets.
  const std::string glb = out.path() + "/avatar.glb";
  ASSERT_TRUE(client->Download(job->job_id(), "avatar.glb", glb).ok());
  auto parsed = gltf::LoadAvatarGlb(glb);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(parsed->target_names.size(), 52u);
  EXPECT_TRUE(parsed->has_texture);
  auto vr = gltf::RunGltfValidator(glb);
  ASSERT_TRUE(vr.ok()) << vr.status();
  EXPECT_EQ((*vr)["issues"]["numErrors"], 0) << vr->dump(1);

  // The held-out evaluation compares our texture with the no-deepfake baseline.
  const std::string ev_path = out.path() + "/evaluation.json";
  ASSERT_TRUE(client->Download(job->job_id(), "export/evaluation.json", ev_path).ok());
  auto ev = nlohmann::json::parse(ReadFileOrDie(ev_path));
  EXPECT_GE(ev["held_out_frames"].get<int>(), 5);
  EXPECT_GT(ev["mean_psnr_baseline_db"].get<double>(), 15.0);  // the fitted head lands on the face
  EXPECT_GT(ev["mean_psnr_ours_db"].get<double>(), 10.0);
  // With it, the in-sample reference: the scored frames' own pixels, splatted the same way.
  ASSERT_TRUE(ev.contains("in_sample_reference")) << ev.dump(1);
  EXPECT_GT(ev["in_sample_reference"]["mean_psnr_db"].get<double>(), 15.0);

  // Motion capture on this avatar calibrates the landmark markers on renders of its mesh and
  // texture first (services/motion/head_calibration.h), and that lowers the detector's
  // disagreement with the markers on those renders.
  v1::MotionOptions mo;
  mo.set_solver("landmarks");
  mo.set_marker_calibration_renders(40);
  auto track = client->TrackMotion(video->video_id(), final_job->avatar_id(), mo);
  ASSERT_TRUE(track.ok()) << track.status();
  auto tracked = client->Wait(track->job_id());
  ASSERT_TRUE(tracked.ok()) << tracked.status();
  ASSERT_EQ(tracked->state(), v1::SUCCEEDED) << tracked->DebugString();
  ASSERT_TRUE(client->Download(track->job_id(), "solve/report.json", out.path() + "/r.json").ok());
  auto report = nlohmann::json::parse(ReadFileOrDie(out.path() + "/r.json"));
  const auto& calib = report["marker_calibration"];
  ASSERT_TRUE(calib["applied"].get<bool>()) << calib.dump();
  EXPECT_EQ(calib["renders"], 40);
  EXPECT_GE(calib["renders_with_face"].get<int>(), 10);
  EXPECT_LT(calib["rms_iod_after"].get<double>(), calib["rms_iod_before"].get<double>());
  EXPECT_EQ(report["frames_with_face"], 75);
  // The solve explains the detector better with the markers it was fitted with.
  ASSERT_TRUE(report.contains("landmark_rms_iod_calibrated")) << report.dump();
  EXPECT_LT(report["landmark_rms_iod_calibrated"].get<double>(),
            report["landmark_rms_iod"].get<double>());

  // The regressor on the same avatar labels its synthetic landmarks with the calibration (the
  // detector's definition, as its real labels) and places the head against the same markers.
  v1::MotionOptions ro;  // solver "" = the regressor, sized to run in seconds
  ro.set_extract_fps(5);
  ro.set_synthetic_samples(60);
  ro.set_train_steps(4);
  ro.set_regressor_steps(40);
  ro.set_marker_calibration_renders(40);
  ro.set_label_model_renders(100);
  ro.set_label_model_blend(0.25);  // the server default is 0.5
  auto rtrack = client->TrackMotion(video->video_id(), final_job->avatar_id(), ro);
  ASSERT_TRUE(rtrack.ok()) << rtrack.status();
  auto rdone = client->Wait(rtrack->job_id());
  ASSERT_TRUE(rdone.ok()) << rdone.status();
  ASSERT_EQ(rdone->state(), v1::SUCCEEDED) << rdone->DebugString();
  ASSERT_TRUE(
      client->Download(rtrack->job_id(), "regress/report.json", out.path() + "/rr.json").ok());
  auto rreport = nlohmann::json::parse(ReadFileOrDie(out.path() + "/rr.json"));
  ASSERT_TRUE(rreport["marker_calibration"]["applied"].get<bool>()) << rreport.dump();
  // The same table the refine stage's gap solves used, not a second calibration.
  EXPECT_EQ(rreport["marker_calibration"].value("from", ""), "refine") << rreport.dump();
  ASSERT_TRUE(
      client->Download(rtrack->job_id(), "solve/report.json", out.path() + "/rs.json").ok());
  auto rsolve = nlohmann::json::parse(ReadFileOrDie(out.path() + "/rs.json"));
  EXPECT_TRUE(rsolve["marker_calibration"]["applied"].get<bool>()) << rsolve.dump();
  // With the calibration's error per landmark, P, J and W read the detector's landmarks too,
  // trained with that error as noise on their landmark inputs, and the solve passes them.
  EXPECT_EQ(rreport["landmark_inputs"], true) << rreport.dump();
  EXPECT_GT(rreport["landmark_input_noise"].get<double>(), 0) << rreport.dump();
  EXPECT_EQ(rsolve["regressor_reads_landmarks"], true) << rsolve.dump();
  // Stage 3's pseudo-label weights come from the landmark model trained on renders of it.
  EXPECT_EQ(rreport["pseudo_labels"], "landmark model") << rreport.dump();
  EXPECT_EQ(rreport["label_model"]["renders"], 100) << rreport.dump();
  EXPECT_GT(rreport["label_model"]["detected"].get<int>(), 0) << rreport.dump();
  // P, J and W read that model's weights too: it is stored with the regressor, and the
  // solve stage reads it.
  EXPECT_EQ(rreport["reads_label_model"], true) << rreport.dump();
  EXPECT_EQ(rsolve["regressor_reads_label_model"], true) << rsolve.dump();
  // Training recomputed those columns from each batch's noised landmarks, and the solve moved
  // the weights the job's fraction of the way toward the model's.
  EXPECT_EQ(rreport["label_model_reads_noised_landmarks"], true) << rreport.dump();
  EXPECT_EQ(rsolve["label_model_blend"], 0.25) << rsolve.dump();
  EXPECT_GT(rsolve["frames_with_face"].get<int>(), 0);
}

TEST(PlatformTest, AnalyzeAndCurateProduceDatasets) {
  TestServer server;
  auto client = server.NewClient();
  auto video = client->Upload(TestDataPath("grid/bbaf2n.mpg"));
  ASSERT_TRUE(video.ok()) << video.status();
  v1::AvatarOptions options = FastAvatarOptions();
  auto job = client->CreateAvatar({video->video_id()}, options);
  ASSERT_TRUE(job.ok());
  auto done = client->Wait(job->job_id());
  ASSERT_TRUE(done.ok());
  ASSERT_EQ(done->stages(StageIndex(*done, "curate")).state(), v1::STAGE_SUCCEEDED)
      << done->DebugString();
  TempDir out;
  ASSERT_TRUE(client->Download(job->job_id(), "analyze/analysis.json", out.path() + "/a.json").ok());
  auto analysis = nlohmann::json::parse(ReadFileOrDie(out.path() + "/a.json"));
  EXPECT_EQ(analysis["frames"].size(), 75u);
  for (const auto& f : analysis["frames"]) EXPECT_EQ(f["dropped"], "") << f["frame"];
  ASSERT_TRUE(client->Download(job->job_id(), "analyze/frames.json", out.path() + "/f.json").ok());
  auto frames = nlohmann::json::parse(ReadFileOrDie(out.path() + "/f.json"));
  int held_out = 0;
  std::set<std::string> held_ids;
  for (const auto& f : frames["frames"]) {
    if (f["held_out"].get<bool>()) held_ids.insert(f["id"].get<std::string>());
  }
  held_out = static_cast<int>(held_ids.size());
  EXPECT_EQ(held_out, 7);  // every 10th of 75 usable frames (5, 15, ..., 65)

  ASSERT_TRUE(client->Download(job->job_id(), "curate/curated.json", out.path() + "/c.json").ok());
  auto curated = nlohmann::json::parse(ReadFileOrDie(out.path() + "/c.json"));
  // 40 render queries over ±80° yaw against 67 frontal training frames: a unique subset,
  // well below the 200 target, and it says so. Held-out frames never appear.
  EXPECT_GE(curated["items"].size(), 10u);
  EXPECT_LE(curated["items"].size(), 67u);
  EXPECT_TRUE(curated["below_target"].get<bool>());
  std::set<std::string> ids;
  for (const auto& item : curated["items"]) {
    const std::string id = item["id"].get<std::string>();
    EXPECT_TRUE(ids.insert(id).second) << "duplicate " << id;
    EXPECT_EQ(held_ids.count(id), 0u) << id << " is held out";
    EXPECT_EQ(item["landmarks"].size(), 68u);
    EXPECT_LT(std::abs(item["yaw_deg"].get<double>()), 20.0);
    EXPECT_GE(item["render"].get<int>(), 0);
    EXPECT_LT(item["render"].get<int>(), 40);
  }
  ASSERT_TRUE(
      client->Download(job->job_id(), "curate/contact_sheet.png", out.path() + "/s.png").ok());
  EXPECT_EQ(ReadFileOrDie(out.path() + "/s.png").substr(1, 3), "PNG");
  ASSERT_TRUE(client->Download(job->job_id(), "geometry/report.json", out.path() + "/g.json").ok());
  auto geometry = nlohmann::json::parse(ReadFileOrDie(out.path() + "/g.json"));
  EXPECT_LT(geometry["landmark_rms_iod_after"].get<double>(),
            geometry["landmark_rms_iod_before"].get<double>());
}

// Runs a CreateAvatar job with `options` on `clip` and returns the finished job.
v1::Job RunAvatarJob(TestServer& server, const std::string& clip, const v1::AvatarOptions& options) {
  auto client = server.NewClient();
  auto video = client->Upload(clip);
  EXPECT_TRUE(video.ok()) << video.status();
  if (!video.ok()) return {};
  auto job = client->CreateAvatar({video->video_id()}, options);
  EXPECT_TRUE(job.ok()) << job.status();
  if (!job.ok()) return {};
  auto done = client->Wait(job->job_id());
  EXPECT_TRUE(done.ok()) << done.status();
  return done.ok() ? *done : v1::Job();
}

void ExpectFailedAtAnalyze(const v1::Job& done, const std::string& message_part) {
  ASSERT_EQ(done.stages_size(), 8) << done.DebugString();
  EXPECT_EQ(done.state(), v1::FAILED);
  EXPECT_EQ(done.error_code(), "FAILED_PRECONDITION");
  EXPECT_NE(done.error_message().find(message_part), std::string::npos) << done.error_message();
  EXPECT_EQ(done.stages(StageIndex(done, "analyze")).state(), v1::STAGE_FAILED);
  EXPECT_EQ(done.stages(StageIndex(done, "export")).state(), v1::STAGE_SKIPPED);
  EXPECT_TRUE(done.avatar_id().empty());
}

TEST(PlatformTest, VideoWithNoFaceFailsAnalyze) {
  TempDir dir;
  const std::string clip = dir.path() + "/noface.mp4";
  const std::string cmd = absl::StrCat(
      "ffmpeg -nostdin -y -loglevel error -f lavfi -i testsrc=size=320x240:rate=25 -t 2 "
      "-c:v mpeg4 ", clip);
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  TestServer server;
  ExpectFailedAtAnalyze(RunAvatarJob(server, clip, v1::AvatarOptions()),
                        "no usable face in 50 frames (50 no_face)");
}

TEST(PlatformTest, ShortVideoFailsWithFrameCount) {
  TempDir dir;
  const std::string clip = dir.path() + "/short.mp4";  // 1.2 s of GRID: 30 frames
  const std::string cmd = absl::StrCat("ffmpeg -nostdin -y -loglevel error -i ",
                                       TestDataPath("grid/bbaf2n.mpg"),
                                       " -t 1.2 -an -c:v mpeg4 -q:v 3 ", clip);
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  TestServer server;
  ExpectFailedAtAnalyze(RunAvatarJob(server, clip, v1::AvatarOptions()),
                        "only 30 usable frames in 30 (none dropped); need >= 50: record longer");
}

TEST(PlatformTest, FrontalOnlyVideoFailsPoseCoverage) {
  TestServer server;
  ExpectFailedAtAnalyze(RunAvatarJob(server, TestDataPath("grid/bbaf2n.mpg"), v1::AvatarOptions()),
                        "no frames with |yaw| >= 15° (largest ");
}

TEST(PlatformTest, TrackMotionWithLandmarkSolver) {
  TestServer server;
  auto client = server.NewClient();
  auto video = client->Upload(TestDataPath("grid/bbaf2n.mpg"));
  ASSERT_TRUE(video.ok()) << video.status();
  v1::MotionOptions mo;
  mo.set_solver("landmarks");
  auto job = client->TrackMotion(video->video_id(), "", mo);
  ASSERT_TRUE(job.ok()) << job.status();
  auto done = client->Wait(job->job_id());
  ASSERT_TRUE(done.ok());
  ASSERT_EQ(done->state(), v1::SUCCEEDED) << done->DebugString();
  TempDir out;
  // The animated template: valid glTF with one key per frame.
  const std::string glb = out.path() + "/performance.glb";
  ASSERT_TRUE(client->Download(job->job_id(), "performance.glb", glb).ok());
  auto vr = gltf::RunGltfValidator(glb);
  ASSERT_TRUE(vr.ok()) << vr.status();
  EXPECT_EQ((*vr)["issues"]["numErrors"], 0) << vr->dump(1);
  auto parsed = gltf::LoadAvatarGlb(glb);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  ASSERT_EQ(parsed->model.animations.size(), 1u);
  // Curves: every GRID frame has a face; the JSON and the Live Link CSV agree on it.
  ASSERT_TRUE(client->Download(job->job_id(), "export/performance.json", out.path() + "/p.json").ok());
  auto perf = nlohmann::json::parse(ReadFileOrDie(out.path() + "/p.json"));
  ASSERT_EQ(perf["frames"].size(), 75u);
  for (const auto& f : perf["frames"]) {
    ASSERT_TRUE(f["face_found"].get<bool>());
    EXPECT_LT(std::abs(f["yaw_deg"].get<double>()), 20.0);  // a frontal speaker
    EXPECT_EQ(f["weights"].size(), 52u);
  }
  ASSERT_TRUE(client->Download(job->job_id(), "export/performance.csv", out.path() + "/p.csv").ok());
  const std::string csv = ReadFileOrDie(out.path() + "/p.csv");
  EXPECT_EQ(csv.rfind("Timecode,BlendShapeCount,EyeBlinkLeft,", 0), 0u) << csv.substr(0, 80);
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 76);  // header + 75 frames
  ASSERT_TRUE(client->Download(job->job_id(), "export/preview.mp4", out.path() + "/p.mp4").ok());
  EXPECT_EQ(ReadFileOrDie(out.path() + "/p.mp4").substr(4, 4), "ftyp");
  ASSERT_TRUE(client->Download(job->job_id(), "solve/report.json", out.path() + "/r.json").ok());
  auto report = nlohmann::json::parse(ReadFileOrDie(out.path() + "/r.json"));
  EXPECT_EQ(report["frames_with_face"], 75);
  EXPECT_LT(report["mean_fit_rms_iod"].get<double>(), 0.06);
  // The template has no texture to calibrate the markers on.
  EXPECT_FALSE(report["marker_calibration"]["applied"].get<bool>());
  EXPECT_NE(report["marker_calibration"]["reason"].get<std::string>().find("no texture"),
            std::string::npos)
      << report["marker_calibration"].dump();
  // The solver-independent metric agrees with the fitter's own on these frames.
  EXPECT_EQ(report["landmark_rms_iod_frames"], 75);
  EXPECT_LT(report["landmark_rms_iod"].get<double>(), 0.06);
}

TEST(PlatformTest, TrackMotionWithInverseRendering) {
  TestServer server;
  auto client = server.NewClient();
  auto video = client->Upload(TestDataPath("grid/bbaf2n.mpg"));
  ASSERT_TRUE(video.ok()) << video.status();
  v1::MotionOptions mo;  // small: the point is the path, not the quality
  mo.set_solver("inverse-rendering");
  mo.set_extract_fps(2);
  mo.set_synthetic_samples(40);
  mo.set_train_steps(2);
  auto job = client->TrackMotion(video->video_id(), "", mo);
  ASSERT_TRUE(job.ok()) << job.status();
  auto done = client->Wait(job->job_id());
  ASSERT_TRUE(done.ok());
  ASSERT_EQ(done->state(), v1::SUCCEEDED) << done->DebugString();
  bool has_segset = false;
  for (const auto& a : done->artifacts()) has_segset |= a.name() == "synth-dataset/manifest.json";
  EXPECT_TRUE(has_segset);
  TempDir out;
  ASSERT_TRUE(client->Download(job->job_id(), "solve/report.json", out.path() + "/r.json").ok());
  auto report = nlohmann::json::parse(ReadFileOrDie(out.path() + "/r.json"));
  EXPECT_EQ(report["solver"], "inverse-rendering");
  EXPECT_EQ(report["frames"], 6);  // 3 s at 2 fps
  EXPECT_EQ(report["frames_with_face"], 6);
  // The solver descends on its loss (image term + landmark term) from the landmark start,
  // and the landmark term was on (the default weight) and measured.
  EXPECT_LE(report["mean_seg_loss_after"].get<double>() + report["mean_landmark_loss_after"].get<double>(),
            report["mean_seg_loss_before"].get<double>() + report["mean_landmark_loss_before"].get<double>());
  EXPECT_GT(report["inverse_rendering_landmark_weight"].get<double>(), 0);
  // ... with the landmark fit's prior on the weights (the service default).
  EXPECT_GT(report["inverse_rendering_landmark_prior"].get<double>(), 0);
  EXPECT_GT(report["mean_landmark_loss_before"].get<double>(), 0);
  // How far the swap follows its input, over the solved frames.
  EXPECT_EQ(report["segmentation_swap"]["frames"], 6);
  EXPECT_GT(report["segmentation_swap"]["start_render_spread"].get<double>(), 0);
  EXPECT_GT(report["segmentation_swap"]["swap_to_start_render_mse"].get<double>(), 0);
  ASSERT_TRUE(client->Download(job->job_id(), "performance.glb", out.path() + "/p.glb").ok());
  auto vr = gltf::RunGltfValidator(out.path() + "/p.glb");
  ASSERT_TRUE(vr.ok()) << vr.status();
  EXPECT_EQ((*vr)["issues"]["numErrors"], 0);

  // -1 turns the landmark term off: the image term alone, as the paper's §8.
  mo.set_inverse_rendering_landmark_weight(-1);
  auto off = client->TrackMotion(video->video_id(), "", mo);
  ASSERT_TRUE(off.ok()) << off.status();
  auto off_done = client->Wait(off->job_id());
  ASSERT_TRUE(off_done.ok());
  ASSERT_EQ(off_done->state(), v1::SUCCEEDED) << off_done->DebugString();
  ASSERT_TRUE(client->Download(off->job_id(), "solve/report.json", out.path() + "/off.json").ok());
  auto off_report = nlohmann::json::parse(ReadFileOrDie(out.path() + "/off.json"));
  EXPECT_EQ(off_report["inverse_rendering_landmark_weight"].get<double>(), 0);
  EXPECT_EQ(off_report["mean_landmark_loss_before"].get<double>(), 0);
  EXPECT_LE(off_report["mean_seg_loss_after"].get<double>(),
            off_report["mean_seg_loss_before"].get<double>());
}

// The default solver (the learned regressor) end to end, sized so it runs in seconds: the
// point is the path (refine, regress, solve on the regressor's own predictions), not quality.
TEST(PlatformTest, TrackMotionWithRegressor) {
  TestServer server;
  auto client = server.NewClient();
  auto video = client->Upload(TestDataPath("grid/bbaf2n.mpg"));
  ASSERT_TRUE(video.ok()) << video.status();
  v1::MotionOptions mo;  // solver "" = the regressor
  mo.set_extract_fps(5);
  mo.set_synthetic_samples(60);
  mo.set_train_steps(4);
  mo.set_regressor_steps(40);
  mo.set_temporal_smoothing_frames(2);
  mo.set_regressor_precision("int8");
  auto job = client->TrackMotion(video->video_id(), "", mo);
  ASSERT_TRUE(job.ok()) << job.status();
  auto done = client->Wait(job->job_id());
  ASSERT_TRUE(done.ok());
  ASSERT_EQ(done->state(), v1::SUCCEEDED) << done->DebugString();
  for (const char* stage : {"refine", "regress", "solve"}) {
    const int at = StageIndex(*done, stage);
    ASSERT_GE(at, 0) << stage;
    EXPECT_EQ(done->stages(at).state(), v1::STAGE_SUCCEEDED) << stage;
  }
  TempDir out;
  ASSERT_TRUE(client->Download(job->job_id(), "refine/report.json", out.path() + "/f.json").ok());
  auto refine = nlohmann::json::parse(ReadFileOrDie(out.path() + "/f.json"));
  EXPECT_EQ(refine["synthetic_in"], 60);
  EXPECT_EQ(refine["dropped_synthetic"], 12);  // 20 % contraction
  EXPECT_EQ(refine["real_gaps"], 3);           // 20 % of 15 frames
  EXPECT_EQ(refine["synthetic_out"].get<int>(), 48 + refine["added"].get<int>());
  ASSERT_TRUE(client->Download(job->job_id(), "regress/report.json", out.path() + "/g.json").ok());
  auto regress = nlohmann::json::parse(ReadFileOrDie(out.path() + "/g.json"));
  EXPECT_EQ(regress["synthetic_samples"], refine["synthetic_out"]);
  EXPECT_EQ(regress["real_frames_trained"].get<int>() + regress["real_frames_held_out"].get<int>(), 15);
  // Stage 3 fits the landmark solver's pseudo-labels on the training frames (service default).
  EXPECT_EQ(regress["real_label_weight"], 50.0);
  EXPECT_GE(2 * regress["real_frames_pseudo_labelled"].get<int>(),
            regress["real_frames_trained"].get<int>())
      << regress.dump();
  EXPECT_LE(regress["real_frames_pseudo_labelled"].get<int>(),
            regress["real_frames_trained"].get<int>());
  EXPECT_GT(regress["stage3"]["real_label"].get<double>(), 0.0);
  // Service defaults: the input latent too, the real rows standardised by their own statistics.
  EXPECT_EQ(regress["embedding"], "[E(D_S(E(I))), E(I)]");
  EXPECT_EQ(regress["real_standardization"], "real frames' own");
  // The template head has no marker calibration, so the regressor reads the embedding alone.
  EXPECT_EQ(regress["landmark_inputs"], false);
  // Nor a texture to render: the pseudo-labels are the landmark solver's.
  EXPECT_EQ(regress["pseudo_labels"], "landmark fit") << regress.dump();
  EXPECT_NE(regress["label_model"].value("off", "").find("template head"), std::string::npos)
      << regress.dump();
  EXPECT_NE(regress["landmark_inputs_off"].get<std::string>().find("template head"),
            std::string::npos)
      << regress.dump();
  // The int8 chain asked for: trained on and run with the same calibration.
  EXPECT_EQ(regress["chain_precision"], "int8");
  // Its fit on its own synthetic samples, in the evaluation's terms (finite, in range).
  const auto& fit = regress["synthetic_fit"];
  EXPECT_GE(fit["pose_mae_deg"].get<double>(), 0.0) << regress.dump();
  EXPECT_LT(fit["pose_mae_deg"].get<double>(), 90.0);
  EXPECT_GE(fit["jaw_open_mae"].get<double>(), 0.0);
  EXPECT_LE(fit["jaw_open_mae"].get<double>(), 1.0);
  EXPECT_LE(fit["weights_rmse"].get<double>(), 1.0);
  ASSERT_TRUE(client->Download(job->job_id(), "solve/report.json", out.path() + "/r.json").ok());
  auto report = nlohmann::json::parse(ReadFileOrDie(out.path() + "/r.json"));
  EXPECT_EQ(report["solver"], "regressor");
  EXPECT_EQ(report["frames"], 15);
  EXPECT_EQ(report["frames_with_face"], 15);
  EXPECT_GT(report["regressor_chain_frames_per_s"].get<double>(), 0);
  EXPECT_EQ(report["chain_precision"], "int8");
  EXPECT_EQ(report["regressor_reads_landmarks"], false);
  EXPECT_EQ(report["temporal_smoothing_frames"], 2.0);
  EXPECT_EQ(report["landmark_rms_iod_frames"], 15);  // every solve placed in front of the camera
  EXPECT_EQ(report["held_out_frames"], regress["real_frames_held_out"]);
  ASSERT_TRUE(client->Download(job->job_id(), "export/performance.json", out.path() + "/p.json").ok());
  auto perf = nlohmann::json::parse(ReadFileOrDie(out.path() + "/p.json"));
  ASSERT_EQ(perf["frames"].size(), 15u);
  for (const auto& f : perf["frames"]) {
    // A barely trained regressor still gives a head in front of the camera, facing it.
    EXPECT_LT(std::abs(f["yaw_deg"].get<double>()), 60.0);
    EXPECT_EQ(f["weights"].size(), 52u);
  }
  ASSERT_TRUE(client->Download(job->job_id(), "performance.glb", out.path() + "/p.glb").ok());
  auto vr = gltf::RunGltfValidator(out.path() + "/p.glb");
  ASSERT_TRUE(vr.ok()) << vr.status();
  EXPECT_EQ((*vr)["issues"]["numErrors"], 0);
}

TEST(PlatformTest, TrackMotionWithoutFaceFails) {
  TempDir dir;
  const std::string clip = dir.path() + "/noface.mp4";
  ASSERT_EQ(std::system(absl::StrCat("ffmpeg -nostdin -y -loglevel error -f lavfi -i "
                                     "testsrc=size=320x240:rate=25 -t 1 -c:v mpeg4 ", clip)
                            .c_str()),
            0);
  TestServer server;
  auto client = server.NewClient();
  auto video = client->Upload(clip);
  ASSERT_TRUE(video.ok()) << video.status();
  v1::MotionOptions mo;
  mo.set_solver("landmarks");
  auto job = client->TrackMotion(video->video_id(), "", mo);
  ASSERT_TRUE(job.ok());
  auto done = client->Wait(job->job_id());
  ASSERT_TRUE(done.ok());
  EXPECT_EQ(done->error_code(), "FAILED_PRECONDITION");
  EXPECT_NE(done->error_message().find("no usable face in 25 frames (25 no_face)"), std::string::npos)
      << done->error_message();
}

TEST(PlatformTest, SeveralVideosInOneJob) {
  TestServer server;
  auto client = server.NewClient();
  auto a = client->Upload(TestDataPath("grid/bbaf2n.mpg"));
  auto b = client->Upload(TestDataPath("grid/brbk7n.mpg"));
  ASSERT_TRUE(a.ok() && b.ok());
  auto job = client->CreateAvatar({a->video_id(), b->video_id()}, FastAvatarOptions());
  ASSERT_TRUE(job.ok()) << job.status();
  auto done = client->Wait(job->job_id());
  ASSERT_TRUE(done.ok());
  ASSERT_EQ(done->state(), v1::SUCCEEDED) << done->DebugString();
  int manifests = 0;
  for (const auto& art : done->artifacts()) manifests += art.stage() == "ingest";
  EXPECT_EQ(manifests, 2);
  TempDir out;
  ASSERT_TRUE(client->Download(done->job_id(), "analyze/frames.json", out.path() + "/f.json").ok());
  auto frames = nlohmann::json::parse(ReadFileOrDie(out.path() + "/f.json"));
  std::set<std::string> videos;
  for (const auto& f : frames["frames"]) videos.insert(f["video"].get<std::string>());
  EXPECT_EQ(videos, (std::set<std::string>{a->video_id(), b->video_id()}));
}

TEST(PlatformTest, CancelStopsRunningStageQuickly) {
  TestServer server;
  auto client = server.NewClient();
  auto video = client->Upload(LongClipPath());
  ASSERT_TRUE(video.ok()) << video.status();
  v1::MotionOptions mo;  // extract_fps 0: every frame, a long ingest
  auto job = client->TrackMotion(video->video_id(), "", mo);
  ASSERT_TRUE(job.ok()) << job.status();
  PollJob(client.get(), job->job_id(), [](const v1::Job& j) {
    return j.stages(0).state() == v1::STAGE_RUNNING && j.stages(0).fraction_done() > 0.05;
  });
  auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(client->CancelJob(job->job_id()).ok());
  v1::Job cancelled = PollJob(client.get(), job->job_id(),
                              [](const v1::Job& j) { return j.state() == v1::CANCELLED; });
  double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LE(seconds, kMaxCancelSeconds);
  EXPECT_EQ(cancelled.stages(0).state(), v1::STAGE_CANCELLED);
  for (int i = 1; i < cancelled.stages_size(); ++i) {
    EXPECT_EQ(cancelled.stages(i).state(), v1::STAGE_SKIPPED);
  }
  // The worker stopped and cleaned up: give it the same 2 s, then nothing of the stage stays.
  std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(kMaxCancelSeconds * 1000)));
  EXPECT_TRUE(server.ObjectKeys(absl::StrCat("tenants/default/jobs/", job->job_id())).empty());
  // Cancelling a finished job returns it unchanged.
  auto again = client->CancelJob(job->job_id());
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->state(), v1::CANCELLED);
}

TEST(PlatformTest, CoordinatorRestartResumesJob) {
  TestServer server;
  const std::string job_id = StartLongJobInIngest(server);
  server.Restart();  // SIGTERM-like shutdown mid-stage, then a new process on the same data
  ExpectIngestResumedThenCancel(server, job_id);
}

TEST(PlatformTest, IdempotencyKeyAndPaging) {
  TestServer server;
  auto client = server.NewClient();
  auto video = client->Upload(TestDataPath("grid/bbaf2n.mpg"));
  ASSERT_TRUE(video.ok());
  auto j1 = client->CreateAvatar({video->video_id()}, v1::AvatarOptions(), "key-1");
  auto j2 = client->CreateAvatar({video->video_id()}, v1::AvatarOptions(), "key-1");
  ASSERT_TRUE(j1.ok() && j2.ok());
  EXPECT_EQ(j1->job_id(), j2->job_id());
  v1::AvatarOptions other;
  other.set_texture_size(2048);
  auto j3 = client->CreateAvatar({video->video_id()}, other, "key-1");
  EXPECT_EQ(j3.status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_NE(j3.status().message().find("different request"), std::string::npos);
  auto j4 = client->CreateAvatar({video->video_id()}, other, "key-2");
  auto j5 = client->CreateAvatar({video->video_id()}, other);
  ASSERT_TRUE(j4.ok() && j5.ok());

  auto page1 = client->ListJobs(2);
  ASSERT_TRUE(page1.ok());
  ASSERT_EQ(page1->jobs_size(), 2);
  EXPECT_EQ(page1->jobs(0).job_id(), j5->job_id());  // newest first
  ASSERT_FALSE(page1->next_page_token().empty());
  auto page2 = client->ListJobs(2, page1->next_page_token());
  ASSERT_TRUE(page2.ok());
  ASSERT_EQ(page2->jobs_size(), 1);
  EXPECT_EQ(page2->jobs(0).job_id(), j1->job_id());
  EXPECT_TRUE(page2->next_page_token().empty());
  for (const auto& id : {j1->job_id(), j4->job_id(), j5->job_id()}) client->Wait(id).IgnoreError();
}

TEST(PlatformTest, HealthAndReflection) {
  TestServer server;
  auto channel = grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials());
  grpc::GenericStub generic(channel);

  // grpc.health.v1.Health/Check for the whole server.
  {
    avatar::testing::HealthCheckRequest req;
    std::string bytes = req.SerializeAsString();
    grpc::Slice slice(bytes);
    grpc::ByteBuffer request(&slice, 1), response;
    grpc::ClientContext ctx;
    std::mutex mu;
    std::condition_variable cv;
    bool done = false;
    grpc::Status status;
    generic.UnaryCall(&ctx, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request,
                      &response, [&](grpc::Status s) {
                        std::lock_guard<std::mutex> l(mu);
                        status = s;
                        done = true;
                        cv.notify_all();
                      });
    std::unique_lock<std::mutex> l(mu);
    cv.wait(l, [&] { return done; });
    ASSERT_TRUE(status.ok()) << status.error_message();
    std::vector<grpc::Slice> slices;
    ASSERT_TRUE(response.Dump(&slices).ok());
    std::string out;
    for (auto& s : slices) out.append(reinterpret_cast<const char*>(s.begin()), s.size());
    avatar::testing::HealthCheckResponse resp;
    ASSERT_TRUE(resp.ParseFromString(out));
    EXPECT_EQ(resp.status(), avatar::testing::HealthCheckResponse::SERVING);
  }

  // grpc.reflection.v1alpha list_services names the public and worker services.
  {
    grpc::ClientContext ctx;
    grpc::CompletionQueue cq;
    auto call = generic.PrepareCall(
        &ctx, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
    void* tag;
    bool ok;
    call->StartCall(reinterpret_cast<void*>(1));
    ASSERT_TRUE(cq.Next(&tag, &ok) && ok);
    avatar::testing::ServerReflectionRequest req;
    req.set_list_services("*");
    std::string bytes = req.SerializeAsString();
    grpc::Slice slice(bytes);
    grpc::ByteBuffer buf(&slice, 1);
    call->Write(buf, reinterpret_cast<void*>(2));
    ASSERT_TRUE(cq.Next(&tag, &ok) && ok);
    grpc::ByteBuffer reply;
    call->Read(&reply, reinterpret_cast<void*>(3));
    ASSERT_TRUE(cq.Next(&tag, &ok) && ok);
    std::vector<grpc::Slice> slices;
    ASSERT_TRUE(reply.Dump(&slices).ok());
    std::string out;
    for (auto& s : slices) out.append(reinterpret_cast<const char*>(s.begin()), s.size());
    avatar::testing::ServerReflectionResponse resp;
    ASSERT_TRUE(resp.ParseFromString(out));
    std::set<std::string> names;
    for (const auto& s : resp.list_services_response().service()) names.insert(s.name());
    for (const char* n : {"avatar.v1.AvatarService", "avatar.v1.IngestionService",
                          "avatar.v1.TrainingService", "avatar.v1.AppearanceService",
                          "avatar.v1.MotionService", "grpc.health.v1.Health"}) {
      EXPECT_TRUE(names.count(n)) << n;
    }
    call->WritesDone(reinterpret_cast<void*>(4));
    cq.Next(&tag, &ok);
    grpc::Status st;
    call->Finish(&st, reinterpret_cast<void*>(5));
    cq.Next(&tag, &ok);
    cq.Shutdown();
    while (cq.Next(&tag, &ok)) {
    }
  }
}

}  // namespace
}  // namespace avatar::testing
