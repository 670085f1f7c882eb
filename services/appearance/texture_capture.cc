#include "services/appearance/texture_capture.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/face/aligned_crop.h"
#include "common/face/head_face_template.h"
#include "common/texture/charts.h"
#include "common/texture/photon_map.h"
#include "common/texture/pull_push.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

// A view of nothing: no pixel sees the head.
ViewGeometry EmptyGeometry(int width, int height) {
  ViewGeometry g;
  g.uv = cv::Mat(height, width, CV_32FC2, cv::Scalar(0, 0));
  g.valid = cv::Mat::zeros(height, width, CV_8U);
  g.chart = cv::Mat(height, width, CV_8U, cv::Scalar(texture::kNoChart));
  g.weight = cv::Mat::zeros(height, width, CV_32F);
  g.part = cv::Mat(height, width, CV_8U, cv::Scalar(255));
  return g;
}

// Nearest-pixel resampling of a view's geometry into crop coordinates
// (x_image = image_from_crop * [x_crop, y_crop, 1]).
ViewGeometry WarpToCrop(const ViewGeometry& g, const face::Similarity2d& image_from_crop,
                        int crop_px) {
  ViewGeometry out = EmptyGeometry(crop_px, crop_px);
  for (int y = 0; y < crop_px; ++y) {
    for (int x = 0; x < crop_px; ++x) {
      const Eigen::Vector2d p = image_from_crop * Eigen::Vector3d(x, y, 1);
      const int ix = static_cast<int>(std::lround(p.x())), iy = static_cast<int>(std::lround(p.y()));
      if (ix < 0 || iy < 0 || ix >= g.valid.cols || iy >= g.valid.rows) continue;
      out.uv.at<cv::Vec2f>(y, x) = g.uv.at<cv::Vec2f>(iy, ix);
      out.valid.at<uint8_t>(y, x) = g.valid.at<uint8_t>(iy, ix);
      out.chart.at<uint8_t>(y, x) = g.chart.at<uint8_t>(iy, ix);
      out.weight.at<float>(y, x) = g.weight.at<float>(iy, ix);
      out.part.at<uint8_t>(y, x) = g.part.at<uint8_t>(iy, ix);
    }
  }
  return out;
}

// cos of the view angle -> photon weight: 0 below min_cos, then rising to 1 at frontal.
cv::Mat ViewAngleWeight(const cv::Mat& cosv, float min_cos) {
  cv::Mat w(cosv.size(), CV_32F);
  for (int y = 0; y < cosv.rows; ++y) {
    for (int x = 0; x < cosv.cols; ++x) {
      const float c = cosv.at<float>(y, x);
      w.at<float>(y, x) = c < min_cos ? 0.f : c;
    }
  }
  return w;
}

double Coverage(const cv::Mat& confidence, const cv::Mat& charts, int chart) {
  int64_t n = 0, seen = 0;
  for (int y = 0; y < charts.rows; ++y) {
    for (int x = 0; x < charts.cols; ++x) {
      const uint8_t c = charts.at<uint8_t>(y, x);
      if (c == texture::kNoChart || (chart >= 0 && c != chart)) continue;
      ++n;
      seen += confidence.at<float>(y, x) > 0;
    }
  }
  return n == 0 ? 0.0 : static_cast<double>(seen) / n;
}

}  // namespace

absl::Status TextureCaptureOptions::Validate() const {
  if (texture_size < 64 || texture_size > 8192) {
    return absl::InvalidArgumentError(absl::StrCat("texture_size ", texture_size, " not in [64, 8192]"));
  }
  if (face_views < 1) return absl::InvalidArgumentError("face_views must be >= 1");
  if (head_views < 0) return absl::InvalidArgumentError("head_views must be >= 0");
  if (!(min_view_cos >= 0 && min_view_cos < 1)) {
    return absl::InvalidArgumentError("min_view_cos must be in [0, 1)");
  }
  if (!(head_confidence_on_face >= 0)) {
    return absl::InvalidArgumentError("head_confidence_on_face must be >= 0");
  }
  RETURN_IF_ERROR(pose_fit.Validate());
  texture::GatherOptions g = gather;
  g.size = texture_size;
  return g.Validate();
}

