#include "services/ingestion/curate_stage.h"

#include <map>

#include <Eigen/Dense>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/curation/tree_io.h"
#include "common/face/features.h"
#include "common/face/face_template.h"
#include "common/face/head_face_template.h"
#include "common/media/frame_manifest.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

using nlohmann::json;

absl::Status PutPng(ObjectStore* store, const std::string& key, const cv::Mat& image) {
  std::vector<uchar> png;
  try {
    if (!cv::imencode(".png", image, png)) return absl::InternalError("PNG encoding failed");
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("PNG encoding failed: ", e.what()));
  }
  return store->Put(key, absl::string_view(reinterpret_cast<const char*>(png.data()), png.size()))
      .status();
}

// Landmarks in crop pixels: invert image_from_crop (a similarity).
std::vector<cv::Point2f> LandmarksInCrop(const face::Landmarks2d& lm,
                                         const face::Similarity2d& image_from_crop) {
  Eigen::Matrix2d a = image_from_crop.leftCols<2>();
  Eigen::Vector2d t = image_from_crop.col(2);
  Eigen::Matrix2d inv = a.inverse();
  std::vector<cv::Point2f> out;
  for (const auto& p : lm) {
    Eigen::Vector2d q = inv * (p - t);
    out.emplace_back(static_cast<float>(q.x()), static_cast<float>(q.y()));
  }
  return out;
}

json LandmarksJson(const face::Landmarks2d& lm) {
  json a = json::array();
  for (const auto& p : lm) a.push_back({p.x(), p.y()});
  return a;
}

struct Usable {
  std::string id;  // "<video>/<frame index>"
  std::string video;
  int frame = 0;
  std::string frame_key;
  std::string crop_key;
  face::FrameAnalysis analysis;
};

}  // namespace

