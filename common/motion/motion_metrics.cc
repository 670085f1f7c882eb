#include "common/motion/motion_metrics.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/render/camera.h"
#include "common/rig/arkit.h"
#include "common/util/status_macros.h"

namespace avatar::motion {
namespace {

double MeanAbsAngleDiffDeg(const FrameSolve& a, const FrameSolve& b) {
  return (std::abs(a.pitch_deg - b.pitch_deg) + std::abs(a.yaw_deg - b.yaw_deg) +
          std::abs(a.roll_deg - b.roll_deg)) / 3.0;
}

double WeightsRms(const FrameSolve& a, const FrameSolve& b) {
  double s = 0;
  for (int i = 0; i < kNumWeights; ++i) {
    const double d = static_cast<double>(a.weights[i]) - b.weights[i];
    s += d * d;
  }
  return std::sqrt(s / kNumWeights);
}

}  // namespace

absl::StatusOr<TruthComparison> CompareToTruth(const Performance& truth,
                                               const Performance& solved) {
  RETURN_IF_ERROR(Annotate(truth.Validate(), "truth"));
  RETURN_IF_ERROR(Annotate(solved.Validate(), "solved"));
  if (truth.frames.size() != solved.frames.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "frame counts differ: truth has ", truth.frames.size(), ", the solve has ",
        solved.frames.size(), " (was the clip resampled? track it with every frame extracted)"));
  }
  TruthComparison c;
  c.frames = static_cast<int>(truth.frames.size());
  const double max_offset_s = 0.5 / truth.fps;
  const int jaw = static_cast<int>(rig::ArkitShape::kJawOpen);
  for (size_t i = 0; i < truth.frames.size(); ++i) {
    const FrameSolve& t = truth.frames[i];
    const FrameSolve& s = solved.frames[i];
    const double dt = std::abs(t.time_s - s.time_s);
    c.max_time_offset_s = std::max(c.max_time_offset_s, dt);
    if (dt > max_offset_s) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "frame %d: truth time %.4f s, solved time %.4f s (more than half a frame apart)",
          static_cast<int>(i), t.time_s, s.time_s));
    }
    if (t.face_found && !s.face_found) ++c.lost;
    if (!t.face_found && s.face_found) ++c.spurious;
    if (!t.face_found || !s.face_found) continue;
    ++c.compared;
    const double e = MeanAbsAngleDiffDeg(t, s);
    c.pose_mae_deg += e;
    c.pose_max_deg = std::max(c.pose_max_deg, e);
    c.pitch_mae_deg += std::abs(t.pitch_deg - s.pitch_deg);
    c.yaw_mae_deg += std::abs(t.yaw_deg - s.yaw_deg);
    c.roll_mae_deg += std::abs(t.roll_deg - s.roll_deg);
    c.jaw_open_mae += std::abs(static_cast<double>(t.weights[jaw]) - s.weights[jaw]);
    c.truth_jaw_open_mean += t.weights[jaw];
    c.jaw_open_bias += static_cast<double>(s.weights[jaw]) - t.weights[jaw];
    c.weights_rmse += WeightsRms(t, s);
  }
  if (c.compared > 0) {
    const double n = c.compared;
    c.pose_mae_deg /= n;
    c.pitch_mae_deg /= n;
    c.yaw_mae_deg /= n;
    c.roll_mae_deg /= n;
    c.jaw_open_mae /= n;
    c.truth_jaw_open_mean /= n;
    c.jaw_open_bias /= n;
    c.weights_rmse /= n;
  }
  return c;
}

absl::StatusOr<JitterStats> Jitter(const Performance& performance) {
  RETURN_IF_ERROR(performance.Validate());
  JitterStats j;
  for (size_t i = 1; i < performance.frames.size(); ++i) {
    const FrameSolve& a = performance.frames[i - 1];
    const FrameSolve& b = performance.frames[i];
    if (!a.face_found || !b.face_found) continue;
    ++j.pairs;
    j.weights_rms_change += WeightsRms(a, b);
    j.angle_change_deg += MeanAbsAngleDiffDeg(a, b);
    j.translation_change_m += (a.translation_m - b.translation_m).norm();
  }
  if (j.pairs > 0) {
    j.weights_rms_change /= j.pairs;
    j.angle_change_deg /= j.pairs;
    j.translation_change_m /= j.pairs;
  }
  return j;
}

