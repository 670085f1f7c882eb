// motion_eval: synthetic ground truth and stability measurements for motion capture (issue
// #7). Sub-commands:
//   make-clip  --texture=T.png|--avatar_glb=A.glb --frames=N --fps=25 --out_dir=D [--yaw_max_deg=40] [--seed=1]
//              The textured rig at KNOWN, smoothly moving pose and ARKit weights (Catmull-Rom
//              through random sparse keyframes of the §7 sampler every --key_every frames,
//              jawOpen redrawn on --jaw_open_fraction of them), 640x480, as D/clip.mp4 plus
//              D/truth.json (performance JSON, time_s = i / fps).
//   compare    --truth=truth.json --solved=performance.json [--smooth] [--held_out_every=N]
//              JSON of CompareToTruth + Jitter (no --truth: jitter only, e.g. a still clip).
//   still-clip --image=face.png | --video=V --frame_index=K, --frames=50 --fps=25 --out=still.mp4
//              One real frame repeated with per-frame sensor noise (+ optional sub-pixel
//              shake): every change in a solve of it is jitter.
//   direct     --texture=T.png|--avatar_glb=A.glb [--frames=60] [--yaw_max_deg=40] [--seed=1]
//              [--jaw_open_fraction=0.5] [--marker_calibration=none|head|TABLE]
//              [--fit_joint_pose=B] [--fit_noise_weighting=B] [--fit_rounds=N]
//              [--fit_prior=P] [--fit_l1_prior=P]
//              [--fit_start_at_truth] [--out_dir=D]
//              Renders random rig samples and runs dlib + the landmark fitter in-process;
//              also the detector's mean disagreement with the true markers per landmark;
//              with --out_dir, D/truth.json and D/solved.json for per-frame analysis, and
//              D/truth_residuals.json (per frame the detector minus the true markers, / IOD).
//   calibrate-markers --texture=T.png|--avatar_glb=A.glb [--frames=200] [--seed=1]
//              [--yaw_max_deg=40] [--jaw_open_fraction=0.5] --out=table.txt
//              Fits fit::MarkerCalibration to dlib on renders of the head at known
//              parameters (seed + 77); prints a JSON report, writes the table for direct.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/face/face_analyzer.h"
#include "common/face/head_face_template.h"
#include "common/fit/expression_fit.h"
#include "common/fit/marker_calibration.h"
#include "common/gltf/gltf_load.h"
#include "common/head/template_head.h"
#include "common/motion/motion_metrics.h"
#include "common/motion/performance.h"
#include "common/motion/random_rig_set.h"
#include "common/motion/temporal_filter.h"
#include "common/render/renderer.h"
#include "common/rig/arkit.h"
#include "common/texture/texture_image.h"
#include "common/util/status_macros.h"
#include "services/motion/fit_flags.h"
#include "services/motion/head_calibration.h"
#include "services/motion/motion_head.h"

ABSL_FLAG(std::string, texture, "", "face texture PNG in the head's UV atlas (make-clip, direct)");
ABSL_FLAG(int, frames, 0, "frames (default: make-clip 100, still-clip 50, direct 60, calibrate-markers 200)");
ABSL_FLAG(double, fps, 25, "frame rate of the written clip");
ABSL_FLAG(double, yaw_max_deg, 40, "largest |yaw| sampled (dlib's detector is frontal)");
ABSL_FLAG(int, seed, 1, "sampler seed");
ABSL_FLAG(std::string, out_dir, "",
          "make-clip: output folder (clip.mp4, truth.json); direct: also write truth.json and "
          "solved.json there");
ABSL_FLAG(int, key_every, 10, "make-clip: frames between random keyframes");
ABSL_FLAG(double, jaw_open_fraction, 0.5,
          "make-clip: fraction of keyframes whose jawOpen is redrawn uniform in [0, 1] (the "
          "§7 sampler alone opens the jaw in ~1 key of 8, too rarely to score jawOpen)");
ABSL_FLAG(std::string, fourcc, "avc1", "video codec (fallback mp4v when it cannot open)");
ABSL_FLAG(std::string, truth, "", "compare: ground-truth performance JSON");
ABSL_FLAG(std::string, solved, "", "compare: solved performance JSON");
ABSL_FLAG(bool, smooth, false, "compare: also score the solve after SmoothPerformance");
ABSL_FLAG(int, held_out_every, 0,
          "compare: also score apart the frames the regressor holds out of its training "
          "(frame i with i % N == N / 2; MotionStageOptions::regress_holdout_every, 10, when "
          "every frame has a usable face) and the others; 0: no split");
