#include "common/motion/random_rig_set.h"

#include <cmath>
#include <memory>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/head/template_head.h"
#include "common/motion/segset_dataset.h"
#include "common/objstore/memory_object_store.h"

namespace avatar::motion {
namespace {

using ::testing::HasSubstr;

constexpr int kStatSamples = 1000;
constexpr int kRenderSamples = 20;
constexpr float kPngTol = 0.5f / 255.f + 1e-6f;   // 8-bit PNG quantisation
constexpr double kMinFaceFraction = 0.10;          // head pixels in a 128² render
constexpr double kMinExactSegFraction = 0.95;  // interior pixels with the exact colour
constexpr double kLandmarkProjTolPx = 1e-2;       // float storage of pixel and point
constexpr int kMinYawForSide = 20;                 // deg: the nose is clearly off-centre

struct Fixture {
  head::HeadMesh head;
  rig::Rig rig;
};
const Fixture& F() {
  static const Fixture* f = [] {
    auto mesh = head::LoadTemplateHead();
    EXPECT_TRUE(mesh.ok()) << mesh.status();
    auto r = rig::BuildArkitRig(*mesh);
    EXPECT_TRUE(r.ok()) << r.status();
    return new Fixture{*std::move(mesh), *std::move(r)};
  }();
  return *f;
}

TEST(ShapeGroupTest, GroupsFollowArkitNames) {
  int sizes[kNumShapeGroups] = {};
  for (int s = 0; s < rig::kNumArkitShapes; ++s) ++sizes[static_cast<int>(ShapeGroupOf(s))];
  EXPECT_THAT(sizes, ::testing::ElementsAre(7, 7, 5, 4, 23, 5, 1));
  EXPECT_EQ(ShapeGroupOf(rig::kEyeBlinkRight), ShapeGroup::kEyeRight);
  EXPECT_EQ(ShapeGroupOf(rig::kNoseSneerLeft), ShapeGroup::kCheekNose);
  EXPECT_EQ(ShapeGroupOf(rig::kJawOpen), ShapeGroup::kJaw);
}

TEST(SampleRigParametersTest, SparsityAndPoseBoundsOver1000Samples) {
  RandomRigSetOptions o;
  o.count = kStatSamples;
  o.seed = 42;
  auto samples = SampleRigParameters(o);
  ASSERT_TRUE(samples.ok()) << samples.status();
  ASSERT_EQ(samples->size(), static_cast<size_t>(kStatSamples));
  std::array<int, kNumShapeGroups> max_seen{};
  double yaw_sq = 0;
  int nonzero = 0;
  for (const RigSample& s : *samples) {
    ASSERT_EQ(s.weights.size(), rig::kNumArkitShapes);
    std::array<int, kNumShapeGroups> active{};
    for (int k = 0; k < rig::kNumArkitShapes; ++k) {
      EXPECT_GE(s.weights[k], 0.f);
      EXPECT_LE(s.weights[k], 1.f);
      if (s.weights[k] > 0) {
        ++active[static_cast<int>(ShapeGroupOf(k))];
        ++nonzero;
      }
    }
    for (int g = 0; g < kNumShapeGroups; ++g) {
      EXPECT_LE(active[g], o.max_active[g]) << ShapeGroupName(static_cast<ShapeGroup>(g));
      max_seen[g] = std::max(max_seen[g], active[g]);
    }
    EXPECT_LE(std::abs(s.pitch_deg), 10.0);
    EXPECT_LE(std::abs(s.yaw_deg), 80.0);
    EXPECT_LE(std::abs(s.roll_deg), o.roll_max_deg);
    yaw_sq += s.yaw_deg * s.yaw_deg;
  }
  // Each group's limit is reached, so the sampler covers the whole allowed range.
  EXPECT_EQ(max_seen, o.max_active);
  // Mean active count per sample: sum of max/2 over the groups = 7.5.
  EXPECT_NEAR(static_cast<double>(nonzero) / kStatSamples, 7.5, 0.4);
  // N(0, 40) truncated at ±80 has a standard deviation of about 35.2 deg.
  EXPECT_NEAR(std::sqrt(yaw_sq / kStatSamples), 35.2, 3.0);

  auto again = SampleRigParameters(o);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ((*again)[517].weights, (*samples)[517].weights);
  EXPECT_EQ((*again)[517].yaw_deg, (*samples)[517].yaw_deg);
  o.seed = 43;
  auto other = SampleRigParameters(o);
  EXPECT_NE((*other)[517].weights, (*samples)[517].weights);
}

TEST(SampleRigParametersTest, RejectsBadOptions) {
  RandomRigSetOptions o;
  o.max_active[static_cast<int>(ShapeGroup::kMouth)] = 30;
  auto r = SampleRigParameters(o);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("max_active for group mouth must be in 0..23"));
  o = {};
  o.yaw_max_deg = 0;
  r = SampleRigParameters(o);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("random rig set yaw"));
  o = {};
  o.pitch_sigma_deg = std::nan("");
  EXPECT_EQ(SampleRigParameters(o).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(PosedHeadRendererTest, RejectsBadParameters) {
  auto r = PosedHeadRenderer::Create(F().head, F().rig, 64, 18, 0.8);
  ASSERT_TRUE(r.ok()) << r.status();
  RigSample p;
  p.weights = Eigen::VectorXf::Zero(51);
  SegSample out;
  absl::Status s = (*r)->Render(p, {}, &out);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("52 rows"));
  p.weights = Eigen::VectorXf::Zero(52);
  p.weights[3] = std::nanf("");
  s = (*r)->Render(p, {}, &out);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("NaN"));
  p.weights[3] = 0;
  p.yaw_deg = INFINITY;
  s = (*r)->Render(p, {}, &out);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("head pose is not finite"));
}