absl::Status SwapFollowingMeter::Add(const render::ImageF& swap, const render::ImageF& render) {
  if (frames_ == 0 && !swap.empty()) {
    width_ = swap.width;
    height_ = swap.height;
    channels_ = swap.channels;
    const size_t m = swap.data.size();
    mean_swap_.assign(m, 0);
    m2_swap_.assign(m, 0);
    mean_render_.assign(m, 0);
    m2_render_.assign(m, 0);
  }
  for (const render::ImageF* im : {&swap, &render}) {
    if (im->empty() || im->width != width_ || im->height != height_ ||
        im->channels != channels_) {
      return absl::InvalidArgumentError(absl::StrCat(
          "MeasureSwapFollowing: frame ", frames_, " is ", im->width, "x", im->height, "x",
          im->channels, ", frame 0's swap ", width_, "x", height_, "x", channels_));
    }
  }
  ++frames_;
  const double inv = 1.0 / frames_;
  for (size_t i = 0; i < mean_swap_.size(); ++i) {
    const double s = swap.data[i], r = render.data[i];
    const double ds = s - mean_swap_[i], dr = r - mean_render_[i];
    mean_swap_[i] += ds * inv;
    mean_render_[i] += dr * inv;
    m2_swap_[i] += ds * (s - mean_swap_[i]);
    m2_render_[i] += dr * (r - mean_render_[i]);
    to_render_ += (s - r) * (s - r);
  }
  return absl::OkStatus();
}

absl::StatusOr<SwapFollowing> SwapFollowingMeter::Result() const {
  if (frames_ == 0) return absl::InvalidArgumentError("MeasureSwapFollowing: no frames");
  SwapFollowing out;
  out.frames = frames_;
  const size_t m = mean_swap_.size();
  double m2_swap_sum = 0;
  for (size_t i = 0; i < m; ++i) {
    out.swap_spread += std::sqrt(m2_swap_[i] / frames_) / static_cast<double>(m);
    out.render_spread += std::sqrt(m2_render_[i] / frames_) / static_cast<double>(m);
    m2_swap_sum += m2_swap_[i];
  }
  // Sum over frames of |swap - mean swap|^2 is the swaps' summed M2.
  const double pixels = static_cast<double>(frames_) * width_ * height_;
  out.swap_to_render_mse = to_render_ / pixels;
  out.swap_to_mean_swap_mse = m2_swap_sum / pixels;
  return out;
}

absl::StatusOr<SwapFollowing> MeasureSwapFollowing(const std::vector<render::ImageF>& swaps,
                                                   const std::vector<render::ImageF>& renders) {
  if (swaps.empty() || swaps.size() != renders.size()) {
    return absl::InvalidArgumentError(absl::StrCat("MeasureSwapFollowing: ", swaps.size(),
                                                   " swaps and ", renders.size(), " renders"));
  }
  SwapFollowingMeter meter;
  for (size_t f = 0; f < swaps.size(); ++f) RETURN_IF_ERROR(meter.Add(swaps[f], renders[f]));
  return meter.Result();
}

