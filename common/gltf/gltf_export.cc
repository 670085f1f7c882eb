#include "common/gltf/gltf_export.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <fstream>
#include <sstream>

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>
#include <tiny_gltf.h>

#include "absl/strings/str_cat.h"
#include "common/gltf/gltf_builder.h"
#include "common/head/segmentation_atlas.h"
#include "common/head/template_head.h"
#include "common/util/status_macros.h"

namespace avatar::gltf {
namespace {

using internal::AddAccessor;

// Area-weighted vertex normals, accumulated on welded vertices so seam duplicates agree.
Eigen::Matrix3Xf VertexNormals(const head::HeadMesh& mesh, const Eigen::Matrix3Xf& positions) {
  Eigen::Matrix3Xf n = Eigen::Matrix3Xf::Zero(3, mesh.num_vertices());
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    const Eigen::Vector3f a = positions.col(mesh.triangles(0, t));
    const Eigen::Vector3f b = positions.col(mesh.triangles(1, t));
    const Eigen::Vector3f c = positions.col(mesh.triangles(2, t));
    const Eigen::Vector3f fn = (b - a).cross(c - a);
    for (int k = 0; k < 3; ++k) n.col(mesh.weld[mesh.triangles(k, t)]) += fn;
  }
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    Eigen::Vector3f x = n.col(mesh.weld[v]);
    const float len = x.norm();
    n.col(v) = len > 0.f ? Eigen::Vector3f(x / len) : Eigen::Vector3f(0.f, 0.f, 1.f);
  }
  return n;
}

std::vector<double> Mat4(const Eigen::Matrix4f& m) {
  std::vector<double> out(16);
  for (int c = 0; c < 4; ++c) for (int r = 0; r < 4; ++r) out[c * 4 + r] = m(r, c);
  return out;
}

}  // namespace

absl::Status RgbImage::Validate() const {
  if (width <= 0 || height <= 0 || width > 16384 || height > 16384) {
    return absl::InvalidArgumentError(
        absl::StrCat("texture size ", width, "x", height, " must be within 1..16384"));
  }
  if (rgb.size() != static_cast<size_t>(width) * height * 3) {
    return absl::InvalidArgumentError(absl::StrCat(
        "texture has ", rgb.size(), " bytes, expected width*height*3 = ", size_t(width) * height * 3));
  }
  return absl::OkStatus();
}

absl::Status AvatarAnimation::Validate() const {
  const size_t k = times_s.size();
  if (k == 0) return absl::InvalidArgumentError("animation '" + name + "' has no keys");
  for (size_t i = 0; i < k; ++i) {
    if (!std::isfinite(times_s[i]) || times_s[i] < 0.f || (i > 0 && times_s[i] <= times_s[i - 1])) {
      return absl::InvalidArgumentError(absl::StrCat(
          "animation '", name, "': times must be finite, >= 0 and strictly increasing (key ", i, ")"));
    }
  }
  if (weights.rows() != rig::kNumArkitShapes || weights.cols() != static_cast<Eigen::Index>(k)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "animation '", name, "': weights must be ", rig::kNumArkitShapes, " x ", k, ", got ",
        weights.rows(), " x ", weights.cols()));
  }
  if (!weights.allFinite()) {
    return absl::InvalidArgumentError("animation '" + name + "': weights contain NaN or infinity");
  }
  if ((!head_rotation.empty() && head_rotation.size() != k) ||
      (!head_translation_m.empty() && head_translation_m.size() != k)) {
    return absl::InvalidArgumentError(
        "animation '" + name + "': head pose must be empty or have one entry per key");
  }
  return absl::OkStatus();
}

