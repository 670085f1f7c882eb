// The "geometry" stage: personalise the template head to the subject (METHOD.md §5.1).
#include <algorithm>
#include <cmath>

#include <nlohmann/json.hpp>

#include "absl/strings/str_format.h"
#include "common/head/template_head.h"
#include "common/util/status_macros.h"
#include "services/appearance/appearance_stages.h"
#include "services/appearance/avatar_head.h"
#include "services/stage/analysed_frames.h"
#include "services/stage/stage_io.h"

namespace avatar {
namespace {

// Near-neutral training frames spread over yaw: the least-expressive neutral_fraction,
// then an even pick over the yaw-sorted remainder.
std::vector<const AnalysedFrame*> PickNeutralFrames(const AnalysedFrameSet& set,
                                                    const GeometryStageOptions& o) {
  std::vector<const AnalysedFrame*> frames = set.Training();
  std::sort(frames.begin(), frames.end(), [](const AnalysedFrame* a, const AnalysedFrame* b) {
    return a->expression_norm < b->expression_norm;
  });
  const size_t eligible = std::max<size_t>(
      std::min<size_t>(frames.size(), 3),
      static_cast<size_t>(std::ceil(o.neutral_fraction * frames.size())));
  frames.resize(std::min(frames.size(), eligible));
  std::sort(frames.begin(), frames.end(), [](const AnalysedFrame* a, const AnalysedFrame* b) {
    return a->yaw_deg < b->yaw_deg;
  });
  if (static_cast<int>(frames.size()) <= o.max_frames) return frames;
  std::vector<const AnalysedFrame*> out;
  for (int k = 0; k < o.max_frames; ++k) out.push_back(frames[static_cast<size_t>(k) * frames.size() / o.max_frames]);
  return out;
}

}  // namespace

absl::StatusOr<StageResult> RunGeometryStage(const AppearanceStageOptions& options,
                                             const StageContext& ctx) {
  ASSIGN_OR_RETURN(std::string frames_key, ctx.Input("analyze.frames"));
  ASSIGN_OR_RETURN(AnalysedFrameSet set, ReadAnalysedFrames(ctx.store, frames_key));
  ASSIGN_OR_RETURN(head::HeadMesh mesh, head::LoadTemplateHead());
  const std::vector<const AnalysedFrame*> picked = PickNeutralFrames(set, options.geometry);
  std::vector<fit::FrameLandmarks> frames;
  for (const AnalysedFrame* f : picked) {
    fit::FrameLandmarks fl;
    fl.landmarks_px = f->landmarks;
    fl.width = f->width;
    fl.height = f->height;
    frames.push_back(fl);
  }
  if (static_cast<int>(frames.size()) < options.geometry.shape.min_frames) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "geometry needs >= %d near-neutral training frames; the video has %d",
        options.geometry.shape.min_frames, static_cast<int>(frames.size())));
  }
  ctx.Report(0.05, absl::StrFormat("fitting the head to %d near-neutral frames", static_cast<int>(frames.size())));
  auto progress = [&](double f, const std::string& m) { ctx.Report(0.05 + 0.9 * f, m); };
  ASSIGN_OR_RETURN(fit::ShapeFit fitted,
                   fit::FitShape(mesh, frames, options.geometry.shape, ctx.cancel, progress));
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string positions_key = ctx.output_prefix() + "head.bin";
  RETURN_IF_ERROR(ctx.store->Put(positions_key, SerializeHeadPositions(fitted.positions)).status());
  const fit::ShapeFitReport& r = fitted.report;
  nlohmann::json used = nlohmann::json::array();
  for (size_t i = 0; i < picked.size(); ++i) {
    if (fitted.frame_used[i]) used.push_back({{"id", picked[i]->id}, {"rms_iod", fitted.frames[i].rms_iod}});
  }
  const nlohmann::json report = {
      {"frames_in", r.frames_in},
      {"frames_used", r.frames_used},
      {"landmark_rms_iod_before", r.rms_iod_before},
      {"landmark_rms_iod_after", r.rms_iod_after},
      {"scale_xyz", {r.scale.x(), r.scale.y(), r.scale.z()}},
      {"mean_displacement_m", r.mean_displacement_m},
      {"max_displacement_m", r.max_displacement_m},
      {"max_field_m", r.max_field_m},
      {"frames", used}};
  const std::string report_key = ctx.output_prefix() + "report.json";
  RETURN_IF_ERROR(PutJson(ctx.store, report_key, report));
  StageResult result;
  result.outputs["positions"] = positions_key;
  result.outputs["report"] = report_key;
  result.AddArtifact("geometry/report.json", report_key, "application/json");
  ctx.Report(1.0, absl::StrFormat("landmark error %.2f%% -> %.2f%% of the eye distance over %d frames",
                                  100 * r.rms_iod_before, 100 * r.rms_iod_after, r.frames_used));
  return result;
}

}  // namespace avatar