absl::StatusOr<HeadGeometry> PrepareHeadGeometry(const head::HeadMesh& mesh) {
  HeadGeometry h;
  h.mesh.positions = mesh.positions;
  h.mesh.uvs = mesh.uvs;
  h.mesh.triangles = mesh.triangles;
  ASSIGN_OR_RETURN(h.chart, texture::ChartOfTriangle(mesh));
  h.part = mesh.triangle_part;
  return h;
}

absl::StatusOr<ViewGeometry> RenderViewGeometry(render::Renderer& renderer,
                                                const HeadGeometry& head,
                                                const render::Camera& camera) {
  render::RenderOptions ro;
  ro.supersampling = 1;
  ro.output_color = false;
  ro.output_segmentation = false;
  ro.output_depth = false;
  render::RenderOutputs out;
  RETURN_IF_ERROR(renderer.Render(head.mesh, camera, nullptr, nullptr, ro, {}, &out));
  const int w = camera.width, h = camera.height;
  ViewGeometry g = EmptyGeometry(w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const int32_t t = *out.triangle_id.at(x, y);
      if (t < 0 || !*out.uv_mask.at(x, y)) continue;
      const float* uv = out.uv.at(x, y);
      const float* n = out.normals.at(x, y);
      // View direction of the pixel's ray (camera frame); cos of the angle to the normal.
      Eigen::Vector3f ray((x - camera.cx) / camera.fx, (y - camera.cy) / camera.fy, 1.f);
      ray.normalize();
      const float cosv = -(n[0] * ray.x() + n[1] * ray.y() + n[2] * ray.z());
      g.uv.at<cv::Vec2f>(y, x) = cv::Vec2f(uv[0], uv[1]);
      g.valid.at<uint8_t>(y, x) = 1;
      g.chart.at<uint8_t>(y, x) = head.chart[t];
      g.weight.at<float>(y, x) = std::max(0.f, cosv);
      g.part.at<uint8_t>(y, x) = static_cast<uint8_t>(head.part[t]);
    }
  }
  return g;
}

absl::StatusOr<cv::Mat> FilledBgr8(const texture::TextureEstimate& estimate) {
  ASSIGN_OR_RETURN(cv::Mat filled, texture::PullPushFill(estimate.color, estimate.confidence));
  cv::Mat out;
  filled.convertTo(out, CV_8UC3, 255.0);
  return out;
}

absl::StatusOr<RealSplat> SplatRealViews(const head::HeadMesh& mesh,
                                         const std::vector<RealView>& views,
                                         const TextureCaptureOptions& options,
                                         const CancelToken* cancel,
                                         const std::function<void(int, int)>& on_view) {
  RETURN_IF_ERROR(options.Validate());
  if (views.empty()) return absl::FailedPreconditionError("texture: no real frames to splat");
  ASSIGN_OR_RETURN(HeadGeometry geometry, PrepareHeadGeometry(mesh));
  ASSIGN_OR_RETURN(cv::Mat texel_chart, texture::RasterizeCharts(mesh.uvs, mesh.triangles,
                                                                 geometry.chart,
                                                                 options.texture_size));
  ASSIGN_OR_RETURN(fit::RigidFitContext fit_ctx, fit::RigidFitContext::Create(mesh));
  render::Renderer renderer;
  texture::PhotonMapBuilder photons;
  RealSplat result;
  double rms_sum = 0;
  for (size_t k = 0; k < views.size(); ++k) {
    RETURN_IF_ERROR(cancel ? cancel->Check() : absl::OkStatus());
    const RealView& m = views[k];
    auto pose = fit::FitRigidPose(fit_ctx, mesh, mesh.positions, m.landmarks, m.image.cols,
                                  m.image.rows, options.pose_fit);
    if (!pose.ok()) return Annotate(pose.status(), absl::StrCat("pose fit of frame ", m.id));
    rms_sum += pose->rms_iod;
    ASSIGN_OR_RETURN(ViewGeometry g, RenderViewGeometry(renderer, geometry, pose->camera));
    texture::ViewWeighting vw;
    vw.pixel_weight = ViewAngleWeight(g.weight, options.min_view_cos);
    vw.erode_px = options.head_erode_px;
    ASSIGN_OR_RETURN(int64_t n, photons.AddView(m.image, g.uv, g.valid, g.chart, vw));
    result.photons += static_cast<int>(n);
    if (on_view) on_view(static_cast<int>(k) + 1, static_cast<int>(views.size()));
  }
  result.fit_rms_iod = rms_sum / views.size();
  if (photons.map().empty()) {
    return absl::FailedPreconditionError("texture: no real pixels landed on the head");
  }
  texture::GatherOptions gopts = options.gather;
  gopts.size = options.texture_size;
  ASSIGN_OR_RETURN(result.estimate, texture::GatherTexture(photons.map(), texel_chart, gopts, cancel));
  return result;
}