absl::Status GltfExportOptions::Validate() const {
  if (!(base_color.minCoeff() >= 0.f && base_color.maxCoeff() <= 1.f)) {
    return absl::InvalidArgumentError("GltfExportOptions.base_color must be in [0, 1]");
  }
  if (!(roughness >= 0.f && roughness <= 1.f)) {
    return absl::InvalidArgumentError("GltfExportOptions.roughness must be in [0, 1]");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> EncodePng(const RgbImage& image) {
  RETURN_IF_ERROR(image.Validate());
  OIIO::Filesystem::IOVecOutput vec;
  auto out = OIIO::ImageOutput::create("png", &vec);
  if (!out) {
    return absl::InternalError("OpenImageIO has no PNG writer: " + OIIO::geterror());
  }
  OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::UINT8);
  spec.attribute("oiio:ColorSpace", "sRGB");
  if (!out->open("texture.png", spec) ||
      !out->write_image(OIIO::TypeDesc::UINT8, image.rgb.data()) || !out->close()) {
    return absl::InternalError("PNG encoding failed: " + out->geterror());
  }
  const std::vector<unsigned char>& bytes = vec.buffer();
  return std::string(bytes.begin(), bytes.end());
}

absl::StatusOr<std::string> ExportAvatarGlb(const head::HeadMesh& mesh, const rig::Rig& rig,
                                            const RgbImage* texture,
                                            const std::vector<AvatarAnimation>& animations,
                                            const GltfExportOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  const int nv = mesh.num_vertices();
  if (rig.num_vertices() != nv || static_cast<int>(mesh.weld.size()) != nv) {
    return absl::InvalidArgumentError(absl::StrCat(
        "rig has ", rig.num_vertices(), " vertices, mesh ", nv, ": build the rig from this mesh"));
  }
  for (const auto& a : animations) RETURN_IF_ERROR(a.Validate());

  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = options.generator;
  model.buffers.emplace_back();

  // Geometry.
  const Eigen::Matrix3Xf normals = VertexNormals(mesh, mesh.positions);
  std::vector<uint32_t> indices(mesh.triangles.data(), mesh.triangles.data() + mesh.triangles.size());
  const Eigen::Matrix3Xf& pos = mesh.positions;
  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  prim.attributes["POSITION"] = AddAccessor(&model, pos.data(), nv, TINYGLTF_COMPONENT_TYPE_FLOAT,
                                            TINYGLTF_TYPE_VEC3, TINYGLTF_TARGET_ARRAY_BUFFER, true);
  prim.attributes["NORMAL"] = AddAccessor(&model, normals.data(), nv, TINYGLTF_COMPONENT_TYPE_FLOAT,
                                          TINYGLTF_TYPE_VEC3, TINYGLTF_TARGET_ARRAY_BUFFER, false);
  prim.attributes["TEXCOORD_0"] = AddAccessor(&model, mesh.uvs.data(), nv,
                                              TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC2,
                                              TINYGLTF_TARGET_ARRAY_BUFFER, false);
  // Skin weights: joint 0 = head (1 - M), joint 1 = jaw (M). Unused slots: joint 0, weight 0.
  std::vector<uint8_t> joints(4 * nv, 0);
  std::vector<float> weights(4 * nv, 0.f);
  for (int v = 0; v < nv; ++v) {
    const float m = std::clamp(rig.jaw_weight[v], 0.f, 1.f);
    if (m >= 1.f) {
      joints[4 * v] = 1;
      weights[4 * v] = 1.f;
    } else if (m <= 0.f) {
      weights[4 * v] = 1.f;
    } else {
      joints[4 * v + 1] = 1;
      weights[4 * v] = 1.f - m;
      weights[4 * v + 1] = m;
    }
  }
  prim.attributes["JOINTS_0"] = AddAccessor(&model, joints.data(), nv,
                                            TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC4,
                                            TINYGLTF_TARGET_ARRAY_BUFFER, false);
  prim.attributes["WEIGHTS_0"] = AddAccessor(&model, weights.data(), nv,
                                             TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC4,
                                             TINYGLTF_TARGET_ARRAY_BUFFER, false);
  prim.indices = AddAccessor(&model, indices.data(), indices.size(),
                             TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR,
                             TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER, false);

  // Morph targets.
  tinygltf::Value::Array names;
  for (int s = 0; s < rig::kNumArkitShapes; ++s) {
    Eigen::Matrix3Xf d(3, nv);
    const bool jaw_shape = !rig.jaw_euler_rad[s].isZero() || !rig.jaw_translation_m[s].isZero();
    if (options.bake_jaw_into_morph_targets && jaw_shape) {
      Eigen::VectorXf w = Eigen::VectorXf::Zero(rig::kNumArkitShapes);
      w[s] = 1.f;
      Eigen::Matrix3Xf posed;
      RETURN_IF_ERROR(rig::EvaluateRig(rig, w, &posed));
      d = posed - rig.neutral;
    } else {
      const Eigen::VectorXf col = rig.deltas.col(s);
      d = Eigen::Map<const Eigen::Matrix3Xf>(col.data(), 3, nv);
    }
    std::map<std::string, int> target;
    // Sparse: a shape moves a few hundred of the ~3k vertices.
    target["POSITION"] = internal::AddSparseVec3Accessor(&model, d.data(), nv);
    if (options.morph_normals) {
      Eigen::Matrix3Xf dn = VertexNormals(mesh, mesh.positions + d) - normals;
      // Float noise on unmoved regions is not a change of shading.
      dn = (dn.array().abs() < 1e-6f).select(0.f, dn);
      target["NORMAL"] = internal::AddSparseVec3Accessor(&model, dn.data(), nv);
    }
    prim.targets.push_back(target);
    names.emplace_back(std::string(rig::ArkitShapeNames()[s]));
  }

  // Material.
  tinygltf::Material mat;
  mat.name = "avatar_skin";
  mat.pbrMetallicRoughness.metallicFactor = 0.0;
  mat.pbrMetallicRoughness.roughnessFactor = options.roughness;
  if (texture != nullptr) {
    ASSIGN_OR_RETURN(std::string png, EncodePng(*texture));
    tinygltf::Image img;
    img.name = "avatar_texture";
    img.mimeType = "image/png";
    img.bufferView = internal::AddBufferView(&model, png.data(), png.size(), 0);
    model.images.push_back(img);
    tinygltf::Sampler sampler;
    sampler.magFilter = TINYGLTF_TEXTURE_FILTER_LINEAR;
    sampler.minFilter = TINYGLTF_TEXTURE_FILTER_LINEAR_MIPMAP_LINEAR;
    sampler.wrapS = TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
    sampler.wrapT = TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
    model.samplers.push_back(sampler);
    tinygltf::Texture tex;
    tex.source = 0;
    tex.sampler = 0;
    model.textures.push_back(tex);
    mat.pbrMetallicRoughness.baseColorTexture.index = 0;
    mat.pbrMetallicRoughness.baseColorFactor = {1.0, 1.0, 1.0, 1.0};
  } else {
    mat.pbrMetallicRoughness.baseColorFactor = {options.base_color.x(), options.base_color.y(),
                                                options.base_color.z(), 1.0};
  }
  model.materials.push_back(mat);
  prim.material = 0;

  tinygltf::Mesh gmesh;
  gmesh.name = "avatar_head";
  gmesh.primitives.push_back(prim);
  gmesh.weights.assign(rig::kNumArkitShapes, 0.0);
  tinygltf::Value::Object extras;
  extras["targetNames"] = tinygltf::Value(names);
  // Jaw parameters for tools that add animations to this file (gltf_load.h). Kept in the
  // mesh extras: tinygltf 2.7 drops skin extras when writing.
  tinygltf::Value rigv = internal::JawParamsToValue(internal::JawParamsFromRig(rig));
  tinygltf::Value::Object rig_obj = rigv.Get<tinygltf::Value::Object>();
  rig_obj["jawBaked"] = tinygltf::Value(options.bake_jaw_into_morph_targets);
  extras["avatarRig"] = tinygltf::Value(rig_obj);
  gmesh.extras = tinygltf::Value(extras);
  model.meshes.push_back(gmesh);

  // Nodes: 0 mesh (root, skinned), 1 head joint (root), 2 jaw joint at the pivot.
  tinygltf::Node mesh_node;
  mesh_node.name = "avatar";
  mesh_node.mesh = 0;
  mesh_node.skin = 0;
  tinygltf::Node head_node;
  head_node.name = "head";
  head_node.children = {2};
  tinygltf::Node jaw_node;
  jaw_node.name = "jaw";
  const Eigen::Vector3f pivot = rig.jaw_pivot_head;
  jaw_node.translation = {pivot.x(), pivot.y(), pivot.z()};
  model.nodes = {mesh_node, head_node, jaw_node};

  tinygltf::Skin skin;
  skin.name = "avatar_rig";
  skin.joints = {1, 2};
  skin.skeleton = 1;
  Eigen::Matrix4f jaw_ibm = Eigen::Matrix4f::Identity();
  jaw_ibm.block<3, 1>(0, 3) = -pivot;
  std::vector<float> ibm(32);
  const Eigen::Matrix4f id = Eigen::Matrix4f::Identity();
  std::copy(id.data(), id.data() + 16, ibm.begin());
  std::copy(jaw_ibm.data(), jaw_ibm.data() + 16, ibm.begin() + 16);
  skin.inverseBindMatrices = AddAccessor(&model, ibm.data(), 2, TINYGLTF_COMPONENT_TYPE_FLOAT,
                                         TINYGLTF_TYPE_MAT4, 0, false);
  model.skins.push_back(skin);

  for (const auto& a : animations) {
    RETURN_IF_ERROR(internal::AppendAnimation(a, internal::JawParamsFromRig(rig),
                                              options.bake_jaw_into_morph_targets, 0, 1, 2, &model));
  }

  tinygltf::Scene scene;
  scene.name = "avatar";
  scene.nodes = {0, 1};
  model.scenes.push_back(scene);
  model.defaultScene = 0;
  model.buffers[0].name = "avatar_data";

  tinygltf::TinyGLTF writer;
  std::ostringstream out;
  if (!writer.WriteGltfSceneToStream(&model, out, /*prettyPrint=*/false, /*writeBinary=*/true)) {
    return absl::InternalError("tinygltf failed to serialise the GLB");
  }
  return out.str();
}

absl::Status WriteAvatarGlb(const std::string& path, const head::HeadMesh& mesh,
                            const rig::Rig& rig, const RgbImage* texture,
                            const std::vector<AvatarAnimation>& animations,
                            const GltfExportOptions& options) {
  ASSIGN_OR_RETURN(std::string glb, ExportAvatarGlb(mesh, rig, texture, animations, options));
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) return absl::FailedPreconditionError("cannot write '" + path + "' (folder missing?)");
  f.write(glb.data(), static_cast<std::streamsize>(glb.size()));
  f.close();
  if (!f) return absl::UnavailableError("write to '" + path + "' failed (disk full?)");
  return absl::OkStatus();
}

absl::Status ExportTemplateGlb(const std::string& path, bool segmentation_texture) {
  ASSIGN_OR_RETURN(head::HeadMesh mesh, head::LoadTemplateHead());
  ASSIGN_OR_RETURN(rig::Rig rig, rig::BuildArkitRig(mesh));
  if (!segmentation_texture) return WriteAvatarGlb(path, mesh, rig, nullptr, {});
  ASSIGN_OR_RETURN(head::AtlasImage atlas, head::SegmentationAtlas(mesh, 1024));
  RgbImage tex{atlas.width, atlas.height, std::move(atlas.rgb)};
  return WriteAvatarGlb(path, mesh, rig, &tex, {});
}

}  // namespace avatar::gltf
