#include <cstdio>
#include <cstring>
#include <unistd.h>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "common/gltf/gltf_export.h"
#include "common/gltf/gltf_load.h"
#include "common/gltf/gltf_validator.h"
#include "common/head/face_topology.h"
#include "common/head/template_head.h"

namespace avatar::gltf {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

constexpr float kRoundTripTolM = 1e-7f;

struct Fixture {
  head::HeadMesh mesh;
  rig::Rig rig;
};
const Fixture& F() {
  static const Fixture* f = [] {
    auto mesh = head::LoadTemplateHead();
    EXPECT_TRUE(mesh.ok()) << mesh.status();
    auto rig = rig::BuildArkitRig(*mesh);
    EXPECT_TRUE(rig.ok()) << rig.status();
    return new Fixture{std::move(mesh).value(), std::move(rig).value()};
  }();
  return *f;
}

std::string TempPath(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("avatar_gltf_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return (dir / name).string();
}

// The validator's JSON report; fails the test, never skips, when it cannot run.
nlohmann::json Validate(const std::string& file) {
  auto report = RunGltfValidator(file);
  if (!report.ok()) {
    ADD_FAILURE() << report.status();
    return {};
  }
  return *std::move(report);
}

void ExpectValid(const std::string& file) {
  const nlohmann::json report = Validate(file);
  ASSERT_TRUE(report.contains("issues")) << report.dump();
  const auto& issues = report["issues"];
  EXPECT_EQ(issues["numErrors"].get<int>(), 0) << issues.dump(1);
  EXPECT_EQ(issues["numWarnings"].get<int>(), 0) << issues.dump(1);
}

// Dense float VEC3 data of an accessor: plain, sparse, or implicit zeros.
Eigen::Matrix3Xf DecodeVec3(const tinygltf::Model& m, int accessor) {
  const auto& acc = m.accessors[accessor];
  Eigen::Matrix3Xf out = Eigen::Matrix3Xf::Zero(3, acc.count);
  auto at = [&](int view, size_t offset) {
    const auto& v = m.bufferViews[view];
    return m.buffers[v.buffer].data.data() + v.byteOffset + offset;
  };
  if (acc.bufferView >= 0) std::memcpy(out.data(), at(acc.bufferView, acc.byteOffset), acc.count * 12);
  if (acc.sparse.isSparse) {
    const auto* idx = reinterpret_cast<const uint32_t*>(at(acc.sparse.indices.bufferView, acc.sparse.indices.byteOffset));
    const auto* val = reinterpret_cast<const float*>(at(acc.sparse.values.bufferView, acc.sparse.values.byteOffset));
    for (int i = 0; i < acc.sparse.count; ++i) {
      out.col(idx[i]) = Eigen::Vector3f(val[3 * i], val[3 * i + 1], val[3 * i + 2]);
    }
  }
  return out;
}

// Removes this process's temporary GLBs at the end.
class TempCleanup : public ::testing::Environment {
 public:
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(fs::temp_directory_path() / ("avatar_gltf_test_" + std::to_string(::getpid())), ec);
  }
};
const auto* const kCleanup = ::testing::AddGlobalTestEnvironment(new TempCleanup);

RgbImage Gradient(int w, int h) {
  RgbImage img;
  img.width = w;
  img.height = h;
  img.rgb.resize(size_t(w) * h * 3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      uint8_t* px = &img.rgb[(size_t(y) * w + x) * 3];
      px[0] = uint8_t(x * 255 / w);
      px[1] = uint8_t(y * 255 / h);
      px[2] = 128;
    }
  }
  return img;
}

AvatarAnimation JawRamp(int keys) {
  AvatarAnimation a;
  a.name = "jaw_ramp";
  a.weights = Eigen::MatrixXf::Zero(rig::kNumArkitShapes, keys);
  for (int k = 0; k < keys; ++k) {
    a.times_s.push_back(k / 30.f);
    a.weights(rig::kJawOpen, k) = float(k) / (keys - 1);
    a.weights(rig::kMouthSmileLeft, k) = 0.5f;
    a.head_rotation.push_back(Eigen::Quaternionf(
        Eigen::AngleAxisf(0.3f * k / (keys - 1), Eigen::Vector3f::UnitY())));
    a.head_translation_m.emplace_back(0.f, 0.f, 0.01f * k);
  }
  return a;
}

