#include "common/motion/performance.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_split.h"
#include "common/gltf/gltf_export.h"
#include "common/gltf/gltf_load.h"
#include "common/gltf/gltf_validator.h"
#include "common/head/template_head.h"
#include "common/rig/rig.h"

namespace avatar::motion {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

constexpr float kCsvWeightTol = 5e-7f;   // 6 decimals
constexpr float kQuatTol = 1e-5f;

// A 30 fps clip of n frames with random weights and poses; frames in `lost` have no face.
Performance MakeClip(int n, const std::vector<int>& lost, uint32_t seed = 11) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> w01(0.f, 1.f);
  std::uniform_real_distribution<double> angle(-30.0, 30.0);
  Performance p;
  p.fps = 30;
  p.solver = "test_solver";
  for (int i = 0; i < n; ++i) {
    FrameSolve f;
    f.time_s = i / p.fps;
    f.face_found = std::find(lost.begin(), lost.end(), i) == lost.end();
    f.pitch_deg = angle(rng) / 3;
    f.yaw_deg = angle(rng);
    f.roll_deg = angle(rng) / 3;
    f.translation_m = Eigen::Vector3d(0.01 * i, -0.002 * i, 0.5);
    for (float& w : f.weights) w = w01(rng);
    p.frames.push_back(f);
  }
  return p;
}

const std::string& TemplateGlb() {
  static const std::string* bytes = [] {
    auto mesh = head::LoadTemplateHead();
    EXPECT_TRUE(mesh.ok()) << mesh.status();
    auto r = rig::BuildArkitRig(*mesh);
    EXPECT_TRUE(r.ok()) << r.status();
    auto glb = gltf::ExportAvatarGlb(*mesh, *r, nullptr, {});
    EXPECT_TRUE(glb.ok()) << glb.status();
    return new std::string(glb.ok() ? *glb : std::string());
  }();
  return *bytes;
}

TEST(LiveLinkCsvTest, HeaderAndRowsFollowLiveLinkLayout) {
  const Performance p = MakeClip(40, {5, 6, 7});
  auto csv = WriteLiveLinkCsv(p);
  ASSERT_TRUE(csv.ok()) << csv.status();
  std::vector<std::string> lines = absl::StrSplit(*csv, '\n', absl::SkipEmpty());
  ASSERT_EQ(lines.size(), 1u + 37u);  // header + found frames only
  std::vector<std::string> header = absl::StrSplit(lines[0], ',');
  ASSERT_EQ(header.size(), 2u + 52u + 3u);
  EXPECT_EQ(header[0], "Timecode");
  EXPECT_EQ(header[1], "BlendShapeCount");
  EXPECT_EQ(header[2], "EyeBlinkLeft");
  EXPECT_EQ(header[3], "EyeLookDownLeft");
  EXPECT_EQ(header[2 + 17], "JawOpen");
  EXPECT_EQ(header[2 + 51], "TongueOut");
  EXPECT_EQ(header[54], "HeadYaw");
  EXPECT_EQ(header[55], "HeadPitch");
  EXPECT_EQ(header[56], "HeadRoll");
  // Row for frame 8 (the 6th data row: frames 0-4, then 8).
  std::vector<std::string> row = absl::StrSplit(lines[6], ',');
  ASSERT_EQ(row.size(), header.size());
  EXPECT_EQ(row[0], "00:00:00:08.000");
  EXPECT_EQ(row[1], "55");
  for (int k = 0; k < 52; ++k) {
    EXPECT_NEAR(std::stof(row[2 + k]), p.frames[8].weights[k], kCsvWeightTol) << header[2 + k];
  }
  EXPECT_NEAR(std::stod(row[54]), p.frames[8].yaw_deg * M_PI / 180, 1e-6);
  EXPECT_NEAR(std::stod(row[55]), p.frames[8].pitch_deg * M_PI / 180, 1e-6);
}

TEST(LiveLinkCsvTest, TimecodeCountsFramesWithinTheSecond) {
  EXPECT_EQ(LiveLinkTimecode(0.0, 30), "00:00:00:00.000");
  EXPECT_EQ(LiveLinkTimecode(29 / 30.0, 30), "00:00:00:29.000");
  EXPECT_EQ(LiveLinkTimecode(1.0, 30), "00:00:01:00.000");
  EXPECT_EQ(LiveLinkTimecode(3600 + 125 + 0.5 / 24 + 12 / 24.0, 24), "01:02:05:12.500");
}

