// Turntable of the real template head (common/head) and its ObjectStore dataset round trip.
#include "common/render/turntable.h"

#include <cmath>
#include <cstdlib>
#include <set>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "common/head/landmarks68.h"
#include "common/head/template_head.h"
#include "common/objstore/memory_object_store.h"
#include "common/render/image_io.h"
#include "common/render/turntable_dataset.h"

namespace avatar::render {
namespace {

using ::testing::HasSubstr;

constexpr double kMaxUvRoundTripError = 1.0 / 65535;
constexpr double kMaxColorRoundTripError = 0.5 / 255 + 1e-6;
constexpr int kMinFrontalVisibleLandmarks = 60;
constexpr double kMaxPixelError = 1e-3;

const head::HeadMesh& Head() {
  static const head::HeadMesh* mesh = [] {
    auto m = head::LoadTemplateHead();
    EXPECT_TRUE(m.ok()) << m.status();
    return m.ok() ? new head::HeadMesh(*std::move(m)) : new head::HeadMesh();
  }();
  return *mesh;
}

TurntableOptions SmallOptions() {
  TurntableOptions o;
  o.count = 15;  // 3 pitch x 5 yaw: yaw -80, -40, 0, 40, 80
  o.resolution = 96;
  return o;
}

const TurntableSample* Find(const std::vector<TurntableSample>& samples, double yaw,
                            double pitch) {
  for (const auto& s : samples) {
    if (std::abs(s.view.yaw_deg - yaw) < 1e-9 && std::abs(s.view.pitch_deg - pitch) < 1e-9) {
      return &s;
    }
  }
  return nullptr;
}

TEST(TurntableGridTest, DefaultIsEightPitchByTwentyFiveYaw) {
  const TurntableOptions o;
  const std::vector<TurntableView> grid = TurntableGrid(o);
  ASSERT_EQ(grid.size(), 200u);
  std::set<double> pitches, yaws;
  for (const auto& v : grid) {
    pitches.insert(v.pitch_deg);
    yaws.insert(v.yaw_deg);
  }
  EXPECT_EQ(pitches.size(), 8u);
  EXPECT_EQ(yaws.size(), 25u);
  EXPECT_DOUBLE_EQ(*pitches.begin(), -20);
  EXPECT_DOUBLE_EQ(*pitches.rbegin(), 20);
  EXPECT_DOUBLE_EQ(*yaws.begin(), -80);
  EXPECT_DOUBLE_EQ(*yaws.rbegin(), 80);

  TurntableOptions prime;
  prime.count = 37;
  const auto views = TurntableGrid(prime);
  ASSERT_EQ(views.size(), 37u);
  std::set<double> prime_pitches;
  for (const auto& v : views) {
    prime_pitches.insert(v.pitch_deg);
    EXPECT_GE(v.yaw_deg, -80);
    EXPECT_LE(v.yaw_deg, 80);
  }
  EXPECT_GE(prime_pitches.size(), 2u) << "pitch must vary too, not only yaw";

  TurntableOptions one;
  one.count = 1;
  ASSERT_EQ(TurntableGrid(one).size(), 1u);
  EXPECT_DOUBLE_EQ(TurntableGrid(one)[0].yaw_deg, 0);
}

TEST(TurntableTest, HeadTurntableHasPosesImagesAndLandmarks) {
  ASSERT_GT(Head().num_vertices(), 0);
  auto scene = HeadTurntableScene(Head());
  ASSERT_TRUE(scene.ok()) << scene.status();
  auto samples = RenderTurntableSamples(*scene, SmallOptions());
  ASSERT_TRUE(samples.ok()) << samples.status();
  ASSERT_EQ(samples->size(), 15u);

  for (const TurntableSample& s : *samples) {
    ASSERT_EQ(s.landmarks.size(), 68u);
    ASSERT_EQ(s.color.width, 96);
    ASSERT_EQ(s.uv.channels, 2);
    // The pose is exact: projecting the stored 3D landmark with the stored camera gives
    // the stored pixel.
    for (int k = 0; k < 68; ++k) {
      const Eigen::Vector2d px =
          s.camera.ProjectCam(s.camera.cam_from_world * s.landmarks_head[k].cast<double>());
      ASSERT_NEAR(px.x(), s.landmarks[k].pixel.x(), kMaxPixelError);
      ASSERT_NEAR(px.y(), s.landmarks[k].pixel.y(), kMaxPixelError);
    }
    // The head's +Z (out of the face) in the camera frame follows yaw and pitch.
    const Eigen::Vector3d face_dir = s.camera.cam_from_world.linear() * Eigen::Vector3d::UnitZ();
    const double yaw = s.view.yaw_deg * M_PI / 180, pitch = s.view.pitch_deg * M_PI / 180;
    EXPECT_NEAR(face_dir.x(), std::sin(yaw), 1e-9);  // image right for yaw > 0
    EXPECT_NEAR(face_dir.y(), -std::sin(pitch) * std::cos(yaw), 1e-9);  // image up for pitch > 0
    EXPECT_NEAR(face_dir.z(), -std::cos(pitch) * std::cos(yaw), 1e-9);
  }

  const TurntableSample* front = Find(*samples, 0, 0);
  ASSERT_NE(front, nullptr);
  int visible = 0;
  for (const auto& lm : front->landmarks) visible += lm.visible;
  EXPECT_GE(visible, kMinFrontalVisibleLandmarks);
  // Nose tip (30) is visible and its pixel shows the nose region.
  const ProjectedLandmark& tip = front->landmarks[30];
  ASSERT_TRUE(tip.visible);
  const int tx = std::lround(tip.pixel.x()), ty = std::lround(tip.pixel.y());
  EXPECT_EQ(front->labels.at(tx, ty)[0], static_cast<int>(head::Region::kNose));
  EXPECT_EQ(front->uv_mask.at(tx, ty)[0], 1);
  // The frontal view shows the face's regions.
  std::set<int> labels(front->labels.data.begin(), front->labels.data.end());
  for (head::Region r : {head::Region::kNose, head::Region::kEyeLeft, head::Region::kEyeRight,
                         head::Region::kUpperLip, head::Region::kLowerLip}) {
    EXPECT_TRUE(labels.count(static_cast<int>(r))) << head::RegionName(r);
  }

  // Turned 80 degrees toward the subject's left (+X goes away from the camera): the left
  // eye's outer corner (45) is hidden, the right eye's (36) is seen, and vice versa.
  const TurntableSample* left = Find(*samples, 80, 0);
  const TurntableSample* right = Find(*samples, -80, 0);
  ASSERT_NE(left, nullptr);
  ASSERT_NE(right, nullptr);
  EXPECT_FALSE(left->landmarks[45].visible);
  EXPECT_TRUE(left->landmarks[36].visible);
  EXPECT_FALSE(right->landmarks[36].visible);
  EXPECT_TRUE(right->landmarks[45].visible);

  if (const char* dir = std::getenv("AVATAR_TURNTABLE_DUMP")) {
    for (const TurntableSample& s : *samples) {
      ImageF uv3(s.uv.width, s.uv.height, 3);
      for (int i = 0; i < s.uv.width * s.uv.height; ++i) {
        uv3.data[i * 3] = s.uv.data[i * 2];
        uv3.data[i * 3 + 1] = s.uv.data[i * 2 + 1];
      }
      ImageF lm = s.color;
      for (const auto& l : s.landmarks) {
        const int x = std::lround(l.pixel.x()), y = std::lround(l.pixel.y());
        if (x < 0 || y < 0 || x >= lm.width || y >= lm.height) continue;
        float* p = lm.at(x, y);
        p[0] = l.visible ? 0.f : 1.f;
        p[1] = l.visible ? 1.f : 0.f;
        p[2] = 0;
      }
      const std::string base = std::string(dir) + "/tt_" + std::to_string(s.index);
      ASSERT_TRUE(WriteFile(base + "_color.png", *EncodePng(lm)).ok());
      ASSERT_TRUE(WriteFile(base + "_seg.png", *EncodePng(s.segmentation)).ok());
      ASSERT_TRUE(WriteFile(base + "_uv.png", *EncodePng(uv3)).ok());
    }
  }
}

TEST(TurntableDatasetTest, WriteThenReadRoundTrips) {
  ASSERT_GT(Head().num_vertices(), 0);
  auto scene = HeadTurntableScene(Head());
  ASSERT_TRUE(scene.ok()) << scene.status();
  TurntableOptions o = SmallOptions();
  o.count = 4;
  o.resolution = 48;
  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  double last_progress = 0;
  auto info = WriteTurntableDataset(*scene, o, store.get(), "users/u1/turntable", nullptr,
                                    [&](double f, const std::string&) { last_progress = f; });
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->key, "users/u1/turntable/manifest.json");
  EXPECT_DOUBLE_EQ(last_progress, 1.0);