ABSL_FLAG(double, pose_sigma_frames, avatar::motion::TemporalFilterOptions{}.pose_sigma_frames,
          "compare --smooth: pose Gaussian sigma (frames)");
ABSL_FLAG(double, weights_sigma_frames,
          avatar::motion::TemporalFilterOptions{}.weights_sigma_frames,
          "compare --smooth: weights Gaussian sigma (frames)");
ABSL_FLAG(std::string, image, "", "still-clip: the still frame (any OpenCV-readable image)");
ABSL_FLAG(std::string, video, "", "still-clip: take the frame from this video instead");
ABSL_FLAG(int, frame_index, 10, "still-clip: frame of --video to use");
ABSL_FLAG(double, noise_sigma, 2.0, "still-clip: per-pixel Gaussian sensor noise (8-bit levels)");
ABSL_FLAG(double, shake_px, 0.0, "still-clip: uniform random sub-pixel shift per frame, +-px");
ABSL_FLAG(std::string, out, "", "still-clip: output video path; calibrate-markers: the table");
ABSL_FLAG(std::string, avatar_glb, "",
          "make-clip, direct, calibrate-markers: render this avatar GLB (its mesh and texture) "
          "instead of the template with --texture");
ABSL_FLAG(bool, fit_start_at_truth, false,
          "direct: start each fit at the true pose and weights (a diagnostic: does the solve "
          "leave the truth for a lower cost?)");
ABSL_FLAG(std::string, marker_calibration, "none",
          "direct: the landmark fitter's marker calibration: none (plain marker definitions), "
          "head (TrackMotion's: renders of the same head at other poses) or a table file from "
          "calibrate-markers");

namespace avatar {
namespace {

using json = nlohmann::json;

constexpr int kClipWidth = 640, kClipHeight = 480;

int FramesFlag(int default_frames) {
  const int f = absl::GetFlag(FLAGS_frames);
  return f > 0 ? f : default_frames;
}

absl::StatusOr<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

absl::Status WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
  out.close();
  if (!out) return absl::UnavailableError(absl::StrCat("cannot write ", path));
  return absl::OkStatus();
}

// The textured template head, its rig and a colour-only renderer.
struct TexturedHead {
  head::HeadMesh mesh;
  rig::Rig rig;
  render::Texture texture;
  render::RenderMesh render_mesh;
  render::RenderOptions options;
  render::Renderer renderer;
  Eigen::Matrix3Xf posed;

  // --avatar_glb: the avatar's own mesh and texture; else the template with --texture.
  absl::Status LoadFromFlags() {
    ASSIGN_OR_RETURN(mesh, head::LoadTemplateHead());
    const std::string glb_path = absl::GetFlag(FLAGS_avatar_glb);
    cv::Mat tex;
    if (!glb_path.empty()) {
      ASSIGN_OR_RETURN(gltf::AvatarGlb glb, gltf::LoadAvatarGlb(glb_path));
      if (glb.num_vertices != mesh.num_vertices() || glb.texture_image.empty()) {
        return absl::InvalidArgumentError("--avatar_glb: not one of our textured avatars: " + glb_path);
      }
      mesh.positions = glb.neutral;
      ASSIGN_OR_RETURN(texture, DecodeTexture(glb.texture_image));
    } else {
      tex = cv::imread(absl::GetFlag(FLAGS_texture), cv::IMREAD_COLOR);
      if (tex.empty()) return absl::InvalidArgumentError("--texture: cannot read the image");
      ASSIGN_OR_RETURN(texture, texture::TextureFromBgr8(tex));
    }
    ASSIGN_OR_RETURN(rig, rig::BuildArkitRig(mesh));
    render_mesh.uvs = mesh.uvs;
    render_mesh.triangles = mesh.triangles;
    options = TexturedHeadRenderOptions();
    return absl::OkStatus();
  }

