// motion_eval: synthetic ground truth for motion capture (issue #7 evaluation). Renders the
// rig with a face texture (e.g. a CreateAvatar job's texture/texture.png) at known head pose
// and ARKit weights (the random sparse rig set's sampler), runs the real pipeline on each
// frame (dlib detection + 68 landmarks, then the solver) and reports pose MAE, jawOpen MAE
// and the blendshape RMSE. Solver: landmarks (the only one in this build).
//
//   motion_eval --texture=texture.png [--frames=60] [--yaw_max_deg=40] [--seed=1]
#include <cmath>
#include <cstdio>
#include <iostream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "common/face/face_analyzer.h"
#include "common/face/head_face_template.h"
#include "common/fit/expression_fit.h"
#include "common/head/template_head.h"
#include "common/motion/random_rig_set.h"
#include "common/render/renderer.h"
#include "common/rig/arkit.h"
#include "common/texture/texture_image.h"
#include "common/util/status_macros.h"
#include "services/motion/motion_head.h"

ABSL_FLAG(std::string, texture, "", "face texture PNG in the head's UV atlas (required)");
ABSL_FLAG(int, frames, 60, "synthetic frames");
ABSL_FLAG(double, yaw_max_deg, 40, "largest |yaw| sampled (dlib's detector is frontal)");
ABSL_FLAG(int, seed, 1, "sampler seed");

namespace avatar {
namespace {

absl::Status Run() {
  cv::Mat tex = cv::imread(absl::GetFlag(FLAGS_texture), cv::IMREAD_COLOR);
  if (tex.empty()) return absl::InvalidArgumentError("--texture: cannot read a PNG");
  ASSIGN_OR_RETURN(render::Texture texture, texture::TextureFromBgr8(tex));
  ASSIGN_OR_RETURN(head::HeadMesh mesh, head::LoadTemplateHead());
  ASSIGN_OR_RETURN(rig::Rig rig, rig::BuildArkitRig(mesh));
  ASSIGN_OR_RETURN(fit::ExpressionFitter fitter, fit::ExpressionFitter::Create(mesh, rig));
  ASSIGN_OR_RETURN(auto model, face::FaceModel::Load(face::kDefaultShapePredictorPath));
  ASSIGN_OR_RETURN(face::FaceTemplate tmpl, face::LoadHeadFaceTemplate());

  motion::RandomRigSetOptions so;
  so.count = absl::GetFlag(FLAGS_frames);
  so.seed = absl::GetFlag(FLAGS_seed);
  so.yaw_max_deg = absl::GetFlag(FLAGS_yaw_max_deg);
  so.yaw_sigma_deg = so.yaw_max_deg / 2;
  ASSIGN_OR_RETURN(std::vector<motion::RigSample> samples, motion::SampleRigParameters(so));

  render::Renderer renderer;
  render::RenderMesh rm;
  rm.uvs = mesh.uvs;
  rm.triangles = mesh.triangles;
  render::RenderOptions ro;
  ro.background = Eigen::Vector3f(0.35f, 0.45f, 0.55f);
  ro.ambient = 0.6f;
  ro.diffuse = 0.4f;
  fit::ExpressionFitOptions fo;
  Eigen::Matrix3Xf posed;
  int detected = 0;
  double pose_err = 0, jaw_err = 0, rmse = 0, max_pose_err = 0;
  const int jaw = static_cast<int>(rig::ArkitShape::kJawOpen);
  for (const motion::RigSample& s : samples) {
    motion::FrameSolve truth;
    truth.pitch_deg = s.pitch_deg;
    truth.yaw_deg = s.yaw_deg;
    truth.roll_deg = s.roll_deg;
    truth.translation_m = Eigen::Vector3d(0.0, 0.0, -0.6);
    const render::Camera cam = render::Camera::FromFov(640, 480, fo.rigid.fov_x_deg, CameraFromPose(truth));
    RETURN_IF_ERROR(rig::EvaluateRig(rig, s.weights, &posed));
    rm.positions = posed;
    render::RenderOutputs out;
    RETURN_IF_ERROR(renderer.Render(rm, cam, &texture, nullptr, ro, {}, &out));
    const cv::Mat frame = texture::Bgr8FromRgb(out.color);
    face::FaceAnalyzer analyzer(model, tmpl);  // no track: every frame detected afresh
    ASSIGN_OR_RETURN(face::FrameAnalysis fa, analyzer.Analyze(frame, 0));
    if (!fa.has_landmarks) continue;
    ++detected;
    ASSIGN_OR_RETURN(fit::ExpressionFit fit, fitter.Fit(fa.landmarks, 640, 480, fo));
    motion::FrameSolve got;
    PoseFromCamera(fit.pose.camera.cam_from_world, &got);
    const double e = (std::abs(got.pitch_deg - truth.pitch_deg) + std::abs(got.yaw_deg - truth.yaw_deg) +
                      std::abs(got.roll_deg - truth.roll_deg)) / 3;
    pose_err += e;
    max_pose_err = std::max(max_pose_err, e);
    jaw_err += std::abs(fit.weights[jaw] - s.weights[jaw]);
    rmse += std::sqrt((fit.weights - s.weights).squaredNorm() / s.weights.size());
  }
  if (detected == 0) return absl::FailedPreconditionError("dlib found no face in any synthetic frame");
  nlohmann::json r = {{"solver", "landmarks"},
                      {"frames", samples.size()},
                      {"detected", detected},
                      {"pose_mae_deg", pose_err / detected},
                      {"pose_max_mean_abs_deg", max_pose_err},
                      {"jaw_open_mae", jaw_err / detected},
                      {"blendshape_rmse", rmse / detected},
                      {"goals", {{"pose_mae_deg", 2.0}, {"jaw_open_mae", 0.05}}}};
  std::cout << r.dump(1) << "\n";
  return absl::OkStatus();
}

}  // namespace
}  // namespace avatar

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  absl::Status st = avatar::Run();
  if (!st.ok()) {
    std::cerr << st << "\n";
    return 1;
  }
  return 0;
}
