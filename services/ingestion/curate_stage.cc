#include "services/ingestion/curate_stage.h"

#include <cmath>
#include <map>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/curation/tree_io.h"
#include "common/face/features.h"
#include "common/face/head_face_template.h"
#include "common/face/pose_fit.h"
#include "common/render/turntable_dataset.h"
#include "common/util/status_macros.h"
#include "services/stage/analysed_frames.h"
#include "services/stage/stage_io.h"

namespace avatar {
namespace {

using nlohmann::json;

json LandmarksJson(const std::array<Eigen::Vector2d, 68>& lm) {
  json a = json::array();
  for (const auto& p : lm) a.push_back({p.x(), p.y()});
  return a;
}

absl::Status WriteContactSheet(ObjectStore* store, const std::string& key,
                               const std::vector<const AnalysedFrame*>& frames, int max_tiles) {
  const int n = std::min<int>(frames.size(), max_tiles);
  const int cols = std::max(1, static_cast<int>(std::ceil(std::sqrt(n))));
  const int rows = (n + cols - 1) / cols;
  constexpr int kCell = 96;
  cv::Mat sheet(std::max(1, rows) * kCell, cols * kCell, CV_8UC3, cv::Scalar(32, 32, 32));
  for (int i = 0; i < n; ++i) {
    const AnalysedFrame& f = *frames[i];
    ASSIGN_OR_RETURN(cv::Mat crop, GetImage(store, f.crop_key));
    cv::Mat tile;
    cv::resize(crop, tile, cv::Size(kCell, kCell), 0, 0, cv::INTER_AREA);
    // Landmarks into the tile: invert image_from_crop, then scale to the tile.
    const Eigen::Matrix2d a = f.image_from_crop.leftCols<2>();
    const Eigen::Matrix2d inv = a.inverse();
    const double s = static_cast<double>(kCell) / crop.cols;
    for (const auto& p : f.landmarks) {
      const Eigen::Vector2d q = inv * (p - f.image_from_crop.col(2)) * s;
      cv::circle(tile, cv::Point2d(q.x(), q.y()), 1, cv::Scalar(0, 255, 0), cv::FILLED, cv::LINE_AA);
    }
    cv::putText(tile, absl::StrFormat("%.0f/%.0f", f.pitch_deg, f.yaw_deg), cv::Point(2, kCell - 4),
                cv::FONT_HERSHEY_SIMPLEX, 0.3, cv::Scalar(255, 255, 255), 1);
    tile.copyTo(sheet(cv::Rect((i % cols) * kCell, (i / cols) * kCell, kCell, kCell)));
  }
  return PutPng(store, key, sheet);
}

}  // namespace

absl::StatusOr<StageResult> RunCurateStage(const CurateStageOptions& options,
                                           const StageContext& ctx) {
  ASSIGN_OR_RETURN(std::string frames_key, ctx.Input("analyze.frames"));
  ASSIGN_OR_RETURN(std::string tree_key, ctx.Input("analyze.tree"));
  ASSIGN_OR_RETURN(std::string turntable_prefix, ctx.Input("turntable.dataset"));
  ASSIGN_OR_RETURN(AnalysedFrameSet set, ReadAnalysedFrames(ctx.store, frames_key));
  ASSIGN_OR_RETURN(curation::HierarchicalTree tree, curation::LoadTree(*ctx.store, tree_key));
  ASSIGN_OR_RETURN(render::TurntableDataset renders,
                   render::ReadTurntableManifest(ctx.store, turntable_prefix));
  ASSIGN_OR_RETURN(face::FaceTemplate tmpl, face::LoadHeadFaceTemplate());
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string& out = ctx.output_prefix();

  // One query per render: its pose and expression read from its projected landmarks with
  // the same f_pose / f_expression as real frames (so any offset between the template's
  // "frontal" and a real frontal face cancels). Lighting is not matched (variety).
  std::vector<std::vector<Eigen::VectorXf>> queries;
  for (const render::TurntableSampleInfo& s : renders.samples) {
    if (s.landmarks.size() != face::kNumLandmarks) {
      return absl::DataLossError(absl::StrCat("turntable sample ", s.index, " lacks 68 landmarks"));
    }
    face::Landmarks2d lm;
    for (int i = 0; i < face::kNumLandmarks; ++i) lm[i] = s.landmarks[i].pixel.cast<double>();
    ASSIGN_OR_RETURN(face::PoseFitResult pose, face::FitPose(lm, tmpl));
    ASSIGN_OR_RETURN(std::vector<float> expr, face::ComputeExpression(lm, tmpl));
    Eigen::VectorXf p(2);
    p << static_cast<float>(pose.pitch_deg), static_cast<float>(pose.yaw_deg);
    queries.push_back({p, Eigen::VectorXf(), Eigen::Map<Eigen::VectorXf>(expr.data(), expr.size())});
  }
  ctx.Report(0.2, absl::StrCat(queries.size(), " render queries"));
  ASSIGN_OR_RETURN(curation::TurntableResult matched,
                   curation::MatchTurntable(tree, queries, options.matching));

  json dataset = {{"version", 2},
                  {"crop_px", set.crop_px},
                  {"template", set.template_name},
                  {"frames", frames_key},
                  {"tree", tree_key},
                  {"renders", turntable_prefix},
                  {"below_target", matched.below_target},
                  {"note", matched.note},
                  {"items", json::array()}};
  std::vector<const AnalysedFrame*> picked;
  for (const auto& m : matched.matches) {
    ASSIGN_OR_RETURN(const AnalysedFrame* f, set.Find(tree.ids()[m.item]));
    const auto& T = f->image_from_crop;
    dataset["items"].push_back(
        {{"id", f->id},
         {"video", f->video},
         {"frame", f->frame},
         {"frame_key", f->frame_key},
         {"crop_key", f->crop_key},
         {"image_from_crop", {T(0, 0), T(0, 1), T(0, 2), T(1, 0), T(1, 1), T(1, 2)}},
         {"landmarks", LandmarksJson(f->landmarks)},
         {"pitch_deg", f->pitch_deg},
         {"yaw_deg", f->yaw_deg},
         {"expression", f->expression},
         {"query", m.query},
         {"render", renders.samples[m.query].index},
         {"rank", m.rank}});
    picked.push_back(f);
  }
  const std::string dataset_key = out + "curated.json";
  RETURN_IF_ERROR(PutJson(ctx.store, dataset_key, dataset));
  const std::string sheet_key = out + "contact_sheet.png";
  RETURN_IF_ERROR(WriteContactSheet(ctx.store, sheet_key, picked, options.contact_sheet_max));

  StageResult result;
  result.outputs["dataset"] = dataset_key;
  result.outputs["contact_sheet"] = sheet_key;
  result.AddArtifact("curate/curated.json", dataset_key, "application/json");
  result.AddArtifact("curate/contact_sheet.png", sheet_key, "image/png");
  ctx.Report(1.0, absl::StrCat(picked.size(), " curated images for ", queries.size(),
                               " renders from ", set.Training().size(), " training frames"));
  return result;
}

}  // namespace avatar
