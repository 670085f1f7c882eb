// Speed of the landmark fits: FitRigidPose per frame (synthetic views, yaw ±50°) and
// FitShape on 50 frames.
#include <vector>

#include <benchmark/benchmark.h>

#include "common/fit/expression_fit.h"
#include "common/fit/rigid_fit.h"
#include "common/fit/shape_fit.h"
#include "common/fit/synthetic_scene.h"
#include "common/head/template_head.h"
#include "common/rig/rig.h"

namespace avatar::fit {
namespace {

const head::HeadMesh& Mesh() {
  static const head::HeadMesh* mesh = new head::HeadMesh(*head::LoadTemplateHead());
  return *mesh;
}

void RigidBench(benchmark::State& state, const RigidFitOptions& options) {
  const head::HeadMesh& mesh = Mesh();
  const Eigen::Matrix3Xf truth = testing::GroundTruthShape(mesh);
  const auto views = testing::MakeViews(mesh, truth, 32, 50.0, 1.0, 7);
  const RigidFitContext context = *RigidFitContext::Create(mesh);
  size_t i = 0;
  for (auto _ : state) {
    const auto& v = views[i++ % views.size()];
    auto fit = FitRigidPose(context, mesh, truth, v.landmarks_px, 640, 480, options);
    benchmark::DoNotOptimize(fit);
  }
}

// Default subset: 31 brow/eye/nose points, no jaw.
void BM_FitRigidPose(benchmark::State& state) { RigidBench(state, {}); }
BENCHMARK(BM_FitRigidPose)->Unit(benchmark::kMicrosecond);

// 60 points with the sliding jaw re-picked every 2 iterations (the shape fit's setting).
void BM_FitRigidPoseWithJaw(benchmark::State& state) {
  RigidFitOptions options;
  options.landmarks = AllButInnerLips();
  RigidBench(state, options);
}
BENCHMARK(BM_FitRigidPoseWithJaw)->Unit(benchmark::kMicrosecond);

void BM_FitShape50Frames(benchmark::State& state) {
  const head::HeadMesh& mesh = Mesh();
  const auto frames = testing::ToFrames(
      testing::MakeViews(mesh, testing::GroundTruthShape(mesh), 50, 50.0, 1.0, 3));
  for (auto _ : state) {
    auto fit = FitShape(mesh, frames);
    if (!fit.ok()) state.SkipWithError(std::string(fit.status().message()).c_str());
    benchmark::DoNotOptimize(fit);
  }
}
BENCHMARK(BM_FitShape50Frames)->Unit(benchmark::kMillisecond);

// One frame of landmark expression capture (52 ARKit weights + pose), cold start; the
// argument is ExpressionFitOptions::joint_pose (0: pose and weights alternate).
void BM_FitExpression(benchmark::State& state) {
  const head::HeadMesh& mesh = Mesh();
  const rig::Rig rig = *rig::BuildArkitRig(mesh);
  const ExpressionFitter fitter = *ExpressionFitter::Create(mesh, rig);
  Eigen::VectorXf w = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
  w(rig::kJawOpen) = 0.4f;
  w(rig::kMouthSmileLeft) = 0.5f;
  Eigen::Matrix3Xf s;
  (void)rig::EvaluateRig(rig, w, &s);
  const auto views = testing::MakeViews(mesh, s, 16, 40.0, 0.5, 5);
  ExpressionFitOptions options;
  options.joint_pose = state.range(0) != 0;
  size_t i = 0;
  for (auto _ : state) {
    auto fit = fitter.Fit(views[i++ % views.size()].landmarks_px, 640, 480, options);
    benchmark::DoNotOptimize(fit);
  }
}
BENCHMARK(BM_FitExpression)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace avatar::fit

BENCHMARK_MAIN();