  // The head at the frame's pose seen by the solve stage's lens, as 8-bit BGR.
  absl::StatusOr<cv::Mat> Render(const motion::FrameSolve& f, int width, int height) {
    Eigen::VectorXf w(motion::kNumWeights);
    for (int i = 0; i < motion::kNumWeights; ++i) w[i] = f.weights[i];
    RETURN_IF_ERROR(rig::EvaluateRig(rig, w, &posed));
    render_mesh.positions = posed;
    // The service's CameraFromPose is what PoseFromCamera inverts in the solve stage; the
    // metrics library repeats it, so check they agree before trusting either.
    const Eigen::Isometry3d cam_from_head = CameraFromPose(f);
    if (!cam_from_head.isApprox(motion::CamFromHeadOfPose(f), 1e-9)) {
      return absl::InternalError("CameraFromPose and motion::CamFromHeadOfPose disagree");
    }
    const render::Camera cam = render::Camera::FromFov(
        width, height, fit::RigidFitOptions{}.fov_x_deg, cam_from_head);
    render::RenderOutputs out;
    RETURN_IF_ERROR(renderer.Render(render_mesh, cam, &texture, nullptr, options, {}, &out));
    return texture::Bgr8FromRgb(out.color);
  }
};

// Catmull-Rom through p0..p3 at t in [0, 1] between p1 and p2.
double CatmullRom(double p0, double p1, double p2, double p3, double t) {
  return 0.5 * (2 * p1 + (p2 - p0) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t * t +
                (3 * p1 - p0 - 3 * p2 + p3) * t * t * t);
}

motion::FrameSolve Interpolate(const std::vector<motion::FrameSolve>& k, int seg, double t) {
  const motion::FrameSolve &a = k[seg], &b = k[seg + 1], &c = k[seg + 2], &d = k[seg + 3];
  motion::FrameSolve f;
  f.face_found = true;
  f.pitch_deg = CatmullRom(a.pitch_deg, b.pitch_deg, c.pitch_deg, d.pitch_deg, t);
  f.yaw_deg = CatmullRom(a.yaw_deg, b.yaw_deg, c.yaw_deg, d.yaw_deg, t);
  f.roll_deg = CatmullRom(a.roll_deg, b.roll_deg, c.roll_deg, d.roll_deg, t);
  for (int i = 0; i < 3; ++i) {
    f.translation_m[i] = CatmullRom(a.translation_m[i], b.translation_m[i], c.translation_m[i],
                                    d.translation_m[i], t);
  }
  // The spline overshoots a little between keys; weights must stay in [0, 1].
  for (int i = 0; i < motion::kNumWeights; ++i) {
    f.weights[i] = static_cast<float>(std::clamp(
        CatmullRom(a.weights[i], b.weights[i], c.weights[i], d.weights[i], t), 0.0, 1.0));
  }
  return f;
}

// Opens `path` with the requested fourcc, else MPEG-4 part 2 (always in FFmpeg).
absl::StatusOr<std::string> OpenWriter(const std::string& path, double fps, cv::Size size,
                                       cv::VideoWriter* writer) {
  for (std::string c : {absl::GetFlag(FLAGS_fourcc), std::string("mp4v")}) {
    if (c.size() != 4) return absl::InvalidArgumentError("--fourcc must have 4 characters");
    try {
      if (writer->open(path, cv::CAP_FFMPEG, cv::VideoWriter::fourcc(c[0], c[1], c[2], c[3]), fps,
                       size, true)) {
        return c;
      }
    } catch (const cv::Exception& e) {
      std::cerr << "motion_eval: " << c << ": " << e.what() << "\n";
    }
  }
  return absl::FailedPreconditionError(absl::StrCat("OpenCV cannot write ", path));
}

// Decodes the written clip and compares it with the frames given to the encoder: the mean
// and worst PSNR (dB) say how lossy the encoding was. Also checks the frame count.
absl::StatusOr<std::pair<double, double>> EncodedPsnr(const std::string& path,
                                                      const std::vector<cv::Mat>& sent) {
  cv::VideoCapture cap(path, cv::CAP_FFMPEG);
  if (!cap.isOpened()) return absl::InternalError(absl::StrCat("cannot reopen ", path));
  double sum = 0, worst = 1e9;
  size_t n = 0;
  cv::Mat frame;
  while (cap.read(frame)) {
    if (n >= sent.size()) break;
    const double p = cv::PSNR(frame, sent[n]);
    sum += p;
    worst = std::min(worst, p);
    ++n;
  }
  if (n != sent.size()) {
    return absl::InternalError(absl::StrCat(path, " decodes to ", n, " frames, ", sent.size(), " were written"));
  }
  return std::make_pair(sum / n, worst);
}

absl::Status MakeClip() {
  const std::string out_dir = absl::GetFlag(FLAGS_out_dir);
  if (out_dir.empty()) return absl::InvalidArgumentError("make-clip needs --out_dir");
  if (std::error_code ec; !std::filesystem::create_directories(out_dir, ec) && ec) {
    return absl::FailedPreconditionError(absl::StrCat("cannot create ", out_dir, ": ", ec.message()));
  }
  const int n = FramesFlag(100);
  const double fps = absl::GetFlag(FLAGS_fps);
  const int key_every = absl::GetFlag(FLAGS_key_every);
  if (!(fps >= 5 && fps <= 120)) return absl::InvalidArgumentError("--fps must be in [5, 120]");
  if (key_every < 2) return absl::InvalidArgumentError("--key_every must be >= 2");
  TexturedHead head;
  RETURN_IF_ERROR(head.LoadFromFlags());

  // Keyframes: the §7 sampler's sparse expressions and truncated-Gaussian poses, plus a few
  // cm of head translation; one extra key before and two after for the spline.
  const int segments = (n - 1) / key_every + 1;
  motion::RandomRigSetOptions so;
  so.count = segments + 3;
  so.seed = absl::GetFlag(FLAGS_seed);
  so.yaw_max_deg = absl::GetFlag(FLAGS_yaw_max_deg);
  so.yaw_sigma_deg = so.yaw_max_deg / 2;
  ASSIGN_OR_RETURN(std::vector<motion::RigSample> samples, motion::SampleRigParameters(so));
  std::mt19937_64 rng(so.seed + 1000);
  std::uniform_real_distribution<double> shift(-0.02, 0.02), unit(0.0, 1.0);
  const double jaw_fraction = absl::GetFlag(FLAGS_jaw_open_fraction);
  if (!(jaw_fraction >= 0 && jaw_fraction <= 1)) {
    return absl::InvalidArgumentError("--jaw_open_fraction must be in [0, 1]");
  }
  const int jaw = static_cast<int>(rig::ArkitShape::kJawOpen);
  std::vector<motion::FrameSolve> keys;
  for (const motion::RigSample& s : samples) {
    motion::FrameSolve k = FrameOfSample(s);
    k.translation_m += Eigen::Vector3d(shift(rng), 0.5 * shift(rng), 1.5 * shift(rng));
    if (unit(rng) < jaw_fraction) k.weights[jaw] = static_cast<float>(unit(rng));
    keys.push_back(k);
  }

  motion::Performance truth;
  truth.fps = fps;
  truth.solver = "truth";
  const std::string clip_path = out_dir + "/clip.mp4";
  cv::VideoWriter writer;
  ASSIGN_OR_RETURN(std::string fourcc,
                   OpenWriter(clip_path, fps, cv::Size(kClipWidth, kClipHeight), &writer));
  std::vector<cv::Mat> sent;
  for (int i = 0; i < n; ++i) {
    motion::FrameSolve f = Interpolate(keys, i / key_every, static_cast<double>(i % key_every) / key_every);
    f.time_s = i / fps;
    ASSIGN_OR_RETURN(cv::Mat bgr, head.Render(f, kClipWidth, kClipHeight));
    writer.write(bgr);
    sent.push_back(bgr);
    truth.frames.push_back(f);
    if ((i + 1) % 25 == 0) std::cerr << "make-clip: " << i + 1 << "/" << n << " frames\n";
  }
  writer.release();
  ASSIGN_OR_RETURN(std::string truth_json, motion::WritePerformanceJson(truth));
  RETURN_IF_ERROR(WriteFile(out_dir + "/truth.json", truth_json));
  ASSIGN_OR_RETURN(auto psnr, EncodedPsnr(clip_path, sent));
  std::cout << json{{"clip", clip_path},       {"truth", out_dir + "/truth.json"},
                    {"frames", n},             {"fps", fps},
                    {"fourcc", fourcc},        {"width", kClipWidth},
                    {"height", kClipHeight},   {"encoded_psnr_mean_db", psnr.first},
                    {"encoded_psnr_min_db", psnr.second}}
                   .dump(1)
            << "\n";
  return absl::OkStatus();
}

json ComparisonJson(const motion::TruthComparison& c) {
  return {{"frames", c.frames},
          {"compared", c.compared},
          {"lost", c.lost},
          {"spurious", c.spurious},
          {"pose_mae_deg", c.pose_mae_deg},
          {"pose_max_deg", c.pose_max_deg},
          {"pitch_mae_deg", c.pitch_mae_deg},
          {"yaw_mae_deg", c.yaw_mae_deg},
          {"roll_mae_deg", c.roll_mae_deg},
          {"jaw_open_mae", c.jaw_open_mae},
          {"jaw_open_bias", c.jaw_open_bias},
          {"truth_jaw_open_mean", c.truth_jaw_open_mean},
          {"weights_rmse", c.weights_rmse},
          {"max_time_offset_s", c.max_time_offset_s}};
}

json JitterJson(const motion::JitterStats& j) {
  return {{"pairs", j.pairs},
          {"weights_rms_change", j.weights_rms_change},
          {"angle_change_deg", j.angle_change_deg},
          {"translation_change_m", j.translation_change_m}};
}

absl::StatusOr<motion::Performance> ReadPerformance(const std::string& path) {
  ASSIGN_OR_RETURN(std::string bytes, ReadFile(path));
  absl::StatusOr<motion::Performance> p = motion::ReadPerformanceJson(bytes);
  if (!p.ok()) return Annotate(p.status(), path);
  return p;
}

absl::Status Compare() {
  if (absl::GetFlag(FLAGS_solved).empty()) return absl::InvalidArgumentError("compare needs --solved");
  ASSIGN_OR_RETURN(motion::Performance solved, ReadPerformance(absl::GetFlag(FLAGS_solved)));
  json r = {{"solver", solved.solver}, {"frames", solved.frames.size()}};
  motion::Performance smoothed = solved;
  motion::TemporalFilterOptions fo;
  fo.pose_sigma_frames = absl::GetFlag(FLAGS_pose_sigma_frames);
  fo.weights_sigma_frames = absl::GetFlag(FLAGS_weights_sigma_frames);
  const bool smooth = absl::GetFlag(FLAGS_smooth);
  if (smooth) {
    RETURN_IF_ERROR(motion::SmoothPerformance(&smoothed, fo));
    r["smoothing"] = {{"pose_sigma_frames", fo.pose_sigma_frames},
                      {"weights_sigma_frames", fo.weights_sigma_frames}};
  }
  ASSIGN_OR_RETURN(motion::JitterStats jitter, motion::Jitter(solved));
  r["jitter"] = JitterJson(jitter);
  if (smooth) {
    ASSIGN_OR_RETURN(motion::JitterStats js, motion::Jitter(smoothed));
    r["smoothed_jitter"] = JitterJson(js);
  }
  if (!absl::GetFlag(FLAGS_truth).empty()) {
    ASSIGN_OR_RETURN(motion::Performance truth, ReadPerformance(absl::GetFlag(FLAGS_truth)));
    ASSIGN_OR_RETURN(motion::TruthComparison c, motion::CompareToTruth(truth, solved));
    r["truth"] = ComparisonJson(c);
    ASSIGN_OR_RETURN(motion::JitterStats jt, motion::Jitter(truth));
    r["truth_jitter"] = JitterJson(jt);  // the motion itself: the floor for a moving clip
    if (smooth) {
      ASSIGN_OR_RETURN(motion::TruthComparison cs, motion::CompareToTruth(truth, smoothed));
      r["smoothed_truth"] = ComparisonJson(cs);
    }
    if (const int every = absl::GetFlag(FLAGS_held_out_every); every > 1) {
      if (truth.frames.size() != solved.frames.size()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "--held_out_every needs the truth and the solve frame for frame (", truth.frames.size(),
            " vs ", solved.frames.size(), " frames)"));
      }
      for (const bool held : {true, false}) {
        motion::Performance t = truth, s = solved;
        t.frames.clear();
        s.frames.clear();
        for (size_t i = 0; i < truth.frames.size(); ++i) {
          if ((static_cast<int>(i) % every == every / 2) != held) continue;
          t.frames.push_back(truth.frames[i]);
          s.frames.push_back(solved.frames[i]);
        }
        ASSIGN_OR_RETURN(motion::TruthComparison c, motion::CompareToTruth(t, s));
        r[held ? "held_out_truth" : "trained_truth"] = ComparisonJson(c);
      }
    }
  }
  std::cout << r.dump(1) << "\n";
  return absl::OkStatus();
}