TEST(RandomRigSetTest, SmallSetRendersStoresAndReadsBack) {
  RandomRigSetOptions o;
  o.count = kRenderSamples;
  o.seed = 5;
  o.resolution = 128;
  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  int progress_calls = 0;
  double last_fraction = 0;
  auto info = WriteRandomRigSet(F().head, F().rig, o, store.get(), "sets/r1", nullptr,
                                [&](double f, const std::string&) {
                                  ++progress_calls;
                                  last_fraction = f;
                                });
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(progress_calls, kRenderSamples);
  EXPECT_DOUBLE_EQ(last_fraction, 1.0);

  auto ds = ReadSegSetManifest(store.get(), "sets/r1");
  ASSERT_TRUE(ds.ok()) << ds.status();
  EXPECT_EQ(ds->width, 128);
  ASSERT_EQ(ds->samples.size(), static_cast<size_t>(kRenderSamples));
  auto params = SampleRigParameters(o);
  ASSERT_TRUE(params.ok());
  int sided = 0;
  for (int i = 0; i < kRenderSamples; ++i) {
    const SegSampleInfo& info_i = ds->samples[i];
    EXPECT_EQ(info_i.params.weights, (*params)[i].weights);
    EXPECT_EQ(info_i.params.yaw_deg, (*params)[i].yaw_deg);
    ASSERT_EQ(info_i.landmarks.size(), 68u);
    ASSERT_EQ(info_i.landmarks_head.size(), 68u);
    for (int k = 0; k < 68; ++k) {
      const render::ProjectedLandmark& lm = info_i.landmarks[k];
      // The stored camera maps the stored (unposed) head point onto the stored pixel.
      const Eigen::Vector2d px = info_i.camera.ProjectCam(
          info_i.camera.cam_from_world * info_i.landmarks_head[k].cast<double>());
      EXPECT_NEAR(px.x(), lm.pixel.x(), kLandmarkProjTolPx);
      EXPECT_NEAR(px.y(), lm.pixel.y(), kLandmarkProjTolPx);
      EXPECT_TRUE(lm.in_front);
      EXPECT_GE(lm.pixel.x(), -0.5f);
      EXPECT_LT(lm.pixel.x(), 127.5f);
      EXPECT_GE(lm.pixel.y(), -0.5f);
      EXPECT_LT(lm.pixel.y(), 127.5f);
    }
    // The pose is applied: with yaw > 0 the nose tip (landmark 30) is right of centre.
    const double yaw = info_i.params.yaw_deg;
    if (std::abs(yaw) > kMinYawForSide) {
      ++sided;
      EXPECT_EQ(info_i.landmarks[30].pixel.x() > info_i.camera.cx, yaw > 0) << "sample " << i;
    }
    auto s = ReadSegSetSample(store.get(), info_i);
    ASSERT_TRUE(s.ok()) << s.status();
    ASSERT_EQ(s->labels.width, 128);
    int face = 0;
    for (int p = 0; p < 128 * 128; ++p) {
      const uint8_t l = s->labels.data[p];
      if (l == render::kBackgroundLabel) continue;
      ASSERT_LT(l, head::kNumRegions);
      ++face;
    }
    EXPECT_GT(face, kMinFaceFraction * 128 * 128) << "sample " << i;
    // Interior pixels of a region carry its T_seg colour (a few may hold a sub-pixel sliver
    // of a thin neighbouring region, e.g. an eyelid, in their antialiased colour).
    int checked = 0, matched = 0;
    for (int y = 1; y < 127; ++y) {
      for (int x = 1; x < 127; ++x) {
        const uint8_t l = s->labels.data[y * 128 + x];
        if (l == render::kBackgroundLabel || s->labels.data[y * 128 + x + 1] != l ||
            s->labels.data[y * 128 + x - 1] != l || s->labels.data[(y + 1) * 128 + x] != l ||
            s->labels.data[(y - 1) * 128 + x] != l) {
          continue;
        }
        const auto rgb = head::RegionColor(static_cast<head::Region>(l));
        bool same = true;
        for (int c = 0; c < 3; ++c) {
          same = same && std::abs(s->segmentation.at(x, y)[c] - rgb[c] / 255.f) <= kPngTol;
        }
        matched += same;
        ++checked;
      }
    }
    EXPECT_GT(checked, face / 2);
    EXPECT_GE(matched, kMinExactSegFraction * checked) << "sample " << i;
  }
  EXPECT_GT(sided, 0);  // the seed gives some turned heads
}

TEST(RandomRigSetTest, CancelStopsAndMissingManifestIsNotFound) {
  RandomRigSetOptions o;
  o.count = 3;
  o.resolution = 32;
  CancelToken cancel;
  cancel.Cancel();
  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  auto info = WriteRandomRigSet(F().head, F().rig, o, store.get(), "sets/c", &cancel);
  EXPECT_EQ(info.status().code(), absl::StatusCode::kCancelled);
  auto ds = ReadSegSetManifest(store.get(), "sets/c");
  EXPECT_EQ(ds.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(ds.status().message(), HasSubstr("sets/c/manifest.json"));

  ASSERT_TRUE(store->Put("sets/bad/manifest.json", R"({"format": "avatar.turntable/1"})").ok());
  ds = ReadSegSetManifest(store.get(), "sets/bad");
  EXPECT_EQ(ds.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(ds.status().message(), HasSubstr("expected avatar.segset/1"));
}

}  // namespace
}  // namespace avatar::motion