TEST(PerformanceJsonTest, RoundTripsExactly) {
  const Performance p = MakeClip(25, {0, 12});
  auto text = WritePerformanceJson(p);
  ASSERT_TRUE(text.ok()) << text.status();
  auto back = ReadPerformanceJson(*text);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->fps, p.fps);
  EXPECT_EQ(back->solver, "test_solver");
  ASSERT_EQ(back->frames.size(), p.frames.size());
  for (size_t i = 0; i < p.frames.size(); ++i) {
    const FrameSolve& a = p.frames[i];
    const FrameSolve& b = back->frames[i];
    EXPECT_EQ(a.time_s, b.time_s);
    EXPECT_EQ(a.face_found, b.face_found);
    if (!a.face_found) continue;
    EXPECT_EQ(a.pitch_deg, b.pitch_deg);
    EXPECT_EQ(a.yaw_deg, b.yaw_deg);
    EXPECT_EQ(a.roll_deg, b.roll_deg);
    EXPECT_EQ(a.translation_m, b.translation_m);
    EXPECT_EQ(a.weights, b.weights);
  }
}

TEST(PerformanceJsonTest, RejectsBadInput) {
  const Performance p = MakeClip(3, {});
  std::string text = *WritePerformanceJson(p);
  nlohmann::json doc = nlohmann::json::parse(text);
  doc["frames"][1]["weights"].erase(0);
  auto r = ReadPerformanceJson(doc.dump());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("frame 1 has 51 weights, expected 52"));

  doc = nlohmann::json::parse(text);
  doc["frames"][2]["weights"][3] = nullptr;  // how a NaN comes out of a JSON writer
  r = ReadPerformanceJson(doc.dump());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("wrong type"));

  doc = nlohmann::json::parse(text);
  doc["format"] = "other/1";
  r = ReadPerformanceJson(doc.dump());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("expected \"avatar.performance/1\""));

  r = ReadPerformanceJson("{not json");
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("does not parse"));
}

TEST(PerformanceTest, ValidateRejectsNonFiniteAndOutOfRange) {
  Performance p = MakeClip(4, {});
  p.frames[2].weights[17] = std::nanf("");
  EXPECT_EQ(p.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(p.Validate().message(), HasSubstr("frame 2: weight jawOpen"));
  EXPECT_EQ(WriteLiveLinkCsv(p).status().code(), absl::StatusCode::kInvalidArgument);

  p = MakeClip(4, {});
  p.frames[1].yaw_deg = std::numeric_limits<double>::infinity();
  EXPECT_THAT(p.Validate().message(), HasSubstr("frame 1: head pose is not finite"));
  p.frames[1].face_found = false;  // lost frames' values are ignored
  EXPECT_TRUE(p.Validate().ok());

  p = MakeClip(4, {});
  p.frames[3].time_s = p.frames[2].time_s;
  EXPECT_THAT(p.Validate().message(), HasSubstr("times must increase"));

  FrameSolve f;
  const absl::Status s = SetWeights(Eigen::VectorXf::Zero(51), &f);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("expected 52 ARKit weights, got 51"));
  Eigen::VectorXf w = Eigen::VectorXf::Constant(52, 0.5f);
  w[3] = 1.5f;
  EXPECT_THAT(SetWeights(w, &f).message(), HasSubstr("eyeLookOutLeft = 1.5"));
  w[3] = 0.25f;
  ASSERT_TRUE(SetWeights(w, &f).ok());
  EXPECT_EQ(f.weights[3], 0.25f);
}