absl::Status StillClip() {
  const std::string out = absl::GetFlag(FLAGS_out);
  if (out.empty()) return absl::InvalidArgumentError("still-clip needs --out");
  cv::Mat still;
  if (!absl::GetFlag(FLAGS_image).empty()) {
    still = cv::imread(absl::GetFlag(FLAGS_image), cv::IMREAD_COLOR);
    if (still.empty()) return absl::InvalidArgumentError("--image: cannot read " + absl::GetFlag(FLAGS_image));
  } else if (!absl::GetFlag(FLAGS_video).empty()) {
    cv::VideoCapture cap(absl::GetFlag(FLAGS_video), cv::CAP_FFMPEG);
    if (!cap.isOpened()) return absl::InvalidArgumentError("--video: cannot open " + absl::GetFlag(FLAGS_video));
    for (int i = 0; i <= absl::GetFlag(FLAGS_frame_index); ++i) {
      if (!cap.read(still)) {
        return absl::InvalidArgumentError(absl::StrCat("--video has fewer than ",
                                                       absl::GetFlag(FLAGS_frame_index) + 1, " frames"));
      }
    }
  } else {
    return absl::InvalidArgumentError("still-clip needs --image or --video");
  }
  // Even sizes: H.264 with 4:2:0 chroma needs them.
  still = still(cv::Rect(0, 0, still.cols & ~1, still.rows & ~1)).clone();
  const int n = FramesFlag(50);
  const double noise = absl::GetFlag(FLAGS_noise_sigma), shake = absl::GetFlag(FLAGS_shake_px);
  if (noise < 0 || shake < 0 || shake > 5) {
    return absl::InvalidArgumentError("--noise_sigma must be >= 0 and --shake_px in [0, 5]");
  }
  cv::VideoWriter writer;
  ASSIGN_OR_RETURN(std::string fourcc, OpenWriter(out, absl::GetFlag(FLAGS_fps), still.size(), &writer));
  cv::RNG rng(absl::GetFlag(FLAGS_seed));
  std::vector<cv::Mat> sent;
  for (int i = 0; i < n; ++i) {
    cv::Mat f;
    still.convertTo(f, CV_32FC3);
    if (shake > 0) {
      const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, rng.uniform(-shake, shake), 0, 1,
                             rng.uniform(-shake, shake));
      cv::warpAffine(f, f, shift, f.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
    }
    cv::Mat gauss(f.size(), CV_32FC3);
    rng.fill(gauss, cv::RNG::NORMAL, 0.0, noise);
    f += gauss;
    cv::Mat bgr;
    f.convertTo(bgr, CV_8UC3);  // rounds and saturates
    writer.write(bgr);
    sent.push_back(bgr);
  }
  writer.release();
  ASSIGN_OR_RETURN(auto psnr, EncodedPsnr(out, sent));
  std::cout << json{{"clip", out}, {"frames", n}, {"fourcc", fourcc}, {"width", still.cols},
                    {"height", still.rows}, {"noise_sigma", noise}, {"shake_px", shake},
                    {"encoded_psnr_mean_db", psnr.first}}
                   .dump(1)
            << "\n";
  return absl::OkStatus();
}

