// Unit tests of the texture library on small synthetic inputs: photon emission, chart
// separation, conservative chart rasterisation, merge, pull-push, metrics and bad input.
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "common/head/template_head.h"
#include "common/texture/charts.h"
#include "common/texture/gather.h"
#include "common/texture/image_metrics.h"
#include "common/texture/photon_map.h"
#include "common/texture/pull_push.h"

namespace avatar::texture {
namespace {

using ::testing::HasSubstr;

constexpr double kPsnrTolDb = 0.3;       // noise-sigma PSNR vs the formula
constexpr float kColorTol = 1e-5f;

// A view whose pixels all map to chart `chart`, with uv on a regular grid covering
// [u0, u1] x [v0, v1] and colour = (u, v, 0.5).
struct FakeView {
  cv::Mat color, uv, valid, chart;
};
FakeView MakeView(int w, int h, float u0, float u1, float v0, float v1, uint8_t chart) {
  FakeView f;
  f.color.create(h, w, CV_32FC3);
  f.uv.create(h, w, CV_32FC2);
  f.valid = cv::Mat(h, w, CV_8UC1, cv::Scalar(1));
  f.chart = cv::Mat(h, w, CV_8UC1, cv::Scalar(chart));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const float u = u0 + (u1 - u0) * (x + 0.5f) / w, v = v0 + (v1 - v0) * (y + 0.5f) / h;
      f.uv.at<cv::Vec2f>(y, x) = {u, v};
      f.color.at<cv::Vec3f>(y, x) = {u, v, 0.5f};
    }
  }
  return f;
}

TEST(PhotonMapTest, AddViewEmitsOnePhotonPerUsablePixel) {
  FakeView f = MakeView(20, 10, 0.1f, 0.3f, 0.1f, 0.2f, 0);
  f.valid.at<uint8_t>(3, 4) = 0;
  ViewWeighting w;
  w.erode_px = 0;
  w.view_weight = 2.f;
  PhotonMapBuilder b;
  auto n = b.AddView(f.color, f.uv, f.valid, f.chart, w);
  ASSERT_TRUE(n.ok()) << n.status();
  EXPECT_EQ(*n, 199);
  const Photon& p = b.map().photons.front();
  EXPECT_FLOAT_EQ(p.weight, 2.f);
  EXPECT_NEAR(p.uv.x(), p.color.x(), kColorTol);
  EXPECT_NEAR(p.uv.y(), p.color.y(), kColorTol);
}

TEST(PhotonMapTest, EightBitColourIsDividedBy255AndErosionDropsBorders) {
  FakeView f = MakeView(10, 10, 0.f, 1.f, 0.f, 1.f, 0);
  cv::Mat bgr(10, 10, CV_8UC3, cv::Scalar(51, 102, 255));
  ViewWeighting w;
  w.erode_px = 1;
  // Left half chart 0, right half chart 1: chart seams erode too.
  f.chart(cv::Rect(5, 0, 5, 10)).setTo(1);
  PhotonMapBuilder b;
  auto n = b.AddView(bgr, f.uv, f.valid, f.chart, w);
  ASSERT_TRUE(n.ok()) << n.status();
  // Image borders do not erode (OpenCV's default border); only the seam columns 4 and 5 go.
  EXPECT_EQ(*n, 80);
  EXPECT_NEAR(b.map().photons[0].color.x(), 0.2f, kColorTol);
  EXPECT_NEAR(b.map().photons[0].color.z(), 1.0f, kColorTol);
  w.erode_chart_borders = false;
  PhotonMapBuilder b2;
  auto n2 = b2.AddView(bgr, f.uv, f.valid, f.chart, w);
  ASSERT_TRUE(n2.ok());
  EXPECT_EQ(*n2, 100);
}

TEST(PhotonMapTest, PixelWeightScalesAndZeroWeightSkips) {
  FakeView f = MakeView(4, 4, 0.f, 1.f, 0.f, 1.f, 0);
  ViewWeighting w;
  w.erode_px = 0;
  w.pixel_weight = cv::Mat(4, 4, CV_32FC1, cv::Scalar(0.5f));
  w.pixel_weight.at<float>(0, 0) = 0.f;
  PhotonMapBuilder b;
  auto n = b.AddView(f.color, f.uv, f.valid, f.chart, w);
  ASSERT_TRUE(n.ok());
  EXPECT_EQ(*n, 15);
  EXPECT_FLOAT_EQ(b.map().photons[0].weight, 0.5f);
}