Eigen::Isometry3d CamFromHeadOfPose(const FrameSolve& f) {
  constexpr double kDegToRad = M_PI / 180.0;
  Eigen::Isometry3d parent_from_head = Eigen::Isometry3d::Identity();
  parent_from_head.linear() =
      (Eigen::AngleAxisd(f.yaw_deg * kDegToRad, Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(f.pitch_deg * kDegToRad, Eigen::Vector3d::UnitX()) *
       Eigen::AngleAxisd(f.roll_deg * kDegToRad, Eigen::Vector3d::UnitZ()))
          .toRotationMatrix();
  parent_from_head.translation() = f.translation_m;
  // The parent frame has +Y up and +Z toward the viewer; the camera has y down, z forward.
  Eigen::Isometry3d cam_from_parent = Eigen::Isometry3d::Identity();
  cam_from_parent.linear() = Eigen::Vector3d(1, -1, -1).asDiagonal();
  return cam_from_parent * parent_from_head;
}

absl::StatusOr<LandmarkReprojector> LandmarkReprojector::Create(const head::HeadMesh& mesh,
                                                                const rig::Rig& rig) {
  if (rig.num_vertices() != mesh.num_vertices()) {
    return absl::InvalidArgumentError(absl::StrCat("the rig has ", rig.num_vertices(),
                                                   " vertices, the mesh ", mesh.num_vertices()));
  }
  LandmarkReprojector r(mesh, rig);
  ASSIGN_OR_RETURN(r.jaw_rows_, head::BuildJawContourRows(mesh));
  return r;
}

absl::StatusOr<LandmarkReprojectionResult> LandmarkReprojector::Evaluate(
    const FrameSolve& frame, int width, int height, double fov_x_deg,
    const fit::Landmarks68& detected_px, const std::vector<int>& landmarks,
    const fit::MarkerCalibration* calibration) const {
  if (!frame.face_found) return absl::InvalidArgumentError("the frame has no face to reproject");
  RETURN_IF_ERROR(fit::CheckLandmarks(detected_px, width, height));
  if (!(fov_x_deg > 0 && fov_x_deg < 180)) {
    return absl::InvalidArgumentError(absl::StrCat("fov_x_deg must be in (0, 180), got ", fov_x_deg));
  }
  if (landmarks.empty()) return absl::InvalidArgumentError("no landmarks to reproject");
  for (int l : landmarks) {
    if (l < 0 || l >= head::kNumLandmarks68) {
      return absl::InvalidArgumentError(absl::StrCat("landmark index ", l, " is not in 0..67"));
    }
  }
  const double iod_px = fit::InterOcularPx(detected_px);
  if (!(iod_px >= 1.0)) {
    return absl::InvalidArgumentError("detected eye corners 36 and 45 are less than 1 px apart");
  }
  Eigen::VectorXf w(kNumWeights);
  for (int i = 0; i < kNumWeights; ++i) w[i] = frame.weights[i];
  Eigen::Matrix3Xf positions;
  RETURN_IF_ERROR(rig::EvaluateRig(*rig_, w, &positions));
  const render::Camera camera =
      render::Camera::FromFov(width, height, fov_x_deg, CamFromHeadOfPose(frame));
  const auto markers = fit::PickMarkers(jaw_rows_, positions, camera);
  const fit::MarkerOffsets68 offsets = calibration != nullptr
                                           ? calibration->OffsetsAt(w(rig::kJawOpen))
                                           : fit::ZeroMarkerOffsets();
  LandmarkReprojectionResult r;
  for (auto& d : r.residual_px) d.setZero();
  double sum_sq = 0;
  for (int l : landmarks) {
    const Eigen::Vector3d x_cam =
        camera.cam_from_world * (head::EvalSurfacePoint(positions, markers[l]) + offsets[l]);
    if (!(x_cam.z() > camera.near_m)) {
      return absl::InvalidArgumentError(
          absl::StrCat("landmark ", l, " is behind the camera for this pose (z = ", x_cam.z(), " m)"));
    }
    r.residual_px[l] = detected_px[l] - camera.ProjectCam(x_cam);
    sum_sq += r.residual_px[l].squaredNorm();
  }
  r.iod_px = iod_px;
  r.rms_px = std::sqrt(sum_sq / landmarks.size());
  r.rms_iod = r.rms_px / iod_px;
  return r;
}

absl::StatusOr<LandmarkReprojectionResult> LandmarkReprojection(
    const head::HeadMesh& mesh, const rig::Rig& rig, const FrameSolve& frame, int width,
    int height, double fov_x_deg, const fit::Landmarks68& detected_px) {
  ASSIGN_OR_RETURN(LandmarkReprojector r, LandmarkReprojector::Create(mesh, rig));
  return r.Evaluate(frame, width, height, fov_x_deg, detected_px);
}

}  // namespace avatar::motion
