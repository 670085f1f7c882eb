// Int8 inference (DeepfakeModel::Int8, quantized.h) against the float model it came from:
// a default-architecture 64² deepfake briefly trained on the toy domains, calibrated on one
// set of images and scored on others.
#include <cmath>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "common/deepfake/model.h"
#include "common/deepfake/toy_domains.h"
#include "common/deepfake/trainer.h"

namespace avatar::deepfake {
namespace {

using testing::DrawToyFaces;
using testing::RandomToyPoses;
using testing::ToyStyle;

const DeepfakeModel& Trained() {
  static const DeepfakeModel* model = [] {
    TrainOptions t;
    t.model.resolution = 64;  // default widths: 256-channel stages, residual blocks
    t.batch_size = 4;
    t.max_steps = 60;
    t.learning_rate = 5e-4;  // far from converged, but with outputs that follow the input
    t.checkpoint_every = 0;
    t.preview_every = 0;
    TrainingData data;
    data.a = DrawToyFaces(RandomToyPoses(16, 1), 64, ToyStyle::kA);
    data.b = DrawToyFaces(RandomToyPoses(16, 2), 64, ToyStyle::kB);
    auto trainer = Trainer::Create(t, data);
    EXPECT_TRUE(trainer.ok()) << trainer.status();
    EXPECT_TRUE((*trainer)->Run(nullptr).ok());
    auto bytes = (*trainer)->ExportModel();
    EXPECT_TRUE(bytes.ok()) << bytes.status();
    auto m = DeepfakeModel::FromBytes(*bytes);
    EXPECT_TRUE(m.ok()) << m.status();
    return m->release();
  }();
  return *model;
}

double Psnr(const std::vector<cv::Mat>& a, const std::vector<cv::Mat>& b) {
  double se = 0, n = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    se += cv::norm(a[i], b[i], cv::NORM_L2SQR);
    n += static_cast<double>(a[i].total() * a[i].channels());
  }
  return 10 * std::log10(255.0 * 255.0 / (se / n));
}

double SpreadPsnr(const std::vector<cv::Mat>& a) {
  cv::Mat mean = cv::Mat::zeros(a[0].size(), CV_64FC3);
  for (const cv::Mat& m : a) cv::accumulate(m, mean);
  mean /= static_cast<double>(a.size());
  std::vector<cv::Mat> means;
  for (size_t i = 0; i < a.size(); ++i) {
    cv::Mat m8;
    mean.convertTo(m8, CV_8UC3);
    means.push_back(m8);
  }
  return Psnr(a, means);
}

std::vector<cv::Mat> BothDomains(int n, unsigned seed) {
  std::vector<cv::Mat> out = DrawToyFaces(RandomToyPoses(n, seed), 64, ToyStyle::kA);
  for (cv::Mat& m : DrawToyFaces(RandomToyPoses(n, seed + 100), 64, ToyStyle::kB)) {
    out.push_back(m);
  }
  return out;
}

// Latents' int8 error: RMS of the difference over the float latents' RMS, and the lowest
// per-frame cosine similarity.
double LatentError(const Latents& f, const Latents& q) { return (q - f).norm() / f.norm(); }
double WorstCosine(const Latents& f, const Latents& q) {
  double worst = 1;
  for (Eigen::Index i = 0; i < f.rows(); ++i) {
    worst = std::min<double>(worst, f.row(i).dot(q.row(i)) / (f.row(i).norm() * q.row(i).norm()));
  }
  return worst;
}

// E, each decoder on its own domain (the layers a swap runs), then E again on those
// outputs, as the regressor's chain does. The briefly trained model's outputs vary little
// between inputs, so the bounds are on the signal, not on its spread; a wrong layer in the
// int8 walk (a missing residual add, a slope, the shuffle's channel order) fails them.
// One configuration's errors against the float model, over both domains.
struct ChainError {
  double worst_psnr = 1e9;         // decoded images, dB
  double worst_second_latent = 0;  // relative error of E on the decoded images
};

ChainError CheckAgainstFloat(const Int8Options& o) {
  const DeepfakeModel& f = Trained();
  const bool encoder = o.quantize_encoder;
  auto q = f.Int8(BothDomains(16, 3), o);
  EXPECT_TRUE(q.ok()) << q.status();
  if (!q.ok()) return {};
  EXPECT_TRUE((*q)->is_int8());
  EXPECT_FALSE(f.is_int8());
  ChainError worst;
  for (const ToyStyle style : {ToyStyle::kA, ToyStyle::kB}) {
    SCOPED_TRACE(style == ToyStyle::kA ? "domain A" : "domain B");
    const std::vector<cv::Mat> frames = DrawToyFaces(RandomToyPoses(16, 4), 64, style);
    auto zf = f.Encode(frames, 8);
    auto zq = (*q)->Encode(frames, 8);
    EXPECT_TRUE(zf.ok() && zq.ok());
    if (!zf.ok() || !zq.ok()) return {};
    const bool a = style == ToyStyle::kA;
    auto rf = a ? f.DecodeA(*zf, 8) : f.DecodeB(*zf, 8);
    auto rq = a ? (*q)->DecodeA(*zq, 8) : (*q)->DecodeB(*zq, 8);
    EXPECT_TRUE(rf.ok() && rq.ok());
    if (!rf.ok() || !rq.ok()) return {};
    auto cf = f.Encode(*rf, 8);
    auto cq = (*q)->Encode(*rq, 8);
    EXPECT_TRUE(cf.ok() && cq.ok());
    if (!cf.ok() || !cq.ok()) return {};
    const double psnr = Psnr(*rf, *rq);
    std::printf("%s, Winograd from %d channels, %s: int8 vs float: latent %.4f (worst cosine "
                "%.5f), decoded %.1f dB (the float outputs' spread: %.1f dB), second latent "
                "%.4f (%.5f)\n",
                encoder ? "int8 E" : "float E", o.winograd_min_channels, a ? "A" : "B",
                LatentError(*zf, *zq), WorstCosine(*zf, *zq), psnr, SpreadPsnr(*rf),
                LatentError(*cf, *cq), WorstCosine(*cf, *cq));
    if (encoder) {
      EXPECT_LT(LatentError(*zf, *zq), 0.1);
      EXPECT_GT(WorstCosine(*zf, *zq), 0.99);
    } else {
      EXPECT_LT(LatentError(*zf, *zq), 1e-5);  // the float encoder
    }
    EXPECT_GT(psnr, 40.0);
    EXPECT_LT(LatentError(*cf, *cq), encoder ? 0.1 : 0.03);
    EXPECT_GT(WorstCosine(*cf, *cq), encoder ? 0.99 : 0.999);
    worst.worst_psnr = std::min(worst.worst_psnr, psnr);
    worst.worst_second_latent = std::max(worst.worst_second_latent, LatentError(*cf, *cq));
  }
  return worst;
}

// E, each decoder on its own domain (the layers a swap runs), then E again on those
// outputs, as the regressor's chain does. The briefly trained model's outputs vary little
// between inputs, so the bounds are on the signal, not on its spread; a wrong layer in the
// int8 walk (a missing residual add, a slope, the shuffle's channel order) fails them.
TEST(QuantizedTest, Int8FollowsTheFloatModel) {
  for (const bool encoder : {false, true}) {
    SCOPED_TRACE(encoder ? "int8 encoder and decoders" : "int8 decoders");
    Int8Options o;
    o.quantize_encoder = encoder;
    CheckAgainstFloat(o);
  }
}

// The 64² decoders' 3x3 convolutions have 32-256 input channels: with no Winograd layer all
// run in int8, at the default (128) the first four of their eight in float, at 1 every one
// (only the 1x1 output convolution stays int8). Every configuration follows the float model
// (CheckAgainstFloat's bounds); with all of them in float the decoded images and the second
// latents are closer to it than with none. (The default is not ordered between the two: on
// this model its decoder A scored 45.6 dB against the all-int8 46.1, the error of the
// 32-64-channel int8 layers it keeps being most of the total.)
TEST(QuantizedTest, WinogradLayersFollowTheFloatModel) {
  ChainError e[3];
  const int min_channels[3] = {0, 128, 1};
  for (int i = 0; i < 3; ++i) {
    SCOPED_TRACE(min_channels[i]);
    Int8Options o;
    o.winograd_min_channels = min_channels[i];
    e[i] = CheckAgainstFloat(o);
  }
  EXPECT_GT(e[2].worst_psnr, e[0].worst_psnr + 3);
  EXPECT_LT(e[2].worst_second_latent, e[0].worst_second_latent);
}

TEST(QuantizedTest, CalibrationRoundTripsAndRebuildsTheSameModel) {
  const DeepfakeModel& f = Trained();
  for (const auto& [encoder, winograd] : {std::pair{false, 128}, {true, 128}, {false, 0}}) {
    Int8Options o;
    o.quantize_encoder = encoder;
    o.winograd_min_channels = winograd;
    auto q = f.Int8(BothDomains(8, 8), o);
    ASSERT_TRUE(q.ok()) << q.status();
    auto text = (*q)->Int8Calibration();
    ASSERT_TRUE(text.ok()) << text.status();
    auto again = f.Int8FromCalibration(*text);
    ASSERT_TRUE(again.ok()) << again.status();
    EXPECT_EQ(*(*again)->Int8Calibration(), *text);
    const std::vector<cv::Mat> frames = BothDomains(4, 9);
    auto a = (*q)->SwapToB(frames, 4);
    auto b = (*again)->SwapToB(frames, 4);
    ASSERT_TRUE(a.ok() && b.ok());
    for (size_t i = 0; i < a->size(); ++i) EXPECT_EQ(cv::norm((*a)[i], (*b)[i], cv::NORM_INF), 0);
    auto za = (*q)->Encode(frames, 4);
    auto zb = (*again)->Encode(frames, 4);
    ASSERT_TRUE(za.ok() && zb.ok());
    EXPECT_EQ((*za - *zb).norm(), 0);
  }
}

// A calibration written before the Winograd layers (no winograd_min_channels) rebuilds the
// all-int8 model it came from.
TEST(QuantizedTest, OlderCalibrationRunsEveryConvolutionInInt8) {
  const DeepfakeModel& f = Trained();
  Int8Options o;
  o.winograd_min_channels = 0;
  auto q = f.Int8(BothDomains(8, 11), o);
  ASSERT_TRUE(q.ok()) << q.status();
  const std::string text = *(*q)->Int8Calibration();
  const std::string key = ",\"winograd_min_channels\":0";
  const size_t at = text.find(key);
  ASSERT_NE(at, std::string::npos) << text.substr(0, 200);
  std::string older = text, hybrid = text;
  older.erase(at, key.size());
  hybrid.replace(at, key.size(), ",\"winograd_min_channels\":128");
  auto old_model = f.Int8FromCalibration(older);
  ASSERT_TRUE(old_model.ok()) << old_model.status();
  auto hybrid_model = f.Int8FromCalibration(hybrid);
  ASSERT_TRUE(hybrid_model.ok()) << hybrid_model.status();
  const std::vector<cv::Mat> frames = BothDomains(4, 12);
  auto a = (*q)->SwapToB(frames, 4);
  auto b = (*old_model)->SwapToB(frames, 4);
  auto c = (*hybrid_model)->SwapToB(frames, 4);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  double hybrid_difference = 0;
  for (size_t i = 0; i < a->size(); ++i) {
    EXPECT_EQ(cv::norm((*a)[i], (*b)[i], cv::NORM_INF), 0);
    hybrid_difference += cv::norm((*a)[i], (*c)[i], cv::NORM_L1);
  }
  EXPECT_GT(hybrid_difference, 0);  // the key is read: 128 is another model
}

TEST(QuantizedTest, BadCalibrationText) {
  const DeepfakeModel& f = Trained();
  auto q = f.Int8(BothDomains(4, 10));
  ASSERT_TRUE(q.ok()) << q.status();
  const std::string good = *(*q)->Int8Calibration();
  EXPECT_EQ(f.Int8Calibration().status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ((*q)->Int8FromCalibration(good).status().code(),
            absl::StatusCode::kFailedPrecondition);
  const std::pair<std::string, std::string> edits[] = {
      {"\"version\":1", "\"version\":2"},
      {"\"version\":1", "\"version\":\"one\""},
      {"avatar-deepfake-int8-calibration", "something else"},
      {"\"decoder_a\":[[", "\"decoder_a\":[[1,0],["},  // one range too many, and lo > hi
      {"\"decoder_b\"", "\"decoder_c\""},
  };
  for (const auto& [from, to] : edits) {
    std::string bad = good;
    const size_t at = bad.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    bad.replace(at, from.size(), to);
    auto r = f.Int8FromCalibration(bad);
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << to << ": " << r.status();
  }
  EXPECT_EQ(f.Int8FromCalibration("{not json").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(f.Int8FromCalibration("").status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(QuantizedTest, CalibrationOnOtherImagesStillCoversTheRange) {
  // Calibrated on B-domain images only, the encoder still meets A frames at run time: values
  // outside the calibrated range clamp, which must degrade gracefully, not break.
  const DeepfakeModel& f = Trained();
  auto q = f.Int8(DrawToyFaces(RandomToyPoses(8, 5), 64, ToyStyle::kB));
  ASSERT_TRUE(q.ok()) << q.status();
  const std::vector<cv::Mat> frames = DrawToyFaces(RandomToyPoses(8, 6), 64, ToyStyle::kA);
  auto sf = f.SwapToB(frames, 8);
  auto sq = (*q)->SwapToB(frames, 8);
  ASSERT_TRUE(sf.ok() && sq.ok());
  EXPECT_GT(Psnr(*sf, *sq), 20.0);
}

TEST(QuantizedTest, BadInput) {
  const DeepfakeModel& f = Trained();
  EXPECT_EQ(f.Int8({}).status().code(), absl::StatusCode::kInvalidArgument);
  Int8Options o;
  o.max_calibration_images = 0;
  const std::vector<cv::Mat> one = DrawToyFaces(RandomToyPoses(1, 7), 64, ToyStyle::kA);
  EXPECT_EQ(f.Int8(one, o).status().code(), absl::StatusCode::kInvalidArgument);
  Int8Options negative;
  negative.winograd_min_channels = -1;
  EXPECT_EQ(f.Int8(one, negative).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(f.Int8({cv::Mat()}).status().code(), absl::StatusCode::kInvalidArgument);
  auto q = f.Int8(one);
  ASSERT_TRUE(q.ok()) << q.status();
  EXPECT_EQ((*q)->Int8(one).status().code(), absl::StatusCode::kFailedPrecondition);
  // The int8 model checks its inputs as the float one does.
  EXPECT_EQ((*q)->Encode(one, 0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ((*q)->DecodeB(Latents(2, 3)).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace avatar::deepfake
