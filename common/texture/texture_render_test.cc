// End-to-end check with the real renderer: a known procedural texture on the template head,
// rendered at 20 poses, turned into photons and gathered back, compared with the truth.
#include <algorithm>
#include <cmath>
#include <iostream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "common/head/template_head.h"
#include "common/texture/charts.h"
#include "common/texture/gather.h"
#include "common/texture/image_metrics.h"
#include "common/texture/photon_map.h"
#include "common/texture/pull_push.h"
#include "common/texture/texture_testing.h"

namespace avatar::texture {
namespace {

constexpr int kTextureSize = 512;
// Measured on this setup (README.md): unlit face PSNR 46.0 dB, SSIM 0.996, coverage 1.0
// (0.954 within a 4-texel radius); lit face PSNR 18.9 dB. Thresholds keep a margin.
constexpr double kMinUnlitFacePsnrDb = 40.0;
constexpr double kMinUnlitFaceSsim = 0.98;
constexpr double kMinFaceCoverage = 0.95;       // face-chart texels with data (r <= 8)
constexpr double kMinFaceCoverageR4 = 0.90;     // ... gathered within 4 texels
constexpr double kMaxFlatBaselinePsnrDb = 30.0;  // the mean colour alone scores below this
constexpr double kMinLitFacePsnrDb = 15.0;      // sanity floor: shading is baked in

const head::HeadMesh& Head() {
  static const head::HeadMesh* mesh = [] {
    auto m = head::LoadTemplateHead();
    EXPECT_TRUE(m.ok()) << m.status();
    return m.ok() ? new head::HeadMesh(*std::move(m)) : new head::HeadMesh();
  }();
  return *mesh;
}

struct Result {
  double face_psnr_db = 0, face_ssim = 0, coverage = 0, coverage_r4 = 0, scalp_psnr_db = 0;
  double flat_psnr_db = 0;  // PSNR of the face's mean colour everywhere (a baseline)
  TextureEstimate estimate;
  cv::Mat texel_chart;
};

Result GatherFromViews(bool lit) {
  Result r;
  const render::Texture truth_tex = testing::ProceduralTexture(kTextureSize);
  testing::SyntheticViewOptions vo;
  vo.lit = lit;
  auto views = testing::RenderSyntheticViews(Head(), truth_tex, vo);
  EXPECT_TRUE(views.ok()) << views.status();
  if (!views.ok()) return r;
  EXPECT_EQ(views->size(), 20u);
  PhotonMapBuilder builder;
  for (const auto& v : *views) {
    auto n = builder.AddView(v.color, v.uv, v.valid, v.chart);
    EXPECT_TRUE(n.ok()) << n.status();
    EXPECT_GT(*n, 1000);
  }
  auto charts = ChartOfTriangle(Head());
  EXPECT_TRUE(charts.ok());
  auto texel_chart = RasterizeCharts(Head().uvs, Head().triangles, *charts, kTextureSize);
  EXPECT_TRUE(texel_chart.ok()) << texel_chart.status();
  GatherOptions go;
  go.size = kTextureSize;
  auto est = GatherTexture(builder.map(), *texel_chart, go);
  EXPECT_TRUE(est.ok()) << est.status();
  if (!est.ok()) return r;
  const cv::Mat truth = testing::TextureToBgr(truth_tex);
  const cv::Mat face = *texel_chart == kFaceChart;
  const cv::Mat seen = est->confidence > 0;
  const cv::Mat face_seen = face & seen;
  r.coverage = static_cast<double>(cv::countNonZero(face_seen)) / cv::countNonZero(face);
  r.face_psnr_db = MaskedPsnr(est->color, truth, face_seen).value();
  r.face_ssim = MaskedSsim(est->color, truth, face_seen).value();
  const cv::Mat scalp_seen = (*texel_chart == kScalpChart) & seen;
  r.scalp_psnr_db = MaskedPsnr(est->color, truth, scalp_seen).value();
  r.coverage_r4 = static_cast<double>(cv::countNonZero(face & (est->confidence >= 0.25f))) /
                  cv::countNonZero(face);
  const cv::Mat flat(truth.size(), CV_32FC3, cv::mean(truth, face_seen));
  r.flat_psnr_db = MaskedPsnr(flat, truth, face_seen).value();
  // Gathering radius over the face chart (texels).
  for (float max_r : {1.f, 2.f, 4.f}) {
    const cv::Mat within = face & (est->confidence >= 1.f / max_r);
    std::cout << "  face texels with radius <= " << max_r << ": "
              << static_cast<double>(cv::countNonZero(within)) / cv::countNonZero(face) << "\n";
  }
  std::cout << "  face-chart texels: " << cv::countNonZero(face) << "\n";
  r.estimate = *std::move(est);
  r.texel_chart = *std::move(texel_chart);
  std::cout << (lit ? "lit" : "unlit") << ": face PSNR " << r.face_psnr_db << " dB, SSIM "
            << r.face_ssim << ", face coverage " << r.coverage << ", scalp PSNR "
            << r.scalp_psnr_db << " dB (" << builder.map().size() << " photons), flat baseline "
            << r.flat_psnr_db << " dB\n";
  return r;
}

TEST(TextureRenderTest, UnlitRendersReconstructTheKnownTexture) {
  const Result r = GatherFromViews(/*lit=*/false);
  EXPECT_GE(r.face_psnr_db, kMinUnlitFacePsnrDb);
  EXPECT_GE(r.face_ssim, kMinUnlitFaceSsim);
  EXPECT_GE(r.coverage, kMinFaceCoverage);
  EXPECT_GE(r.coverage_r4, kMinFaceCoverageR4);
  EXPECT_LE(r.flat_psnr_db, kMaxFlatBaselinePsnrDb);  // the texture has real structure
  // Confidence is 1 / radius; no texel outside a chart is gathered.
  ASSERT_FALSE(r.estimate.confidence.empty());
  const cv::Mat outside = (r.texel_chart == kNoChart) & (r.estimate.confidence > 0);
  EXPECT_EQ(cv::countNonZero(outside), 0);
  // Pull-push completes the texture without touching the gathered texels.
  auto filled = PullPushFill(r.estimate.color, r.estimate.confidence);
  ASSERT_TRUE(filled.ok()) << filled.status();
  EXPECT_TRUE(cv::checkRange(*filled));
  const cv::Mat seen = r.estimate.confidence > 0;
  for (int y = 0; y < seen.rows; ++y) {
    for (int x = 0; x < seen.cols; ++x) {
      if (seen.at<uint8_t>(y, x)) ASSERT_EQ(filled->at<cv::Vec3f>(y, x), r.estimate.color.at<cv::Vec3f>(y, x));
    }
  }
}

TEST(TextureRenderTest, LitRendersGiveLowerButSanePsnr) {
  const Result r = GatherFromViews(/*lit=*/true);
  EXPECT_GE(r.face_psnr_db, kMinLitFacePsnrDb);
  EXPECT_GE(r.coverage, kMinFaceCoverage);
}

TEST(TextureRenderTest, MergingTwoHalvesKeepsQualityAndCoverage) {
  const render::Texture truth_tex = testing::ProceduralTexture(kTextureSize);
  auto views = testing::RenderSyntheticViews(Head(), truth_tex, {});
  ASSERT_TRUE(views.ok()) << views.status();
  // Views turned to one side vs the other: each half sees one cheek well.
  PhotonMapBuilder left, right;
  for (const auto& v : *views) {
    PhotonMapBuilder& b = v.yaw_deg < 0 ? left : right;
    ASSERT_TRUE(b.AddView(v.color, v.uv, v.valid, v.chart).ok());
  }
  ASSERT_FALSE(left.map().empty());
  ASSERT_FALSE(right.map().empty());
  auto charts = ChartOfTriangle(Head());
  ASSERT_TRUE(charts.ok());
  auto texel_chart = RasterizeCharts(Head().uvs, Head().triangles, *charts, kTextureSize);
  ASSERT_TRUE(texel_chart.ok());
  GatherOptions go;
  go.size = kTextureSize;
  go.max_radius_texels = 4;  // tighter, so each half leaves texels without data
  auto a = GatherTexture(left.map(), *texel_chart, go);
  auto b = GatherTexture(right.map(), *texel_chart, go);
  ASSERT_TRUE(a.ok() && b.ok());
  auto merged = MergeByConfidence(*a, *b);
  ASSERT_TRUE(merged.ok()) << merged.status();
  const cv::Mat face = *texel_chart == kFaceChart;
  const int n_a = cv::countNonZero(face & (a->confidence > 0));
  const int n_b = cv::countNonZero(face & (b->confidence > 0));
  const cv::Mat merged_seen = face & (merged->confidence > 0);
  const int n_m = cv::countNonZero(merged_seen);
  EXPECT_GT(n_m, std::max(n_a, n_b));
  const cv::Mat truth = testing::TextureToBgr(truth_tex);
  const double psnr = MaskedPsnr(merged->color, truth, merged_seen).value();
  std::cout << "merge: face texels with data left " << n_a << ", right " << n_b << ", merged "
            << n_m << " of " << cv::countNonZero(face) << "; merged face PSNR " << psnr << " dB\n";
  EXPECT_GE(psnr, kMinUnlitFacePsnrDb);
  // Where only one side has data the merge is that side exactly.
  for (int y = 0; y < kTextureSize; ++y) {
    for (int x = 0; x < kTextureSize; ++x) {
      if (a->confidence.at<float>(y, x) == 0 && b->confidence.at<float>(y, x) > 0) {
        ASSERT_EQ(merged->color.at<cv::Vec3f>(y, x), b->color.at<cv::Vec3f>(y, x));
      }
    }
  }
}

}  // namespace
}  // namespace avatar::texture