TEST(PhotonMapTest, BadInputIsInvalidArgument) {
  FakeView f = MakeView(8, 8, 0.f, 1.f, 0.f, 1.f, 0);
  PhotonMapBuilder b;
  cv::Mat wrong_uv(8, 8, CV_32FC3, cv::Scalar(0));
  auto s1 = b.AddView(f.color, wrong_uv, f.valid, f.chart);
  EXPECT_EQ(s1.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s1.status().message(), HasSubstr("uv must be CV_32FC2"));
  cv::Mat small_valid(4, 8, CV_8UC1, cv::Scalar(1));
  auto s2 = b.AddView(f.color, f.uv, small_valid, f.chart);
  EXPECT_EQ(s2.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s2.status().message(), HasSubstr("size mismatch"));
  cv::Mat gray(8, 8, CV_8UC1, cv::Scalar(1));
  auto s3 = b.AddView(gray, f.uv, f.valid, f.chart);
  EXPECT_EQ(s3.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s3.status().message(), HasSubstr("CV_8UC3 (BGR) or CV_32FC3"));
  ViewWeighting w;
  w.view_weight = 0;
  auto s4 = b.AddView(f.color, f.uv, f.valid, f.chart, w);
  EXPECT_EQ(s4.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s4.status().message(), HasSubstr("view_weight"));
  EXPECT_TRUE(b.map().empty());
  Photon p;
  p.chart = kNoChart;
  EXPECT_THAT(b.AddPhoton(p).message(), HasSubstr("kNoChart"));
}

TEST(GatherTest, ReconstructsALinearGradient) {
  // Photons denser than texels over [0.1, 0.5]^2; IDW of a linear function at interior
  // texels is close to the function.
  FakeView f = MakeView(256, 256, 0.1f, 0.5f, 0.1f, 0.5f, 0);
  PhotonMapBuilder b;
  ViewWeighting w;
  w.erode_px = 0;
  ASSERT_TRUE(b.AddView(f.color, f.uv, f.valid, f.chart, w).ok());
  GatherOptions o;
  o.size = 64;
  o.num_threads = 2;
  cv::Mat chart(64, 64, CV_8UC1, cv::Scalar(0));
  auto est = GatherTexture(b.map(), chart, o);
  ASSERT_TRUE(est.ok()) << est.status();
  constexpr float kMaxGradientError = 2e-3f;  // IDW bias of a symmetric neighbourhood
  int checked = 0;
  for (int y = 10; y < 30; ++y) {
    for (int x = 10; x < 30; ++x) {
      const cv::Vec3f c = est->color.at<cv::Vec3f>(y, x);
      EXPECT_NEAR(c[0], (x + 0.5f) / 64, kMaxGradientError);
      EXPECT_NEAR(c[1], (y + 0.5f) / 64, kMaxGradientError);
      EXPECT_GT(est->confidence.at<float>(y, x), 0.f);
      ++checked;
    }
  }
  EXPECT_EQ(checked, 400);
  // Far from every photon: no data.
  EXPECT_EQ(est->confidence.at<float>(60, 60), 0.f);
  EXPECT_EQ(est->color.at<cv::Vec3f>(60, 60)[0], 0.f);
}

TEST(GatherTest, ChartsNeverMix) {
  // Photons only in chart 0, but right next to the chart-1 texels.
  PhotonMapBuilder b;
  for (int i = 0; i < 200; ++i) {
    Photon p;
    p.uv = {0.25f + 0.001f * (i % 20), 0.25f + 0.001f * (i / 20)};
    p.color = {1, 0, 0};
    p.chart = 0;
    ASSERT_TRUE(b.AddPhoton(p).ok());
  }
  GatherOptions o;
  o.size = 32;
  cv::Mat chart(32, 32, CV_8UC1, cv::Scalar(1));
  chart(cv::Rect(0, 0, 8, 32)).setTo(0);  // chart 0 only left of x = 8 (uv 0.25 is x = 7.5)
  auto est = GatherTexture(b.map(), chart, o);
  ASSERT_TRUE(est.ok()) << est.status();
  for (int y = 0; y < 32; ++y) {
    for (int x = 8; x < 32; ++x) ASSERT_EQ(est->confidence.at<float>(y, x), 0.f) << x << "," << y;
  }
  EXPECT_GT(est->confidence.at<float>(8, 7), 0.f);
  EXPECT_NEAR(est->color.at<cv::Vec3f>(8, 7)[0], 1.f, kColorTol);
}