absl::StatusOr<StageResult> RunCurateStage(const CurateStageOptions& options,
                                           const StageContext& ctx) {
  std::map<std::string, std::string> manifests = ctx.InputsWithPrefix("ingest.manifest.");
  if (manifests.empty()) return absl::FailedPreconditionError("curate: no ingested video");
  const int crop_px = ctx.request->avatar_options().train_resolution() > 0
                          ? ctx.request->avatar_options().train_resolution()
                          : options.default_crop_px;
  face::FaceAnalyzerOptions aopts = options.analyzer;
  aopts.crop_size_px = crop_px;
  RETURN_IF_ERROR(aopts.Validate());
  ASSIGN_OR_RETURN(auto model, face::FaceModel::Load(face::kDefaultShapePredictorPath));
  ASSIGN_OR_RETURN(face::FaceTemplate tmpl, face::LoadHeadFaceTemplate());
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string& out = ctx.output_prefix();

  // 1. Face analysis of every frame of every video.
  std::vector<media::FrameManifest> loaded;
  int total_frames = 0;
  for (const auto& [video, key] : manifests) {
    ASSIGN_OR_RETURN(media::FrameManifest m, media::ReadFrameManifest(ctx.store, key.substr(0, key.rfind('/'))));
    total_frames += static_cast<int>(m.frames.size());
    loaded.push_back(std::move(m));
  }
  json analysis = {{"template", tmpl.name}, {"frames", json::array()}};
  std::vector<Usable> usable;
  std::map<std::string, int> drop_counts;
  int done = 0;
  int vi = 0;
  for (const auto& [video, key] : manifests) {
    face::FaceAnalyzer analyzer(model, tmpl, aopts);
    for (const media::FrameEntry& fe : loaded[vi].frames) {
      RETURN_IF_ERROR(ctx.cancel ? ctx.cancel->Check() : absl::OkStatus());
      ASSIGN_OR_RETURN(cv::Mat image, media::LoadFrame(ctx.store, fe));
      ASSIGN_OR_RETURN(face::FrameAnalysis fa, analyzer.Analyze(image, fe.index));
      const std::string reason =
          fa.dropped == face::DropReason::kNone ? "" : std::string(face::DropReasonName(fa.dropped));
      json j = {{"video", video},
                {"frame", fe.index},
                {"frame_key", fe.key},
                {"timestamp_s", fe.timestamp_s},
                {"dropped", reason},
                {"note", fa.note}};
      if (fa.has_landmarks) {
        j["landmarks"] = LandmarksJson(fa.landmarks);
        j["pitch_deg"] = fa.features.pitch_deg;
        j["yaw_deg"] = fa.features.yaw_deg;
        j["lighting"] = std::vector<float>(fa.features.lighting.begin(), fa.features.lighting.end());
        j["sharpness"] = fa.sharpness;
        j["tracked"] = fa.tracked;
      }
      analysis["frames"].push_back(j);
      if (reason.empty() && fa.crop.has_value()) {
        Usable u;
        u.video = video;
        u.frame = fe.index;
        u.id = absl::StrCat(video, "/", fe.index);
        u.frame_key = fe.key;
        u.crop_key = absl::StrFormat("%scrops/%s/%06d.png", out, video, fe.index);
        RETURN_IF_ERROR(PutPng(ctx.store, u.crop_key, fa.crop->image));
        u.analysis = std::move(fa);
        usable.push_back(std::move(u));
      } else {
        ++drop_counts[reason.empty() ? "no_crop" : reason];
      }
      ++done;
      ctx.Report(0.8 * done / std::max(1, total_frames),
                 absl::StrCat("analysed ", done, " of ", total_frames, " frames, ", usable.size(),
                              " usable"));
    }
    ++vi;
  }
  const std::string analysis_key = out + "analysis.json";
  RETURN_IF_ERROR(ctx.store->Put(analysis_key, analysis.dump()).status());
  if (static_cast<int>(usable.size()) < options.min_usable_frames) {
    std::string reasons;
    for (const auto& [r, n] : drop_counts) absl::StrAppend(&reasons, reasons.empty() ? "" : ", ", n, " ", r);
    return absl::FailedPreconditionError(absl::StrCat(
        "no usable face in ", total_frames, " frames (", reasons,
        "); record the face well lit, filling a good part of the frame"));
  }

  // 2. The tree.
  curation::TreeInput input;
  input.level_names = {"pose", "lighting", "expression"};
  for (const Usable& u : usable) RETURN_IF_ERROR(input.Add(u.id, face::TreeLevels(u.analysis.features)));
  ASSIGN_OR_RETURN(curation::HierarchicalTree tree,
                   curation::HierarchicalTree::Build(std::move(input), options.tree));
  const std::string tree_key = out + "tree.bin";
  RETURN_IF_ERROR(curation::SaveTree(*ctx.store, tree_key, tree).status());
  ctx.Report(0.85, "tree built");

  // 3. Turntable matching against a pitch × yaw grid of neutral-expression query poses.
  std::vector<std::vector<Eigen::VectorXf>> queries;
  for (int ip = 0; ip < options.grid_pitch_steps; ++ip) {
    for (int iy = 0; iy < options.grid_yaw_steps; ++iy) {
      auto lerp = [](double max, int i, int n) { return n <= 1 ? 0.0 : -max + 2 * max * i / (n - 1); };
      face::PinholeView view;
      view.pitch_deg = lerp(options.grid_pitch_max_deg, ip, options.grid_pitch_steps);
      view.yaw_deg = lerp(options.grid_yaw_max_deg, iy, options.grid_yaw_steps);
      face::Landmarks2d lm = face::ProjectPinhole(tmpl.markers_head, view);
      ASSIGN_OR_RETURN(std::vector<float> expr, face::ComputeExpression(lm, tmpl));
      Eigen::VectorXf pose(2);
      pose << static_cast<float>(view.pitch_deg), static_cast<float>(view.yaw_deg);
      queries.push_back({pose, Eigen::VectorXf(), Eigen::Map<Eigen::VectorXf>(expr.data(), expr.size())});
    }
  }
  ASSIGN_OR_RETURN(curation::TurntableResult matched,
                   curation::MatchTurntable(tree, queries, options.matching));

  // 4. Curated dataset manifest and contact sheet.
  json dataset = {{"version", 1},
                  {"crop_px", crop_px},
                  {"template", tmpl.name},
                  {"tree", tree_key},
                  {"below_target", matched.below_target},
                  {"note", matched.note},
                  {"items", json::array()}};
  std::vector<int> picked;
  for (const auto& m : matched.matches) {
    const Usable& u = usable[m.item];
    const auto& f = u.analysis.features;
    const auto& T = u.analysis.crop->image_from_crop;
    dataset["items"].push_back({{"id", u.id},
                                {"video", u.video},
                                {"frame", u.frame},
                                {"frame_key", u.frame_key},
                                {"crop_key", u.crop_key},
                                {"image_from_crop", {T(0, 0), T(0, 1), T(0, 2), T(1, 0), T(1, 1), T(1, 2)}},
                                {"landmarks", LandmarksJson(u.analysis.landmarks)},
                                {"pitch_deg", f.pitch_deg},
                                {"yaw_deg", f.yaw_deg},
                                {"lighting", std::vector<float>(f.lighting.begin(), f.lighting.end())},
                                {"expression", f.expression},
                                {"query", m.query},
                                {"rank", m.rank}});
    picked.push_back(m.item);
  }
  const std::string dataset_key = out + "curated.json";
  RETURN_IF_ERROR(ctx.store->Put(dataset_key, dataset.dump()).status());

  const int n = std::min<int>(picked.size(), options.contact_sheet_max);
  const int cols = std::max(1, static_cast<int>(std::ceil(std::sqrt(n))));
  const int rows = (n + cols - 1) / cols;
  const int cell = std::min(crop_px, 128);
  cv::Mat sheet(std::max(1, rows) * cell, cols * cell, CV_8UC3, cv::Scalar(32, 32, 32));
  for (int i = 0; i < n; ++i) {
    const Usable& u = usable[picked[i]];
    cv::Mat crop = u.analysis.crop->image;
    if (crop.channels() == 1) cv::cvtColor(crop, crop, cv::COLOR_GRAY2BGR);
    if (crop.depth() != CV_8U) crop.convertTo(crop, CV_8U, crop.depth() == CV_16U ? 1.0 / 257 : 1.0);
    cv::Mat tile;
    cv::resize(crop, tile, cv::Size(cell, cell), 0, 0, cv::INTER_AREA);
    const double s = static_cast<double>(cell) / crop.cols;
    for (const cv::Point2f& p : LandmarksInCrop(u.analysis.landmarks, u.analysis.crop->image_from_crop)) {
      cv::circle(tile, cv::Point2f(p.x * s, p.y * s), 1, cv::Scalar(0, 255, 0), cv::FILLED, cv::LINE_AA);
    }
    cv::putText(tile, absl::StrFormat("%.0f/%.0f", u.analysis.features.pitch_deg, u.analysis.features.yaw_deg),
                cv::Point(2, cell - 4), cv::FONT_HERSHEY_SIMPLEX, 0.3, cv::Scalar(255, 255, 255), 1);
    tile.copyTo(sheet(cv::Rect((i % cols) * cell, (i / cols) * cell, cell, cell)));
  }
  const std::string sheet_key = out + "contact_sheet.png";
  RETURN_IF_ERROR(PutPng(ctx.store, sheet_key, sheet));

  StageResult result;
  result.outputs["analysis"] = analysis_key;
  result.outputs["tree"] = tree_key;
  result.outputs["dataset"] = dataset_key;
  result.AddArtifact("curate/analysis.json", analysis_key, "application/json");
  result.AddArtifact("curate/curated.json", dataset_key, "application/json");
  result.AddArtifact("curate/contact_sheet.png", sheet_key, "image/png");
  ctx.Report(1.0, absl::StrCat(picked.size(), " curated images from ", usable.size(), " usable frames"));
  return result;
}

}  // namespace avatar
