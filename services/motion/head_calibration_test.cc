#include "services/motion/head_calibration.h"

#include <gtest/gtest.h>

#include "common/head/template_head.h"
#include "common/rig/arkit.h"

namespace avatar {
namespace {

// A black texture: the head renders as a dark silhouette, no face to detect. (A flat
// skin-coloured one is not enough: dlib finds the face in the shading of the geometry.)
render::Texture BlackTexture() {
  render::Texture t;
  t.width = t.height = 64;
  t.rgb.assign(64 * 64 * 3, 0.0f);
  return t;
}

class HeadCalibrationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto m = head::LoadTemplateHead();
    ASSERT_TRUE(m.ok()) << m.status();
    mesh_ = *std::move(m);
    auto r = rig::BuildArkitRig(mesh_);
    ASSERT_TRUE(r.ok()) << r.status();
    rig_ = *std::move(r);
  }
  head::HeadMesh mesh_;
  rig::Rig rig_;
};

TEST_F(HeadCalibrationTest, ABlackTextureFailsWithTheCount) {
  HeadCalibrationOptions o;
  o.renders = 12;
  fit::MarkerCalibrationReport rep;
  auto c = CalibrateHeadMarkers(mesh_, rig_, BlackTexture(), o, &rep);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kFailedPrecondition) << c.status();
  EXPECT_NE(c.status().message().find("found the face"), std::string::npos) << c.status();
  EXPECT_EQ(rep.samples, 12);
  EXPECT_EQ(rep.samples_used, 0);
}

TEST_F(HeadCalibrationTest, StopsWhenCancelled) {
  CancelToken cancel;
  cancel.Cancel();
  auto c = CalibrateHeadMarkers(mesh_, rig_, BlackTexture(), {}, nullptr, &cancel);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kCancelled);
}

TEST_F(HeadCalibrationTest, RejectsBadOptions) {
  HeadCalibrationOptions o;
  o.jaw_open_fraction = 2;
  EXPECT_EQ(CalibrateHeadMarkers(mesh_, rig_, BlackTexture(), o).status().code(),
            absl::StatusCode::kInvalidArgument);
  o = {};
  o.renders = -1;
  EXPECT_EQ(CalibrateHeadMarkers(mesh_, rig_, BlackTexture(), o).status().code(),
            absl::StatusCode::kInvalidArgument);
  render::Texture empty;
  EXPECT_EQ(CalibrateHeadMarkers(mesh_, rig_, empty, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace avatar