// Random single frames: the §7 sampler's pose and weights (|yaw| <= --yaw_max_deg), jawOpen
// redrawn uniform in [0, 1] on --jaw_open_fraction of them (the sampler opens it rarely).
absl::StatusOr<std::vector<motion::FrameSolve>> RandomFrames(int count, uint64_t seed) {
  return RandomKnownFrames(count, seed, absl::GetFlag(FLAGS_yaw_max_deg),
                           absl::GetFlag(FLAGS_jaw_open_fraction));
}

// The service's calibration of `head` (HeadCalibrationOptions defaults, `renders` renders;
// seed --seed + 77, so never the poses `direct` evaluates on).
absl::StatusOr<fit::MarkerCalibration> Calibrate(const TexturedHead& head, int renders,
                                                 fit::MarkerCalibrationReport* report) {
  HeadCalibrationOptions o;
  o.renders = renders;
  o.seed = absl::GetFlag(FLAGS_seed) + 77;
  o.yaw_max_deg = absl::GetFlag(FLAGS_yaw_max_deg);
  o.jaw_open_fraction = absl::GetFlag(FLAGS_jaw_open_fraction);
  return CalibrateHeadMarkers(head.mesh, head.rig, head.texture, o, report);
}

absl::StatusOr<fit::MarkerCalibration> CalibrationFlag(const TexturedHead& head) {
  const std::string v = absl::GetFlag(FLAGS_marker_calibration);
  if (v == "none") return fit::MarkerCalibration();
  if (v == "head") return Calibrate(head, HeadCalibrationOptions{}.renders, nullptr);
  std::ifstream in(v);
  if (!in) return absl::NotFoundError("--marker_calibration: cannot read " + v);
  std::stringstream ss;
  ss << in.rdbuf();
  return fit::MarkerCalibration::FromText(ss.str());
}