  auto ds = ReadTurntableManifest(store.get(), "users/u1/turntable");
  ASSERT_TRUE(ds.ok()) << ds.status();
  ASSERT_EQ(ds->samples.size(), 4u);
  EXPECT_EQ(ds->width, 48);
  ASSERT_EQ(ds->regions.size(), static_cast<size_t>(head::kNumRegions));
  EXPECT_EQ(ds->regions[static_cast<int>(head::Region::kNose)].name,
            head::RegionName(head::Region::kNose));

  auto expected = RenderTurntableSamples(*scene, o);
  ASSERT_TRUE(expected.ok());
  for (size_t i = 0; i < ds->samples.size(); ++i) {
    const TurntableSample& want = (*expected)[i];
    const TurntableSampleInfo& meta = ds->samples[i];
    EXPECT_DOUBLE_EQ(meta.view.yaw_deg, want.view.yaw_deg);
    EXPECT_DOUBLE_EQ(meta.view.pitch_deg, want.view.pitch_deg);
    EXPECT_TRUE(meta.camera.cam_from_world.isApprox(want.camera.cam_from_world, 1e-12));
    EXPECT_DOUBLE_EQ(meta.camera.fx, want.camera.fx);
    auto got = ReadTurntableSample(store.get(), meta);
    ASSERT_TRUE(got.ok()) << got.status();
    ASSERT_EQ(got->landmarks.size(), 68u);
    for (int k = 0; k < 68; ++k) {
      EXPECT_EQ(got->landmarks[k].visible, want.landmarks[k].visible);
      EXPECT_FLOAT_EQ(got->landmarks[k].pixel.x(), want.landmarks[k].pixel.x());
      EXPECT_FLOAT_EQ(got->landmarks_head[k].z(), want.landmarks_head[k].z());
    }
    EXPECT_EQ(got->labels.data, want.labels.data);
    EXPECT_EQ(got->uv_mask.data, want.uv_mask.data);
    for (size_t p = 0; p < want.uv.data.size(); ++p) {
      ASSERT_NEAR(got->uv.data[p], std::clamp(want.uv.data[p], 0.f, 1.f), kMaxUvRoundTripError);
    }
    for (size_t p = 0; p < want.color.data.size(); ++p) {
      ASSERT_NEAR(got->color.data[p], std::clamp(want.color.data[p], 0.f, 1.f),
                  kMaxColorRoundTripError);
    }
  }