TEST(GatherTest, MoreThreadsGiveTheSameResult) {
  FakeView f = MakeView(64, 64, 0.f, 1.f, 0.f, 1.f, 0);
  PhotonMapBuilder b;
  ASSERT_TRUE(b.AddView(f.color, f.uv, f.valid, f.chart).ok());
  GatherOptions o;
  o.size = 48;
  cv::Mat chart(48, 48, CV_8UC1, cv::Scalar(0));
  o.num_threads = 1;
  auto one = GatherTexture(b.map(), chart, o);
  o.num_threads = 3;
  auto three = GatherTexture(b.map(), chart, o);
  ASSERT_TRUE(one.ok() && three.ok());
  EXPECT_EQ(cv::norm(one->color, three->color, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(one->confidence, three->confidence, cv::NORM_INF), 0.0);
}

TEST(GatherTest, CancelAndProgress) {
  FakeView f = MakeView(32, 32, 0.f, 1.f, 0.f, 1.f, 0);
  PhotonMapBuilder b;
  ASSERT_TRUE(b.AddView(f.color, f.uv, f.valid, f.chart).ok());
  GatherOptions o;
  o.size = 32;
  cv::Mat chart(32, 32, CV_8UC1, cv::Scalar(0));
  double last = -1;
  auto ok = GatherTexture(b.map(), chart, o, nullptr, [&](double fr, const std::string&) { last = fr; });
  ASSERT_TRUE(ok.ok());
  EXPECT_DOUBLE_EQ(last, 1.0);
  CancelToken cancel;
  cancel.Cancel();
  auto c = GatherTexture(b.map(), chart, o, &cancel);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kCancelled);
}