absl::StatusOr<CapturedTexture> CaptureTexture(const head::HeadMesh& mesh,
                                               const deepfake::DeepfakeModel& model,
                                               const std::vector<RenderView>& renders,
                                               const std::vector<RealView>& reals,
                                               const std::vector<int>& render_match,
                                               const TextureCaptureOptions& options,
                                               const CancelToken* cancel,
                                               const ProgressFn& progress) {
  RETURN_IF_ERROR(options.Validate());
  if (renders.empty()) return absl::FailedPreconditionError("texture: no renders to swap");
  if (render_match.size() != renders.size()) {
    return absl::InvalidArgumentError("texture: render_match needs one entry per render");
  }
  for (int m : render_match) {
    if (m >= static_cast<int>(reals.size())) return absl::InvalidArgumentError("texture: bad render_match");
  }
  if (reals.empty()) return absl::FailedPreconditionError("texture: no real frames to splat");
  auto report = [&](double f, const std::string& m) { if (progress) progress(f, m); };
  auto check_cancel = [&]() { return cancel ? cancel->Check() : absl::OkStatus(); };
  ASSIGN_OR_RETURN(face::FaceTemplate tmpl, face::LoadHeadFaceTemplate());
  ASSIGN_OR_RETURN(HeadGeometry geometry, PrepareHeadGeometry(mesh));
  ASSIGN_OR_RETURN(cv::Mat texel_chart, texture::RasterizeCharts(mesh.uvs, mesh.triangles,
                                                                 geometry.chart,
                                                                 options.texture_size));
  texture::GatherOptions gopts = options.gather;
  gopts.size = options.texture_size;
  render::Renderer renderer;
  CapturedTexture result;

  // 1. Face texture from the deepfake of the renders. The renders are aligned exactly as
  //    the train stage aligned them, so the decoder sees what it was trained on.
  const int res = model.options().resolution;
  face::CropOptions crop_opts;
  crop_opts.size_px = res;
  std::vector<cv::Mat> crops;
  std::vector<face::Similarity2d> image_from_crop;
  for (const RenderView& r : renders) {
    ASSIGN_OR_RETURN(face::AlignedCrop c, face::MakeAlignedCrop(r.color, r.landmarks, tmpl, crop_opts));
    crops.push_back(c.image);
    image_from_crop.push_back(c.image_from_crop);
  }
  report(0.05, absl::StrCat("deepfake of ", crops.size(), " renders"));
  ASSIGN_OR_RETURN(std::vector<cv::Mat> fakes, model.SwapToA(crops));
  texture::PhotonMapBuilder face_photons;
  for (size_t i = 0; i < renders.size(); ++i) {
    RETURN_IF_ERROR(check_cancel());
    ASSIGN_OR_RETURN(ViewGeometry g, RenderViewGeometry(renderer, geometry, renders[i].camera));
    ViewGeometry c = WarpToCrop(g, image_from_crop[i], res);
    // The deepfake is trusted on the face chart inside the face outline only: the hull of
    // the jaw line and brows (landmarks 0-26) in crop pixels. Beyond it (forehead, the
    // template's face rim, hair, ears, neck) the swap mixes in background and hair where
    // the fitted geometry and the real silhouette disagree; real pixels cover that.
    std::vector<cv::Point> outline;
    const Eigen::Matrix2d a = image_from_crop[i].leftCols<2>();
    const Eigen::Matrix2d a_inv = a.inverse();
    for (int k = 0; k <= 26; ++k) {
      const Eigen::Vector2d q = a_inv * (renders[i].landmarks[k] - image_from_crop[i].col(2));
      outline.emplace_back(static_cast<int>(std::lround(q.x())), static_cast<int>(std::lround(q.y())));
    }
    std::vector<cv::Point> hull;
    cv::convexHull(outline, hull);
    cv::Mat inside = cv::Mat::zeros(res, res, CV_8U);
    cv::fillConvexPoly(inside, hull, cv::Scalar(1));
    for (int y = 0; y < res; ++y) {
      for (int x = 0; x < res; ++x) {
        if (c.chart.at<uint8_t>(y, x) != texture::kFaceChart || !inside.at<uint8_t>(y, x)) {
          c.valid.at<uint8_t>(y, x) = 0;
        }
      }
    }
    texture::ViewWeighting vw;
    vw.pixel_weight = ViewAngleWeight(c.weight, options.min_view_cos);
    vw.erode_px = options.face_erode_px;
    ASSIGN_OR_RETURN(int64_t n, face_photons.AddView(fakes[i], c.uv, c.valid, c.chart, vw));
    result.face_photons += static_cast<int>(n);
  }
  report(0.15, absl::StrCat(result.face_photons, " face photons; gathering"));
  ASSIGN_OR_RETURN(result.face, texture::GatherTexture(face_photons.map(), texel_chart, gopts, cancel));
  result.face_coverage = Coverage(result.face.confidence, texel_chart, texture::kFaceChart);

  // 2. Head texture from the real matches through the pose-fitted head.
  // Up to head_views of them, evenly spaced.
  const size_t n_head = std::min(reals.size(), static_cast<size_t>(options.head_views));
  std::vector<RealView> head_views;
  for (size_t k = 0; k < n_head; ++k) head_views.push_back(reals[k * reals.size() / n_head]);
  ASSIGN_OR_RETURN(RealSplat splat,
                   SplatRealViews(mesh, head_views, options, cancel, [&](int done, int total) {
                     report(0.3 + 0.3 * done / total,
                            absl::StrCat("splatted ", done, " of ", total, " real matches"));
                   }));
  result.head = std::move(splat.estimate);
  result.head_photons = splat.photons;
  result.head_fit_rms_iod = splat.fit_rms_iod;
  result.head_coverage = Coverage(result.head.confidence, texel_chart, -1);
  report(0.8, "merging and filling");

  // 3. Merge (deepfake first on the face) and fill.
  texture::TextureEstimate head_for_merge{result.head.color, result.head.confidence.clone()};
  for (int y = 0; y < texel_chart.rows; ++y) {
    for (int x = 0; x < texel_chart.cols; ++x) {
      if (texel_chart.at<uint8_t>(y, x) == texture::kFaceChart) {
        head_for_merge.confidence.at<float>(y, x) *= options.head_confidence_on_face;
      }
    }
  }
  ASSIGN_OR_RETURN(texture::TextureEstimate merged,
                   texture::MergeByConfidence(result.face, head_for_merge));
  ASSIGN_OR_RETURN(result.texture, FilledBgr8(merged));
  ASSIGN_OR_RETURN(result.baseline, FilledBgr8(result.head));

  // 4. Preview rows: aligned render | its deepfake | its best real match (aligned alike).
  const int rows = std::min<int>(8, static_cast<int>(renders.size()));
  constexpr int kCell = 128;
  result.side_by_side = cv::Mat(rows * kCell, 3 * kCell, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int r = 0; r < rows; ++r) {
    const size_t i = static_cast<size_t>(r) * renders.size() / rows;
    cv::Mat tiles[3];
    cv::resize(crops[i], tiles[0], cv::Size(kCell, kCell), 0, 0, cv::INTER_AREA);
    cv::resize(fakes[i], tiles[1], cv::Size(kCell, kCell), 0, 0, cv::INTER_CUBIC);
    if (render_match[i] >= 0) {
      const RealView& m = reals[render_match[i]];
      auto real = face::MakeAlignedCrop(m.image, m.landmarks, tmpl, crop_opts);
      if (real.ok()) cv::resize(real->image, tiles[2], cv::Size(kCell, kCell), 0, 0, cv::INTER_CUBIC);
    }
    for (int c = 0; c < 3; ++c) {
      if (!tiles[c].empty()) tiles[c].copyTo(result.side_by_side(cv::Rect(c * kCell, r * kCell, kCell, kCell)));
    }
  }
  report(1.0, absl::StrFormat("face %.0f%% of the face chart from %d photons; head %.0f%% from %d",
                              100 * result.face_coverage, result.face_photons,
                              100 * result.head_coverage, result.head_photons));
  return result;
}

}  // namespace avatar