// In-process: render each random sample, detect afresh (no tracking), fit landmarks.
absl::Status Direct() {
  TexturedHead head;
  RETURN_IF_ERROR(head.LoadFromFlags());
  ASSIGN_OR_RETURN(fit::ExpressionFitter fitter, fit::ExpressionFitter::Create(head.mesh, head.rig));
  ASSIGN_OR_RETURN(motion::LandmarkReprojector reprojector,
                   motion::LandmarkReprojector::Create(head.mesh, head.rig));
  ASSIGN_OR_RETURN(auto model, face::FaceModel::Load(face::kDefaultShapePredictorPath));
  ASSIGN_OR_RETURN(face::FaceTemplate tmpl, face::LoadHeadFaceTemplate());
  ASSIGN_OR_RETURN(std::vector<motion::FrameSolve> frames,
                   RandomFrames(FramesFlag(60), absl::GetFlag(FLAGS_seed)));
  fit::ExpressionFitOptions fo;
  ASSIGN_OR_RETURN(fo.calibration, CalibrationFlag(head));
  RETURN_IF_ERROR(ApplyFitFlags(&fo));
  RETURN_IF_ERROR(fo.Validate());
  motion::Performance truth, solved;
  truth.fps = solved.fps = 25;
  double truth_reproj = 0, solve_reproj = 0;
  // Mean detected - projected-truth per landmark (image axes, / inter-ocular distance), with
  // the plain marker definitions: the detector's notion of each point against the rig's
  // marker, which a landmark solve can only absorb by moving pose or weights.
  std::vector<Eigen::Vector2d> bias(head::kNumLandmarks68, Eigen::Vector2d::Zero());
  json residuals_json = json::array();  // per frame: 68 x (x, y) / IOD, or null (no face)
  for (const motion::FrameSolve& t : frames) {
    motion::FrameSolve got;
    got.time_s = t.time_s;
    ASSIGN_OR_RETURN(cv::Mat frame, head.Render(t, kClipWidth, kClipHeight));
    face::FaceAnalyzer analyzer(model, tmpl);  // no track: every frame detected afresh
    ASSIGN_OR_RETURN(face::FrameAnalysis fa, analyzer.Analyze(frame, 0));
    if (fa.has_landmarks) {
      std::optional<Eigen::Isometry3d> start_pose;
      std::optional<Eigen::VectorXf> start_weights;
      if (absl::GetFlag(FLAGS_fit_start_at_truth)) {
        start_pose = CameraFromPose(t);
        start_weights = Eigen::VectorXf(motion::kNumWeights);
        for (int k = 0; k < motion::kNumWeights; ++k) (*start_weights)(k) = t.weights[k];
      }
      ASSIGN_OR_RETURN(fit::ExpressionFit fit, fitter.Fit(fa.landmarks, kClipWidth, kClipHeight, fo,
                                                          start_pose, start_weights));
      got.face_found = true;
      PoseFromCamera(fit.pose.camera.cam_from_world, &got);
      RETURN_IF_ERROR(motion::SetWeights(fit.weights, &got));
      // Detector vs the true head (the floor any landmark solve sits on) and vs the solve.
      ASSIGN_OR_RETURN(auto rt, reprojector.Evaluate(t, kClipWidth, kClipHeight, fo.rigid.fov_x_deg, fa.landmarks));
      ASSIGN_OR_RETURN(auto rs, reprojector.Evaluate(got, kClipWidth, kClipHeight, fo.rigid.fov_x_deg, fa.landmarks));
      truth_reproj += rt.rms_iod;
      solve_reproj += rs.rms_iod;
      json per_landmark = json::array();
      for (int l = 0; l < head::kNumLandmarks68; ++l) {
        bias[l] += rt.residual_px[l] / rt.iod_px;
        per_landmark.push_back({rt.residual_px[l].x() / rt.iod_px, rt.residual_px[l].y() / rt.iod_px});
      }
      residuals_json.push_back(std::move(per_landmark));
    } else {
      residuals_json.push_back(nullptr);
    }
    truth.frames.push_back(t);
    solved.frames.push_back(got);
  }
  ASSIGN_OR_RETURN(motion::TruthComparison c, motion::CompareToTruth(truth, solved));
  if (c.compared == 0) return absl::FailedPreconditionError("dlib found no face in any synthetic frame");
  if (const std::string dir = absl::GetFlag(FLAGS_out_dir); !dir.empty()) {
    ASSIGN_OR_RETURN(std::string tj, motion::WritePerformanceJson(truth));
    RETURN_IF_ERROR(WriteFile(dir + "/truth.json", tj));
    ASSIGN_OR_RETURN(std::string sj, motion::WritePerformanceJson(solved));
    RETURN_IF_ERROR(WriteFile(dir + "/solved.json", sj));
    RETURN_IF_ERROR(WriteFile(dir + "/truth_residuals.json", residuals_json.dump()));
  }
  json bias_json = json::array();
  for (const Eigen::Vector2d& b : bias) {
    bias_json.push_back({std::round(1e4 * b.x() / c.compared) / 1e4,
                         std::round(1e4 * b.y() / c.compared) / 1e4});
  }
  json r = {{"solver", "landmarks"},
            {"marker_calibration", absl::GetFlag(FLAGS_marker_calibration)},
            {"frames", frames.size()},
            {"detected", c.compared},
            {"pose_mae_deg", c.pose_mae_deg},
            {"pose_max_mean_abs_deg", c.pose_max_deg},
            {"jaw_open_mae", c.jaw_open_mae},
            {"jaw_open_bias", c.jaw_open_bias},
            {"truth_jaw_open_mean", c.truth_jaw_open_mean},
            {"blendshape_rmse", c.weights_rmse},
            {"reprojection_rms_iod_truth", truth_reproj / c.compared},
            {"reprojection_rms_iod_solve", solve_reproj / c.compared},
            {"truth_residual_mean_iod", bias_json},
            {"goals", {{"pose_mae_deg", 2.0}, {"jaw_open_mae", 0.05}}}};
  std::cout << r.dump(1) << "\n";
  return absl::OkStatus();
}