TEST(GltfExportTest, TemplateWithoutTextureIsValidAndLoadsBack) {
  const std::string path = TempPath("template.glb");
  ASSERT_TRUE(ExportTemplateGlb(path).ok());
  ExpectValid(path);
  auto glb = LoadAvatarGlb(path);
  ASSERT_TRUE(glb.ok()) << glb.status();
  EXPECT_EQ(glb->num_vertices, F().mesh.num_vertices());
  ASSERT_EQ(glb->target_names.size(), 52u);
  EXPECT_EQ(glb->target_names[rig::kJawOpen], "jawOpen");
  EXPECT_FALSE(glb->has_texture);
  EXPECT_TRUE(glb->texture_image.empty());
  EXPECT_LT((glb->neutral - F().mesh.positions).cwiseAbs().maxCoeff(), kRoundTripTolM);
  EXPECT_LT((glb->jaw.pivot_head - F().rig.jaw_pivot_head).norm(), kRoundTripTolM);
  EXPECT_NEAR(glb->jaw.euler_xyz_rad[rig::kJawOpen].x(), F().rig.jaw_euler_rad[rig::kJawOpen].x(), 1e-6);
}

TEST(GltfExportTest, SegmentationTexturedTemplateIsValid) {
  const std::string path = TempPath("template_seg.glb");
  ASSERT_TRUE(ExportTemplateGlb(path, /*segmentation_texture=*/true).ok());
  ExpectValid(path);
  auto glb = LoadAvatarGlb(path);
  ASSERT_TRUE(glb.ok()) << glb.status();
  EXPECT_TRUE(glb->has_texture);
}

TEST(GltfExportTest, TexturedAvatarIsValid) {
  const RgbImage tex = Gradient(256, 256);
  const std::string path = TempPath("textured.glb");
  ASSERT_TRUE(WriteAvatarGlb(path, F().mesh, F().rig, &tex, {}).ok());
  ExpectValid(path);
  auto glb = LoadAvatarGlb(path);
  ASSERT_TRUE(glb.ok()) << glb.status();
  EXPECT_TRUE(glb->has_texture);
  ASSERT_EQ(glb->model.images.size(), 1u);
  EXPECT_EQ(glb->model.images[0].mimeType, "image/png");
  // The stored image bytes come back as written (motion capture renders the avatar with it).
  absl::StatusOr<std::string> png = EncodePng(tex);
  ASSERT_TRUE(png.ok()) << png.status();
  EXPECT_EQ(glb->texture_image, *png);
}

TEST(GltfExportTest, AnimatedAvatarIsValidAndDrivesTheJaw) {
  const std::string path = TempPath("animated.glb");
  ASSERT_TRUE(WriteAvatarGlb(path, F().mesh, F().rig, nullptr, {JawRamp(10)}).ok());
  ExpectValid(path);
  auto glb = LoadAvatarGlb(path);
  ASSERT_TRUE(glb.ok());
  ASSERT_EQ(glb->model.animations.size(), 1u);
  // The jaw rotation channel's last key is jawOpen's full rotation about X.
  const auto& anim = glb->model.animations[0];
  bool found = false;
  for (const auto& ch : anim.channels) {
    if (ch.target_node != glb->jaw_node || ch.target_path != "rotation") continue;
    found = true;
    const auto& acc = glb->model.accessors[anim.samplers[ch.sampler].output];
    const auto& view = glb->model.bufferViews[acc.bufferView];
    const float* q = reinterpret_cast<const float*>(glb->model.buffers[0].data.data() + view.byteOffset) + 4 * 9;
    const float angle = 2.f * std::atan2(q[0], q[3]);
    EXPECT_NEAR(angle, F().rig.jaw_euler_rad[rig::kJawOpen].x(), 1e-5);
  }
  EXPECT_TRUE(found);
}

TEST(GltfExportTest, BakedJawIsValidAndMovesTheChinInTheTarget) {
  GltfExportOptions opt;
  opt.bake_jaw_into_morph_targets = true;
  const std::string path = TempPath("baked.glb");
  ASSERT_TRUE(WriteAvatarGlb(path, F().mesh, F().rig, nullptr, {JawRamp(4)}, opt).ok());
  ExpectValid(path);
  auto glb = LoadAvatarGlb(path);
  ASSERT_TRUE(glb.ok());
  EXPECT_TRUE(glb->jaw_baked);
  const auto& prim = glb->model.meshes[0].primitives[0];
  const auto& acc = glb->model.accessors[prim.targets[rig::kJawOpen].at("POSITION")];
  EXPECT_LT(acc.minValues[1], -0.015);  // the chin drops in the baked jawOpen target
}

TEST(GltfLoadTest, AddAnimationToALoadedAvatar) {
  const std::string path = TempPath("base.glb");
  ASSERT_TRUE(ExportTemplateGlb(path).ok());
  auto glb = LoadAvatarGlb(path);
  ASSERT_TRUE(glb.ok());
  ASSERT_TRUE(AddAnimation(JawRamp(5), &*glb).ok());
  const std::string out = TempPath("base_anim.glb");
  ASSERT_TRUE(SaveAvatarGlb(*glb, out).ok());
  ExpectValid(out);
  auto again = LoadAvatarGlb(out);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->model.animations.size(), 1u);
}

