#include "services/motion/regress_data.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "common/face/aligned_crop.h"
#include "common/face/head_face_template.h"
#include "common/face/pose_fit.h"
#include "common/render/camera.h"
#include "common/rig/arkit.h"
#include "common/util/status_macros.h"
#include "services/motion/motion_head.h"
#include "services/stage/stage_io.h"

namespace avatar {

namespace {

// One stream: the chain over all of `crops`, batch by batch, on the calling thread.
absl::StatusOr<regress::Embeddings> EmbedOneStream(const deepfake::DeepfakeModel& model,
                                                   const std::vector<cv::Mat>& crops,
                                                   int batch_size, bool both) {
  const int d = model.options().latent_dim;
  ASSIGN_OR_RETURN(deepfake::Latents first, model.Encode(crops, batch_size));
  ASSIGN_OR_RETURN(std::vector<cv::Mat> seg, model.DecodeB(first, batch_size));
  ASSIGN_OR_RETURN(deepfake::Latents second, model.Encode(seg, batch_size));
  if (!both) return regress::Embeddings(second);
  regress::Embeddings e(second.rows(), 2 * d);
  e.leftCols(d) = second;
  e.rightCols(d) = first;
  return e;
}

}  // namespace

absl::StatusOr<regress::Embeddings> SegmentationEmbeddings(const deepfake::DeepfakeModel& model,
                                                           const std::vector<cv::Mat>& crops,
                                                           int batch_size, EmbeddingKind kind,
                                                           int streams) {
  if (batch_size < 1 || streams < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the chain needs batch_size and streams >= 1, got ", batch_size, " and ", streams));
  }
  const int d = model.options().latent_dim;
  const bool both = kind == EmbeddingKind::kSwapAndInput;
  const int n = static_cast<int>(crops.size());
  if (n == 0) return regress::Embeddings(0, both ? 2 * d : d);
  const int batches = (n + batch_size - 1) / batch_size;
  streams = std::min(streams, batches);
  if (streams == 1) return EmbedOneStream(model, crops, batch_size, both);
  // Each stream takes the next batch until none is left; rows are disjoint per batch.
  regress::Embeddings out(n, both ? 2 * d : d);
  std::atomic<int> next{0};
  absl::Mutex mu;
  absl::Status failed;
  auto work = [&] {
    for (int b = next.fetch_add(1); b < batches; b = next.fetch_add(1)) {
      const int begin = b * batch_size, end = std::min(n, begin + batch_size);
      const std::vector<cv::Mat> batch(crops.begin() + begin, crops.begin() + end);
      absl::StatusOr<regress::Embeddings> e = EmbedOneStream(model, batch, batch_size, both);
      if (!e.ok()) {
        absl::MutexLock lock(&mu);
        if (failed.ok()) failed = e.status();
        next.store(batches);
        return;
      }
      out.middleRows(begin, end - begin) = *e;
    }
  };
  std::vector<std::thread> others;
  for (int k = 1; k < streams; ++k) others.emplace_back(work);
  work();
  for (std::thread& t : others) t.join();
  if (!failed.ok()) return failed;
  return out;
}

int ChainStreams(int streams) {
  if (streams > 0) return streams;
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

int ChainModelThreads(int streams) { return ChainStreams(streams) > 1 ? 1 : 0; }

absl::StatusOr<EmbeddingKind> EmbeddingKindOf(int regressor_embedding_dim,
                                              const deepfake::DeepfakeModel& model) {
  const int d = model.options().latent_dim;
  if (regressor_embedding_dim == d) return EmbeddingKind::kSwap;
  if (regressor_embedding_dim == 2 * d) return EmbeddingKind::kSwapAndInput;
  return absl::FailedPreconditionError(
      absl::StrCat("the regressor reads ", regressor_embedding_dim,
                   "-wide embeddings; this deepfake's latent is ", d, " wide"));
}

regress::NormalizedLandmarks CropLandmarks(const face::Landmarks2d& image_px,
                                           const face::Similarity2d& image_from_crop,
                                           int crop_px) {
  const face::Landmarks2d c = face::LandmarksInCrop(image_px, image_from_crop);
  regress::NormalizedLandmarks out;
  for (int k = 0; k < regress::kNumLandmarks; ++k) {
    out(k, 0) = static_cast<float>((c[k].x() + 0.5) / crop_px);
    out(k, 1) = static_cast<float>((c[k].y() + 0.5) / crop_px);
  }
  return out;
}

Eigen::Matrix3d CropRotation(const face::Similarity2d& image_from_crop) {
  const face::Similarity2d crop_from_image = face::Invert(image_from_crop);
  const Eigen::Matrix2d a = crop_from_image.leftCols<2>();
  const double s = std::sqrt(std::abs(a.determinant()));
  Eigen::Matrix3d r3 = Eigen::Matrix3d::Identity();
  if (s > 0) r3.topLeftCorner<2, 2>() = a / s;
  return r3;
}

void CropPose(const Eigen::Matrix3d& cam_from_head, const face::Similarity2d& image_from_crop,
              double* pitch_deg, double* yaw_deg, double* roll_deg) {
  Eigen::Isometry3d crop_cam_from_head = Eigen::Isometry3d::Identity();
  crop_cam_from_head.linear() = CropRotation(image_from_crop) * cam_from_head;
  motion::FrameSolve f;
  PoseFromCamera(crop_cam_from_head, &f);
  *pitch_deg = f.pitch_deg;
  *yaw_deg = f.yaw_deg;
  *roll_deg = f.roll_deg;
}

absl::StatusOr<AlignedSynthetic> AlignSynthetic(const cv::Mat& image_bgr,
                                                const std::vector<render::ProjectedLandmark>& landmarks,
                                                const Eigen::Matrix3d& cam_from_head,
                                                const Eigen::VectorXf& weights,
                                                const face::FaceTemplate& tmpl, int crop_px,
                                                const face::Landmarks2d* label_px) {
  if (landmarks.size() != face::kNumLandmarks) {
    return absl::DataLossError(absl::StrCat("synthetic sample has ", landmarks.size(),
                                            " landmarks, not 68"));
  }
  face::Landmarks2d lm;
  for (int k = 0; k < face::kNumLandmarks; ++k) lm[k] = landmarks[k].pixel.cast<double>();
  face::CropOptions co;
  co.size_px = crop_px;
  ASSIGN_OR_RETURN(face::AlignedCrop crop, face::MakeAlignedCrop(image_bgr, lm, tmpl, co));
  AlignedSynthetic out;
  out.crop = crop.image;
  CropPose(cam_from_head, crop.image_from_crop, &out.label.pitch_deg, &out.label.yaw_deg,
           &out.label.roll_deg);
  out.label.weights = weights;
  out.label.landmarks =
      CropLandmarks(label_px != nullptr ? *label_px : lm, crop.image_from_crop, crop_px);
  return out;
}

face::Landmarks2d CalibratedLandmarks(const motion::SegSampleInfo& sample,
                                      const fit::MarkerCalibration& calibration) {
  face::Landmarks2d out;
  const bool have_head = sample.landmarks_head.size() == face::kNumLandmarks;
  if (calibration.IsZero() || !have_head) {
    for (int k = 0; k < face::kNumLandmarks && k < static_cast<int>(sample.landmarks.size()); ++k) {
      out[k] = sample.landmarks[k].pixel.cast<double>();
    }
    return out;
  }
  const Eigen::VectorXf& w = sample.params.weights;
  const double jaw_open = w.size() > rig::kJawOpen ? w(rig::kJawOpen) : 0.0;
  const fit::MarkerOffsets68 offsets = calibration.OffsetsAt(jaw_open);
  for (int k = 0; k < face::kNumLandmarks; ++k) {
    const Eigen::Vector3d x =
        sample.camera.cam_from_world * (sample.landmarks_head[k].cast<double>() + offsets[k]);
    out[k] = x.z() > 0 ? sample.camera.ProjectCam(x) : sample.landmarks[k].pixel.cast<double>();
  }
  return out;
}

absl::StatusOr<std::vector<AlignedSynthetic>> AlignSegSet(
    ObjectStore* store, const motion::SegSetDataset& dataset, int crop_px,
    const CancelToken* cancel, const fit::MarkerCalibration* label_calibration) {
  const bool calibrate = label_calibration != nullptr && !label_calibration->IsZero();
  ASSIGN_OR_RETURN(face::FaceTemplate tmpl, face::LoadHeadFaceTemplate());
  std::vector<AlignedSynthetic> out;
  for (const motion::SegSampleInfo& s : dataset.samples) {
    if (cancel != nullptr) RETURN_IF_ERROR(cancel->Check());
    ASSIGN_OR_RETURN(cv::Mat img, GetImage(store, s.segmentation_key));
    face::Landmarks2d label;
    if (calibrate) label = CalibratedLandmarks(s, *label_calibration);
    auto a = AlignSynthetic(img, s.landmarks, s.camera.cam_from_world.linear(), s.params.weights,
                            tmpl, crop_px, calibrate ? &label : nullptr);
    if (!a.ok()) return Annotate(a.status(), absl::StrCat("synthetic sample ", s.params.index));
    out.push_back(*std::move(a));
  }
  return out;
}

PredictionToFrame::PredictionToFrame(const head::HeadMesh& mesh, const rig::Rig& rig,
                                     double fov_x_deg)
    : mesh_(&mesh), rig_(&rig), fov_x_deg_(fov_x_deg) {}

absl::StatusOr<PredictionToFrame> PredictionToFrame::Create(
    const head::HeadMesh& mesh, const rig::Rig& rig, double fov_x_deg,
    const fit::MarkerCalibration& calibration) {
  if (!(fov_x_deg > 1 && fov_x_deg < 179)) {
    return absl::InvalidArgumentError(absl::StrCat("fov_x_deg ", fov_x_deg, " not in (1, 179)"));
  }
  PredictionToFrame p(mesh, rig, fov_x_deg);
  ASSIGN_OR_RETURN(p.context_, fit::RigidFitContext::Create(mesh));
  p.calibration_ = calibration;
  return p;
}

namespace {

// Least-squares t with x_cam = R X + t projecting onto the pixels (the algebraic,
// linear form of the perspective equations: fx x - (u - cx) z = 0 per point).
Eigen::Vector3d SolveTranslation(const render::Camera& cam, const Eigen::Matrix3d& r,
                                 const std::vector<Eigen::Vector3d>& points,
                                 const std::vector<Eigen::Vector2d>& pixels) {
  Eigen::MatrixXd a(2 * points.size(), 3);
  Eigen::VectorXd b(2 * points.size());
  for (size_t k = 0; k < points.size(); ++k) {
    const Eigen::Vector3d rx = r * points[k];
    const double du = pixels[k].x() - cam.cx, dv = pixels[k].y() - cam.cy;
    a.row(2 * k) << cam.fx, 0, -du;
    b(2 * k) = du * rx.z() - cam.fx * rx.x();
    a.row(2 * k + 1) << 0, cam.fy, -dv;
    b(2 * k + 1) = dv * rx.z() - cam.fy * rx.y();
  }
  return a.colPivHouseholderQr().solve(b);
}

}  // namespace

absl::Status PredictionToFrame::Convert(const regress::Prediction& prediction,
                                        const face::Similarity2d& image_from_crop, int crop_px,
                                        int width, int height, motion::FrameSolve* out) const {
  if (width <= 0 || height <= 0 || crop_px <= 0) {
    return absl::InvalidArgumentError("image and crop sizes must be positive");
  }
  if (prediction.weights.size() != regress::kNumControls) {
    return absl::InvalidArgumentError(absl::StrCat("prediction has ", prediction.weights.size(),
                                                   " weights; need ", regress::kNumControls));
  }
  // Rotation seen by the crop camera -> the frame camera's rotation (before the ray term).
  motion::FrameSolve crop_pose;
  crop_pose.pitch_deg = prediction.pitch_deg;
  crop_pose.yaw_deg = prediction.yaw_deg;
  crop_pose.roll_deg = prediction.roll_deg;
  const Eigen::Matrix3d crop_cam_from_head = CameraFromPose(crop_pose).linear();
  const Eigen::Matrix3d apparent = CropRotation(image_from_crop).transpose() * crop_cam_from_head;

  Eigen::Matrix3Xf posed;
  RETURN_IF_ERROR(rig::EvaluateRig(*rig_, prediction.weights, &posed));
  const fit::MarkerOffsets68 offsets = calibration_.OffsetsAt(prediction.weights(rig::kJawOpen));
  // The predicted landmarks in frame pixels (only the expression-stable rigid set).
  std::vector<Eigen::Vector2d> pixels;
  const std::vector<int> rigid = fit::RigidLandmarks();
  for (int k : rigid) {
    const Eigen::Vector2d c(prediction.landmarks(k, 0) * crop_px - 0.5,
                            prediction.landmarks(k, 1) * crop_px - 0.5);
    pixels.push_back(image_from_crop.leftCols<2>() * c + image_from_crop.col(2));
  }
  render::Camera cam = render::Camera::FromFov(width, height, fov_x_deg_, Eigen::Isometry3d::Identity());
  Eigen::Matrix3d r = apparent;
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  // Passes: the head's appearance in a crop is its rotation relative to the ray through
  // it, so once t is known the rotation is turned by the ray's angle off the optical axis.
  constexpr int kPasses = 5;
  for (int pass = 0; pass < kPasses; ++pass) {
    cam.cam_from_world.linear() = r;
    cam.cam_from_world.translation() = t;
    const auto markers = fit::PickMarkers(context_.jaw_rows, posed, cam);
    std::vector<Eigen::Vector3d> points;
    for (int k : rigid) {
      Eigen::Vector3d x = Eigen::Vector3d::Zero();
      for (int j = 0; j < 3; ++j) {
        x += markers[k].weight[j] * posed.col(markers[k].vertex[j]).cast<double>();
      }
      points.push_back(x + offsets[k]);
    }
    t = SolveTranslation(cam, r, points, pixels);
    if (!t.allFinite() || t.z() <= 0) {
      return absl::InternalError("the regressor's landmarks give no head position in front of the camera");
    }
    if (pass + 1 < kPasses) {  // the last t is solved under the final rotation
      r = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), t.normalized())
              .toRotationMatrix() * apparent;
    }
  }
  Eigen::Isometry3d cam_from_head = Eigen::Isometry3d::Identity();
  cam_from_head.linear() = r;
  cam_from_head.translation() = t;
  out->face_found = true;
  PoseFromCamera(cam_from_head, out);
  return motion::SetWeights(prediction.weights, out);
}

}  // namespace avatar