TEST(GatherTest, BadInputIsInvalidArgument) {
  GatherOptions o;
  o.size = 16;
  cv::Mat chart(16, 16, CV_8UC1, cv::Scalar(0));
  auto empty = GatherTexture(PhotonMap{}, chart, o);
  EXPECT_EQ(empty.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(empty.status().message(), HasSubstr("photon map is empty"));
  PhotonMap one;
  one.photons.push_back(Photon{});
  cv::Mat wrong_size(8, 16, CV_8UC1, cv::Scalar(0));
  auto sz = GatherTexture(one, wrong_size, o);
  EXPECT_EQ(sz.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(sz.status().message(), HasSubstr("GatherOptions.size is 16"));
  cv::Mat wrong_type(16, 16, CV_32FC1, cv::Scalar(0));
  auto ty = GatherTexture(one, wrong_type, o);
  EXPECT_EQ(ty.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(ty.status().message(), HasSubstr("texel_chart must be CV_8U"));
  o.k = 0;
  auto k = GatherTexture(one, chart, o);
  EXPECT_THAT(k.status().message(), HasSubstr("GatherOptions.k"));
}

TEST(MergeTest, HigherConfidenceDominates) {
  TextureEstimate a{cv::Mat(4, 4, CV_32FC3, cv::Scalar(1, 1, 1)), cv::Mat(4, 4, CV_32FC1, cv::Scalar(4.f))};
  TextureEstimate b{cv::Mat(4, 4, CV_32FC3, cv::Scalar(0, 0, 0)), cv::Mat(4, 4, CV_32FC1, cv::Scalar(1.f))};
  b.confidence.at<float>(0, 0) = 0.f;                         // only a
  a.confidence.at<float>(1, 1) = 0.f;                         // only b
  a.confidence.at<float>(2, 2) = 0.f, b.confidence.at<float>(2, 2) = 0.f;  // neither
  b.color.at<cv::Vec3f>(2, 2) = {NAN, NAN, NAN};
  auto m = MergeByConfidence(a, b);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_NEAR(m->color.at<cv::Vec3f>(3, 3)[0], 0.8f, kColorTol);  // 4 / (4 + 1)
  EXPECT_FLOAT_EQ(m->confidence.at<float>(3, 3), 4.f);
  EXPECT_FLOAT_EQ(m->color.at<cv::Vec3f>(0, 0)[0], 1.f);
  EXPECT_FLOAT_EQ(m->color.at<cv::Vec3f>(1, 1)[0], 0.f);
  EXPECT_FLOAT_EQ(m->confidence.at<float>(1, 1), 1.f);
  EXPECT_FLOAT_EQ(m->color.at<cv::Vec3f>(2, 2)[0], 0.f);
  EXPECT_FLOAT_EQ(m->confidence.at<float>(2, 2), 0.f);
  MergeOptions sharp;
  sharp.confidence_power = 2;
  auto m2 = MergeByConfidence(a, b, sharp);
  ASSERT_TRUE(m2.ok());
  EXPECT_NEAR(m2->color.at<cv::Vec3f>(3, 3)[0], 16.f / 17.f, kColorTol);
  TextureEstimate small{cv::Mat(2, 2, CV_32FC3, cv::Scalar(0)), cv::Mat(2, 2, CV_32FC1, cv::Scalar(0))};
  auto bad = MergeByConfidence(a, small);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("sizes differ"));
}

TEST(PullPushTest, FillsRandomHolesAndKeepsKnownTexels) {
  constexpr int kSize = 100;  // not a power of two on purpose
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> col(0.1f, 0.9f);
  cv::Mat color(kSize, kSize, CV_32FC3, cv::Scalar(0));
  cv::Mat conf(kSize, kSize, CV_32FC1, cv::Scalar(0));
  std::bernoulli_distribution keep(0.2);
  for (int y = 0; y < kSize; ++y) {
    for (int x = 0; x < kSize; ++x) {
      if (!keep(rng)) {
        color.at<cv::Vec3f>(y, x) = {NAN, 0, 0};  // garbage where there is no data
        continue;
      }
      color.at<cv::Vec3f>(y, x) = {col(rng), col(rng), col(rng)};
      conf.at<float>(y, x) = 1.f;
    }
  }
  // A big hole too.
  conf(cv::Rect(10, 10, 40, 30)).setTo(0);
  auto filled = PullPushFill(color, conf);
  ASSERT_TRUE(filled.ok()) << filled.status();
  int known = 0;
  for (int y = 0; y < kSize; ++y) {
    for (int x = 0; x < kSize; ++x) {
      const cv::Vec3f f = filled->at<cv::Vec3f>(y, x);
      for (int c = 0; c < 3; ++c) {
        ASSERT_TRUE(std::isfinite(f[c])) << x << "," << y;
        // A convex combination of data colours stays inside their range: no black.
        ASSERT_GE(f[c], 0.1f - 1e-5f) << x << "," << y;
        ASSERT_LE(f[c], 0.9f + 1e-5f);
      }
      if (conf.at<float>(y, x) > 0) {
        ++known;
        ASSERT_EQ(f, color.at<cv::Vec3f>(y, x));
      }
    }
  }
  EXPECT_GT(known, 1000);
}

TEST(PullPushTest, ConstantDataFillsConstantAndBadInput) {
  cv::Mat color(33, 17, CV_32FC3, cv::Scalar(0.25, 0.5, 0.75));
  cv::Mat valid(33, 17, CV_8UC1, cv::Scalar(0));
  valid.at<uint8_t>(30, 2) = 1;
  auto filled = PullPushFill(color, valid);
  ASSERT_TRUE(filled.ok()) << filled.status();
  EXPECT_LT(cv::norm(*filled, color, cv::NORM_INF), 1e-6);
  auto none = PullPushFill(color, cv::Mat(33, 17, CV_8UC1, cv::Scalar(0)));
  EXPECT_EQ(none.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(none.status().message(), HasSubstr("no texel has data"));
  auto mismatch = PullPushFill(color, cv::Mat(3, 3, CV_8UC1, cv::Scalar(1)));
  EXPECT_THAT(mismatch.status().message(), HasSubstr("size mismatch"));
  auto type = PullPushFill(cv::Mat(3, 3, CV_8UC3), cv::Mat(3, 3, CV_8UC1));
  EXPECT_EQ(type.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(type.status().message(), HasSubstr("CV_32FC3"));
}

TEST(ChartsTest, RasterCoversBilinearFootprintAndSeparatesCharts) {
  // Two triangles of different charts, 6 texels apart at size 64.
  Eigen::Matrix2Xf uvs(2, 6);
  uvs << 0.1f, 0.4f, 0.1f, 0.5f, 0.8f, 0.5f,  //
      0.1f, 0.1f, 0.4f, 0.1f, 0.1f, 0.4f;
  Eigen::Matrix3Xi tris(3, 2);
  tris << 0, 3, 1, 4, 2, 5;
  const std::vector<uint8_t> charts = {0, 1};
  constexpr int kSize = 64;
  ChartRasterOptions o;
  o.dilate_texels = 0;
  auto img = RasterizeCharts(uvs, tris, charts, kSize, o);
  ASSERT_TRUE(img.ok()) << img.status();
  // Every texel that a bilinear lookup inside triangle 0 reads is chart 0.
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> uni(0.f, 1.f);
  for (int i = 0; i < 2000; ++i) {
    float a = uni(rng), b = uni(rng);
    if (a + b > 1) a = 1 - a, b = 1 - b;
    for (int t = 0; t < 2; ++t) {
      const Eigen::Vector2f p = uvs.col(tris(0, t)) + a * (uvs.col(tris(1, t)) - uvs.col(tris(0, t))) +
                                b * (uvs.col(tris(2, t)) - uvs.col(tris(0, t)));
      const float x = p.x() * kSize - 0.5f, y = p.y() * kSize - 0.5f;
      const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
      for (int dy = 0; dy < 2; ++dy) {
        for (int dx = 0; dx < 2; ++dx) {
          ASSERT_EQ(img->at<uint8_t>(y0 + dy, x0 + dx), charts[t]) << "triangle " << t;
        }
      }
    }
  }
  EXPECT_EQ(img->at<uint8_t>(50, 50), kNoChart);
  o.dilate_texels = 2;
  auto dil = RasterizeCharts(uvs, tris, charts, kSize, o);
  ASSERT_TRUE(dil.ok());
  EXPECT_GT(cv::countNonZero(*dil != kNoChart), cv::countNonZero(*img != kNoChart));
  // Dilation never overwrites a chart texel.
  cv::Mat changed = (*img != kNoChart) & (*img != *dil);
  EXPECT_EQ(cv::countNonZero(changed), 0);
  auto bad = RasterizeCharts(uvs, tris, {0}, kSize);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("2 triangles but 1 chart ids"));
}

TEST(ChartsTest, TemplateHeadChartsDoNotOverlap) {
  auto head = head::LoadTemplateHead();
  ASSERT_TRUE(head.ok()) << head.status();
  auto charts = ChartOfTriangle(*head);
  ASSERT_TRUE(charts.ok()) << charts.status();
  int counts[3] = {0, 0, 0};
  for (uint8_t c : *charts) {
    ASSERT_LT(c, 3);
    ++counts[c];
  }
  EXPECT_GT(counts[kFaceChart], 800);
  EXPECT_GT(counts[kScalpChart], 100);
  EXPECT_GT(counts[kTongueChart], 10);
  // Each chart alone covers texels; together no texel is lost, i.e. no two charts'
  // conservative footprints overlap at 1024^2.
  constexpr int kSize = 1024;
  ChartRasterOptions o;
  o.dilate_texels = 0;
  auto all = RasterizeCharts(head->uvs, head->triangles, *charts, kSize, o);
  ASSERT_TRUE(all.ok());
  int total_single = 0;
  for (uint8_t c = 0; c < 3; ++c) {
    std::vector<uint8_t> only(charts->size());
    for (size_t t = 0; t < only.size(); ++t) only[t] = (*charts)[t] == c ? c : kNoChart;
    auto one = RasterizeCharts(head->uvs, head->triangles, only, kSize, o);
    ASSERT_TRUE(one.ok());
    const int n = cv::countNonZero(*one == c);
    EXPECT_EQ(n, cv::countNonZero(*all == c)) << "chart " << int(c);
    total_single += n;
  }
  EXPECT_EQ(total_single, cv::countNonZero(*all != kNoChart));
  // Every texel a bilinear lookup inside any head triangle reads carries that triangle's
  // chart (random points, fixed seed).
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> uni(0.f, 1.f);
  for (int t = 0; t < head->num_triangles(); ++t) {
    for (int i = 0; i < 4; ++i) {
      float a = uni(rng), b = uni(rng);
      if (a + b > 1) a = 1 - a, b = 1 - b;
      const Eigen::Vector2f p0 = head->uvs.col(head->triangles(0, t));
      const Eigen::Vector2f p = p0 + a * (head->uvs.col(head->triangles(1, t)) - p0) +
                                b * (head->uvs.col(head->triangles(2, t)) - p0);
      const float x = p.x() * kSize - 0.5f, y = p.y() * kSize - 0.5f;
      const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
      for (int dy = 0; dy < 2; ++dy) {
        for (int dx = 0; dx < 2; ++dx) {
          const int xx = std::clamp(x0 + dx, 0, kSize - 1), yy = std::clamp(y0 + dy, 0, kSize - 1);
          ASSERT_EQ(all->at<uint8_t>(yy, xx), (*charts)[t]) << "triangle " << t;
        }
      }
    }
  }
}

TEST(MetricsTest, IdenticalImages) {
  cv::Mat a(40, 50, CV_8UC3);
  cv::randu(a, 0, 256);
  auto psnr = MaskedPsnr(a, a);
  ASSERT_TRUE(psnr.ok());
  EXPECT_TRUE(std::isinf(*psnr));
  auto ssim = MaskedSsim(a, a);
  ASSERT_TRUE(ssim.ok());
  EXPECT_NEAR(*ssim, 1.0, 1e-9);
}

TEST(MetricsTest, KnownNoiseSigmaGivesExpectedPsnr) {
  cv::theRNG().state = 42;
  cv::Mat a(256, 256, CV_32FC3, cv::Scalar(0.5, 0.5, 0.5));
  cv::Mat noise(256, 256, CV_32FC3);
  constexpr double kSigma = 0.02;  // well inside [0, 1] around 0.5: no clipping
  cv::randn(noise, 0, kSigma);
  cv::Mat b = a + noise;
  cv::Mat mask = cv::Mat::zeros(256, 256, CV_8UC1);
  mask(cv::Rect(0, 0, 128, 256)).setTo(1);
  auto psnr = MaskedPsnr(a, b, mask);
  ASSERT_TRUE(psnr.ok());
  EXPECT_NEAR(*psnr, 20 * std::log10(1.0 / kSigma), kPsnrTolDb);  // 33.98 dB
  // 8-bit: sigma 5 of 255.
  cv::Mat a8(128, 128, CV_8UC1, cv::Scalar(128)), n8(128, 128, CV_32FC1), b8;
  cv::randn(n8, 0, 5.0);
  cv::Mat tmp;
  a8.convertTo(tmp, CV_32F);
  tmp += n8;
  tmp.convertTo(b8, CV_8U);  // rounding adds 1/12 to the variance
  auto psnr8 = MaskedPsnr(a8, b8);
  ASSERT_TRUE(psnr8.ok());
  EXPECT_NEAR(*psnr8, 10 * std::log10(255.0 * 255.0 / (25.0 + 1.0 / 12)), kPsnrTolDb);
  auto ssim = MaskedSsim(a, b, mask);
  ASSERT_TRUE(ssim.ok());
  EXPECT_LT(*ssim, 0.99);
  EXPECT_GT(*ssim, 0.0);
}

TEST(MetricsTest, SsimIgnoresPixelsOutsideTheMask) {
  cv::theRNG().state = 5;
  cv::Mat a(64, 64, CV_32FC3), b;
  cv::randu(a, 0.f, 1.f);
  cv::GaussianBlur(a, a, cv::Size(5, 5), 1.0);
  b = a.clone();
  cv::Mat mask = cv::Mat::zeros(64, 64, CV_8UC1);
  mask(cv::Rect(0, 0, 32, 64)).setTo(1);
  b(cv::Rect(32, 0, 32, 64)).setTo(cv::Scalar(0, 0, 0));  // garbage right next to the mask
  auto ssim = MaskedSsim(a, b, mask);
  ASSERT_TRUE(ssim.ok());
  EXPECT_NEAR(*ssim, 1.0, 1e-9);
  auto psnr = MaskedPsnr(a, b, mask);
  ASSERT_TRUE(psnr.ok());
  EXPECT_TRUE(std::isinf(*psnr));
}

TEST(MetricsTest, BadInput) {
  cv::Mat a(8, 8, CV_8UC3, cv::Scalar(0)), b(8, 9, CV_8UC3, cv::Scalar(0));
  auto s = MaskedPsnr(a, b);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("differ in size or type"));
  auto m = MaskedSsim(a, a, cv::Mat::zeros(8, 8, CV_8UC1));
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), HasSubstr("selects no pixel"));
  cv::Mat d(8, 8, CV_64FC3, cv::Scalar(0));
  auto t = MaskedPsnr(d, d);
  EXPECT_THAT(t.status().message(), HasSubstr("CV_8UC1/3 or CV_32FC1/3"));
}

}  // namespace
}  // namespace avatar::texture