  // A missing or incomplete dataset has no manifest.
  auto missing = ReadTurntableManifest(store.get(), "users/u2/turntable");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("users/u2/turntable/manifest.json"));
  ASSERT_TRUE(store->Put("users/u3/turntable/manifest.json", "{\"format\": 3}").ok());
  auto corrupt = ReadTurntableManifest(store.get(), "users/u3/turntable");
  EXPECT_EQ(corrupt.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(corrupt.status().message(), HasSubstr("not a valid turntable manifest"));
}

TEST(TurntableTest, RejectsBadOptionsAndHonoursCancel) {
  auto scene = HeadTurntableScene(Head());
  ASSERT_TRUE(scene.ok()) << scene.status();
  TurntableOptions bad = SmallOptions();
  bad.pitch_min_deg = 30;
  auto r = RenderTurntableSamples(*scene, bad);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("pitch range [30, 20] must be ordered"));

  CancelToken cancel;
  cancel.Cancel();
  r = RenderTurntableSamples(*scene, SmallOptions(), &cancel);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kCancelled);

  std::unique_ptr<ObjectStore> store = NewMemoryObjectStore();
  auto w = WriteTurntableDataset(*scene, SmallOptions(), store.get(), "bad//prefix");
  EXPECT_EQ(w.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(w.status().message(), HasSubstr("turntable prefix"));
}

}  // namespace
}  // namespace avatar::render