TEST(MakeAnimationTest, LostFramesHoldTheLastFoundValues) {
  const Performance p = MakeClip(10, {0, 1, 4, 5});
  auto anim = MakeAnimation(p);
  ASSERT_TRUE(anim.ok()) << anim.status();
  ASSERT_EQ(anim->times_s.size(), 10u);
  ASSERT_EQ(anim->head_rotation.size(), 10u);
  EXPECT_TRUE(anim->head_translation_m.empty());
  const int held_from[10] = {2, 2, 2, 3, 3, 3, 6, 7, 8, 9};
  for (int i = 0; i < 10; ++i) {
    const FrameSolve& src = p.frames[held_from[i]];
    for (int k = 0; k < 52; ++k) EXPECT_EQ(anim->weights(k, i), src.weights[k]);
    const Eigen::Quaternionf q(rig::HeadPoseFromEuler(src.pitch_deg, src.yaw_deg, src.roll_deg)
                                   .linear());
    EXPECT_NEAR(std::abs(anim->head_rotation[i].dot(q)), 1.f, kQuatTol) << "key " << i;
  }
  AnimationOptions rel;
  rel.relative_translation = true;
  anim = MakeAnimation(p, rel);
  ASSERT_TRUE(anim.ok());
  EXPECT_TRUE(anim->head_translation_m[2].isZero());
  EXPECT_TRUE(anim->head_translation_m[7].isApprox(Eigen::Vector3f(0.05f, -0.01f, 0.f)));

  const Performance none = MakeClip(3, {0, 1, 2});
  EXPECT_EQ(MakeAnimation(none).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(MakeAnimation(none).status().message(), HasSubstr("no frame"));
}

TEST(AnimateAvatarGlbTest, AnimatedTemplatePassesTheValidator) {
  ASSERT_FALSE(TemplateGlb().empty());
  const Performance p = MakeClip(30, {10, 11, 12});
  auto glb = AnimateAvatarGlb(TemplateGlb(), p);
  ASSERT_TRUE(glb.ok()) << glb.status();
  // It loads back as an avatar with our animation.
  auto loaded = gltf::ParseAvatarGlb(*glb);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  ASSERT_EQ(loaded->model.animations.size(), 1u);
  const tinygltf::Animation& anim = loaded->model.animations[0];
  EXPECT_EQ(anim.name, "capture");
  bool head_rotation = false, morph_weights = false;
  for (const tinygltf::AnimationChannel& ch : anim.channels) {
    const tinygltf::AnimationSampler& sampler = anim.samplers[ch.sampler];
    EXPECT_EQ(loaded->model.accessors[sampler.input].count, 30u);  // one key per frame
    head_rotation |= ch.target_node == loaded->head_node && ch.target_path == "rotation";
    morph_weights |= ch.target_node == loaded->mesh_node && ch.target_path == "weights";
  }
  EXPECT_TRUE(head_rotation);
  EXPECT_TRUE(morph_weights);

  const fs::path dir = fs::temp_directory_path() / ("motion_perf_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / "animated.glb").string();
  std::ofstream(path, std::ios::binary) << *glb;
  auto report = gltf::RunGltfValidator(path);
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_TRUE(report->contains("issues")) << report->dump();
  EXPECT_EQ((*report)["issues"]["numErrors"].get<int>(), 0) << (*report)["issues"].dump(1);
  EXPECT_EQ((*report)["issues"]["numWarnings"].get<int>(), 0) << (*report)["issues"].dump(1);
  fs::remove_all(dir);
}

TEST(AnimateAvatarGlbTest, RejectsGlbWithoutOurRig) {
  // A valid GLB with a plain triangle and no morph targets or jaw joint.
  tinygltf::Model m;
  m.asset.version = "2.0";
  tinygltf::Buffer buf;
  const float pos[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  buf.data.resize(sizeof(pos));
  std::memcpy(buf.data.data(), pos, sizeof(pos));
  m.buffers.push_back(buf);
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteLength = sizeof(pos);
  m.bufferViews.push_back(view);
  tinygltf::Accessor acc;
  acc.bufferView = 0;
  acc.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
  acc.count = 3;
  acc.type = TINYGLTF_TYPE_VEC3;
  acc.minValues = {0, 0, 0};
  acc.maxValues = {1, 1, 0};
  m.accessors.push_back(acc);
  tinygltf::Primitive prim;
  prim.attributes["POSITION"] = 0;
  tinygltf::Mesh mesh;
  mesh.primitives.push_back(prim);
  m.meshes.push_back(mesh);
  tinygltf::Node node;
  node.mesh = 0;
  m.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes = {0};
  m.scenes.push_back(scene);
  m.defaultScene = 0;
  std::ostringstream os;
  tinygltf::TinyGLTF writer;
  ASSERT_TRUE(writer.WriteGltfSceneToStream(&m, os, false, true));

  const Performance p = MakeClip(5, {});
  auto r = AnimateAvatarGlb(os.str(), p);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message(), HasSubstr("not an avatar GLB: "));

  r = AnimateAvatarGlb("definitely not a GLB", p);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace avatar::motion
