#include "services/motion/head_calibration.h"

#include <random>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/face/face_analyzer.h"
#include "common/face/head_face_template.h"
#include "common/motion/performance.h"
#include "common/motion/random_rig_set.h"
#include "common/render/renderer.h"
#include "common/rig/arkit.h"
#include "common/texture/texture_image.h"
#include "common/util/status_macros.h"
#include "services/motion/motion_head.h"

namespace avatar {

absl::Status HeadCalibrationOptions::Validate() const {
  if (renders < 0) return absl::InvalidArgumentError("HeadCalibrationOptions.renders must be >= 0");
  RETURN_IF_ERROR(
      ValidateKnownFrameSampler("HeadCalibrationOptions", yaw_max_deg, jaw_open_fraction));
  if (width < 64 || height < 64) {
    return absl::InvalidArgumentError("HeadCalibrationOptions: renders must be >= 64x64");
  }
  return fit.Validate();
}

absl::Status ValidateKnownFrameSampler(absl::string_view owner, double yaw_max_deg,
                                       double jaw_open_fraction) {
  if (!(yaw_max_deg > 0 && yaw_max_deg <= 80)) {
    return absl::InvalidArgumentError(absl::StrCat(owner, ".yaw_max_deg must be in (0, 80]"));
  }
  if (!(jaw_open_fraction >= 0 && jaw_open_fraction <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat(owner, ".jaw_open_fraction must be in [0, 1]"));
  }
  return absl::OkStatus();
}

motion::FrameSolve FrameOfSample(const motion::RigSample& s) {
  motion::FrameSolve f;
  f.face_found = true;
  f.pitch_deg = s.pitch_deg;
  f.yaw_deg = s.yaw_deg;
  f.roll_deg = s.roll_deg;
  f.translation_m = Eigen::Vector3d(0.0, 0.0, -0.6);
  for (int i = 0; i < motion::kNumWeights; ++i) f.weights[i] = s.weights[i];
  return f;
}

absl::StatusOr<std::vector<motion::FrameSolve>> RandomKnownFrames(int count, uint64_t seed,
                                                                  double yaw_max_deg,
                                                                  double jaw_open_fraction) {
  if (!(jaw_open_fraction >= 0 && jaw_open_fraction <= 1)) {
    return absl::InvalidArgumentError("jaw_open_fraction must be in [0, 1]");
  }
  motion::RandomRigSetOptions so;
  so.count = count;
  so.seed = seed;
  so.yaw_max_deg = yaw_max_deg;
  so.yaw_sigma_deg = yaw_max_deg / 2;
  ASSIGN_OR_RETURN(std::vector<motion::RigSample> samples, motion::SampleRigParameters(so));
  std::mt19937_64 rng(seed + 2000);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<motion::FrameSolve> frames;
  for (size_t i = 0; i < samples.size(); ++i) {
    motion::FrameSolve f = FrameOfSample(samples[i]);
    if (unit(rng) < jaw_open_fraction) f.weights[rig::kJawOpen] = static_cast<float>(unit(rng));
    f.time_s = i / 25.0;
    frames.push_back(f);
  }
  return frames;
}

render::RenderOptions TexturedHeadRenderOptions() {
  render::RenderOptions ro;
  ro.background = Eigen::Vector3f(0.35f, 0.45f, 0.55f);
  ro.ambient = 0.6f;
  ro.diffuse = 0.4f;
  ro.output_segmentation = ro.output_uv = ro.output_depth = false;
  ro.output_normals = ro.output_triangle_ids = false;
  return ro;
}

absl::StatusOr<std::unique_ptr<TexturedHeadDetector>> TexturedHeadDetector::Create(
    const head::HeadMesh& mesh, const render::Texture& texture,
    std::shared_ptr<const face::FaceModel> model) {
  RETURN_IF_ERROR(texture.Validate());
  auto d = std::unique_ptr<TexturedHeadDetector>(new TexturedHeadDetector());
  if (model == nullptr) {
    ASSIGN_OR_RETURN(model, face::FaceModel::Load(face::kDefaultShapePredictorPath));
  }
  d->model_ = std::move(model);
  ASSIGN_OR_RETURN(d->template_, face::LoadHeadFaceTemplate());
  d->texture_ = &texture;
  d->mesh_.uvs = mesh.uvs;
  d->mesh_.triangles = mesh.triangles;
  return d;
}

absl::StatusOr<std::optional<TexturedHeadDetector::Detection>> TexturedHeadDetector::Detect(
    const Eigen::Matrix3Xf& positions, const render::Camera& camera) {
  mesh_.positions = positions;
  render::RenderOutputs out;
  RETURN_IF_ERROR(renderer_.Render(mesh_, camera, texture_, nullptr, TexturedHeadRenderOptions(),
                                   {}, &out));
  const cv::Mat bgr = texture::Bgr8FromRgb(out.color);
  face::FaceAnalyzerOptions ao;
  ao.crop_size_px = 64;
  face::FaceAnalyzer analyzer(model_, template_, ao);  // no track: each render detected afresh
  ASSIGN_OR_RETURN(face::FrameAnalysis fa, analyzer.Analyze(bgr, 0));
  if (!fa.has_landmarks) return std::nullopt;
  Detection d;
  d.landmarks = fa.landmarks;
  if (fa.crop.has_value()) d.image_from_crop = fa.crop->image_from_crop;
  return d;
}

absl::StatusOr<fit::MarkerCalibration> CalibrateHeadMarkers(
    const head::HeadMesh& mesh, const rig::Rig& rig, const render::Texture& texture,
    const HeadCalibrationOptions& options, fit::MarkerCalibrationReport* report,
    const CancelToken* cancel) {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(texture.Validate());
  if (rig.num_vertices() != mesh.num_vertices()) {
    return absl::InvalidArgumentError(absl::StrCat("rig (", rig.num_vertices(),
                                                   " vertices) does not match the mesh (",
                                                   mesh.num_vertices(), ")"));
  }
  std::vector<motion::FrameSolve> frames;
  if (options.renders > 0) {
    ASSIGN_OR_RETURN(frames, RandomKnownFrames(options.renders, options.seed, options.yaw_max_deg,
                                               options.jaw_open_fraction));
  }
  ASSIGN_OR_RETURN(std::unique_ptr<TexturedHeadDetector> detector,
                   TexturedHeadDetector::Create(mesh, texture));
  ASSIGN_OR_RETURN(fit::RigidFitContext context, fit::RigidFitContext::Create(mesh));
  const double fov = fit::RigidFitOptions{}.fov_x_deg;

  std::vector<fit::MarkerCalibrationSample> calib;
  Eigen::VectorXf w(motion::kNumWeights);
  for (const motion::FrameSolve& f : frames) {
    if (cancel != nullptr) RETURN_IF_ERROR(cancel->Check());
    for (int k = 0; k < motion::kNumWeights; ++k) w[k] = f.weights[k];
    fit::MarkerCalibrationSample cs;
    RETURN_IF_ERROR(rig::EvaluateRig(rig, w, &cs.positions));
    cs.camera = render::Camera::FromFov(options.width, options.height, fov, CameraFromPose(f));
    cs.jaw_open = w(rig::kJawOpen);
    ASSIGN_OR_RETURN(std::optional<TexturedHeadDetector::Detection> detected,
                     detector->Detect(cs.positions, cs.camera));
    if (!detected.has_value()) continue;
    cs.detected_px = detected->landmarks;
    calib.push_back(std::move(cs));
  }
  fit::MarkerCalibrationReport rep;
  if (calib.size() < 10) {
    rep.samples = options.renders;
    rep.samples_used = static_cast<int>(calib.size());
    if (report != nullptr) *report = rep;
    return absl::FailedPreconditionError(absl::StrCat(
        "dlib found the face in only ", calib.size(), " of ", options.renders,
        " renders of the head (needs 10): its texture may not show a face"));
  }
  auto c = fit::CalibrateMarkers(context, calib, options.fit, &rep);
  rep.samples = options.renders;  // renders, including those dlib found no face in
  if (report != nullptr) *report = rep;
  return c;
}

}  // namespace avatar