// Renders the head at random known parameters, detects with dlib and fits the marker
// calibration to the detections (what TrackMotion does for an avatar, services/motion
// head_calibration.h).
absl::Status CalibrateMarkersCmd() {
  const std::string out_path = absl::GetFlag(FLAGS_out);
  if (out_path.empty()) return absl::InvalidArgumentError("calibrate-markers needs --out=table.txt");
  TexturedHead head;
  RETURN_IF_ERROR(head.LoadFromFlags());
  fit::MarkerCalibrationReport rep;
  ASSIGN_OR_RETURN(fit::MarkerCalibration c, Calibrate(head, FramesFlag(200), &rep));
  std::ofstream out(out_path);
  out << "# motion_eval calibrate-markers --texture=" << absl::GetFlag(FLAGS_texture)
      << " --avatar_glb=" << absl::GetFlag(FLAGS_avatar_glb) << " --frames=" << FramesFlag(200)
      << " --seed=" << absl::GetFlag(FLAGS_seed) << "\n"
      << "# k constant(x y z) per_jaw_open(x y z) (metres, head frame) noise (fraction of IOD)\n"
      << c.ToText();
  if (!out.good()) return absl::InternalError("cannot write " + out_path);
  json r = {{"renders", rep.samples},
            {"used", rep.samples_used},
            {"rms_iod_before", rep.rms_iod_before},
            {"rms_iod_after", rep.rms_iod_after},
            {"table", out_path}};
  std::cout << r.dump(1) << "\n";
  return absl::OkStatus();
}

constexpr char kUsage[] =
    "usage: motion_eval make-clip|compare|still-clip|direct|calibrate-markers [flags] (see --help)";

absl::Status Run(const std::vector<char*>& args) {
  if (args.size() != 2) return absl::InvalidArgumentError(kUsage);
  const std::string cmd = args[1];
  if (cmd == "make-clip") return MakeClip();
  if (cmd == "compare") return Compare();
  if (cmd == "still-clip") return StillClip();
  if (cmd == "direct") return Direct();
  if (cmd == "calibrate-markers") return CalibrateMarkersCmd();
  return absl::InvalidArgumentError(absl::StrCat("unknown sub-command '", cmd, "'; ", kUsage));
}

}  // namespace
}  // namespace avatar

int main(int argc, char** argv) {
  const std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  const absl::Status st = avatar::Run(args);
  if (!st.ok()) {
    std::cerr << st << "\n";
    return st.code() == absl::StatusCode::kInvalidArgument ? 2 : 1;
  }
  return 0;
}