TEST(GltfLoadTest, MorphTargetsRoundTripTheRigDeltas) {
  const std::string path = TempPath("deltas.glb");
  ASSERT_TRUE(ExportTemplateGlb(path).ok());
  auto glb = LoadAvatarGlb(path);
  ASSERT_TRUE(glb.ok());
  const auto& prim = glb->model.meshes[0].primitives[0];
  const Eigen::Matrix3Xf d =
      DecodeVec3(glb->model, prim.targets[rig::kMouthSmileLeft].at("POSITION"));
  const Eigen::Matrix3Xf jaw = DecodeVec3(glb->model, prim.targets[rig::kJawOpen].at("POSITION"));
  EXPECT_EQ(jaw.cwiseAbs().maxCoeff(), 0.f);  // jawOpen moves through the joint, not a delta
  const Eigen::VectorXf col = F().rig.deltas.col(rig::kMouthSmileLeft);
  EXPECT_LT((d - Eigen::Map<const Eigen::Matrix3Xf>(col.data(), 3, glb->num_vertices)).cwiseAbs().maxCoeff(),
            kRoundTripTolM);
  EXPECT_GT(d.col(head::topo::kMouthCornerLeft).y(), 0.004f);
}

TEST(GltfLoadTest, RejectsFilesWithoutOurRig) {
  // A plain one-triangle GLB: valid glTF, but no morph targets or jaw joint.
  tinygltf::Model model;
  model.asset.version = "2.0";
  const float tri[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  tinygltf::Primitive prim;
  prim.attributes["POSITION"] = internal::AddAccessor(&model, tri, 3, TINYGLTF_COMPONENT_TYPE_FLOAT,
                                                      TINYGLTF_TYPE_VEC3, TINYGLTF_TARGET_ARRAY_BUFFER, true);
  tinygltf::Mesh mesh;
  mesh.primitives.push_back(prim);
  model.meshes.push_back(mesh);
  tinygltf::Node node;
  node.mesh = 0;
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes = {0};
  model.scenes.push_back(scene);
  tinygltf::TinyGLTF writer;
  std::ostringstream out;
  ASSERT_TRUE(writer.WriteGltfSceneToStream(&model, out, false, true));
  auto glb = ParseAvatarGlb(out.str());
  ASSERT_EQ(glb.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(glb.status().message(), HasSubstr("not an avatar GLB: missing morph targets/jaw joint"));

  auto junk = ParseAvatarGlb("hello, not a glb file");
  EXPECT_EQ(junk.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(junk.status().message(), HasSubstr("not a GLB"));
  auto missing = LoadAvatarGlb("/nonexistent/avatar.glb");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
}

TEST(GltfExportTest, BadInputsAreRejected) {
  RgbImage bad = Gradient(16, 16);
  bad.rgb.pop_back();
  auto glb = ExportAvatarGlb(F().mesh, F().rig, &bad, {});
  EXPECT_EQ(glb.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(glb.status().message(), HasSubstr("width*height*3"));
  AvatarAnimation a = JawRamp(3);
  a.times_s[2] = a.times_s[1];
  glb = ExportAvatarGlb(F().mesh, F().rig, nullptr, {a});
  EXPECT_EQ(glb.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(glb.status().message(), HasSubstr("strictly increasing"));
  EXPECT_EQ(WriteAvatarGlb("/nonexistent/dir/x.glb", F().mesh, F().rig, nullptr, {}).code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST(GltfExportTest, ValidatorHarnessReportsBrokenFiles) {
  // Negative control: a GLB whose binary chunk is cut short must produce validator errors,
  // so a passing ExpectValid means something.
  auto bytes = ExportAvatarGlb(F().mesh, F().rig, nullptr, {});
  ASSERT_TRUE(bytes.ok());
  const std::string path = TempPath("broken.glb");
  std::ofstream(path, std::ios::binary) << bytes->substr(0, bytes->size() / 2);
  const nlohmann::json report = Validate(path);
  ASSERT_TRUE(report.contains("issues"));
  EXPECT_GT(report["issues"]["numErrors"].get<int>(), 0);
}

TEST(GltfExportTest, PngEncodesTheImage) {
  auto png = EncodePng(Gradient(8, 4));
  ASSERT_TRUE(png.ok()) << png.status();
  EXPECT_EQ(png->substr(1, 3), "PNG");
}

}  // namespace
}  // namespace avatar::gltf
