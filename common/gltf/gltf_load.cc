#include "common/gltf/gltf_load.h"

#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "common/util/status_macros.h"

namespace avatar::gltf {
namespace {

constexpr char kNotAvatar[] = "not an avatar GLB: missing morph targets/jaw joint";

bool NoImageLoad(tinygltf::Image*, const int, std::string*, std::string*, int, int,
                 const unsigned char*, int, void*) {
  return true;  // keep the encoded bytes; we never need decoded pixels here
}

}  // namespace

absl::StatusOr<AvatarGlb> ParseAvatarGlb(const std::string& bytes) {
  if (bytes.size() < 12 || std::memcmp(bytes.data(), "glTF", 4) != 0) {
    return absl::InvalidArgumentError("not a GLB file (no 'glTF' magic)");
  }
  AvatarGlb glb;
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(NoImageLoad, nullptr);
  std::string err, warn;
  if (!loader.LoadBinaryFromMemory(&glb.model, &err, &warn,
                                   reinterpret_cast<const unsigned char*>(bytes.data()),
                                   static_cast<unsigned int>(bytes.size()))) {
    return absl::InvalidArgumentError("cannot parse GLB: " + err);
  }
  tinygltf::Model& m = glb.model;
  for (size_t i = 0; i < m.nodes.size(); ++i) {
    if (m.nodes[i].name == "head") glb.head_node = static_cast<int>(i);
    if (m.nodes[i].name == "jaw") glb.jaw_node = static_cast<int>(i);
    if (m.nodes[i].mesh >= 0 && m.nodes[i].skin >= 0 && glb.mesh_node < 0) glb.mesh_node = static_cast<int>(i);
  }
  if (glb.mesh_node < 0 || glb.head_node < 0 || glb.jaw_node < 0) {
    return absl::FailedPreconditionError(kNotAvatar);
  }
  const tinygltf::Node& node = m.nodes[glb.mesh_node];
  const tinygltf::Mesh& mesh = m.meshes[node.mesh];
  const tinygltf::Skin& skin = m.skins[node.skin];
  bool joints_ok = skin.joints.size() == 2 && skin.joints[0] == glb.head_node &&
                   skin.joints[1] == glb.jaw_node;
  if (!joints_ok || mesh.primitives.size() != 1 ||
      mesh.primitives[0].targets.size() != static_cast<size_t>(rig::kNumArkitShapes) ||
      !mesh.extras.Has("targetNames")) {
    return absl::FailedPreconditionError(kNotAvatar);
  }
  const tinygltf::Value& names = mesh.extras.Get("targetNames");
  for (int s = 0; s < rig::kNumArkitShapes; ++s) {
    if (!names.IsArray() || static_cast<int>(names.ArrayLen()) != rig::kNumArkitShapes ||
        !names.Get(s).IsString() || names.Get(s).Get<std::string>() != rig::ArkitShapeNames()[s]) {
      return absl::FailedPreconditionError(absl::StrCat(kNotAvatar, " (targetNames are not the 52 ARKit names in order)"));
    }
    glb.target_names.push_back(names.Get(s).Get<std::string>());
  }
  if (!mesh.extras.Has("avatarRig")) return absl::FailedPreconditionError(kNotAvatar);
  RETURN_IF_ERROR(internal::JawParamsFromValue(mesh.extras.Get("avatarRig"), &glb.jaw));
  const tinygltf::Value& rigv = mesh.extras.Get("avatarRig");
  glb.jaw_baked = rigv.Has("jawBaked") && rigv.Get("jawBaked").IsBool() && rigv.Get("jawBaked").Get<bool>();

  const auto& prim = mesh.primitives[0];
  auto it = prim.attributes.find("POSITION");
  if (it == prim.attributes.end()) return absl::FailedPreconditionError(kNotAvatar);
  const tinygltf::Accessor& acc = m.accessors[it->second];
  const tinygltf::BufferView& view = m.bufferViews[acc.bufferView];
  if (acc.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT || acc.type != TINYGLTF_TYPE_VEC3 ||
      (view.byteStride != 0 && view.byteStride != 12)) {
    return absl::FailedPreconditionError("avatar GLB: POSITION must be tightly packed float VEC3");
  }
  glb.num_vertices = static_cast<int>(acc.count);
  glb.neutral.resize(3, glb.num_vertices);
  const auto& buf = m.buffers[view.buffer].data;
  const size_t off = view.byteOffset + acc.byteOffset;
  if (off + acc.count * 12 > buf.size()) return absl::InvalidArgumentError("GLB POSITION out of buffer");
  std::memcpy(glb.neutral.data(), buf.data() + off, acc.count * 12);
  glb.has_texture = !m.textures.empty();
  if (glb.has_texture) {
    const int src = m.textures[0].source;
    if (src >= 0 && src < static_cast<int>(m.images.size()) && m.images[src].bufferView >= 0 &&
        m.images[src].bufferView < static_cast<int>(m.bufferViews.size())) {
      const tinygltf::BufferView& iv = m.bufferViews[m.images[src].bufferView];
      if (iv.buffer < 0 || iv.buffer >= static_cast<int>(m.buffers.size()) ||
          iv.byteOffset + iv.byteLength > m.buffers[iv.buffer].data.size()) {
        return absl::InvalidArgumentError("GLB texture image out of buffer");
      }
      const auto& ib = m.buffers[iv.buffer].data;
      glb.texture_image.assign(reinterpret_cast<const char*>(ib.data()) + iv.byteOffset,
                               iv.byteLength);
    }
  }
  return glb;
}

absl::StatusOr<AvatarGlb> LoadAvatarGlb(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return absl::NotFoundError("cannot open avatar GLB '" + path + "'");
  std::stringstream ss;
  ss << f.rdbuf();
  auto glb = ParseAvatarGlb(ss.str());
  if (!glb.ok()) return Annotate(glb.status(), path);
  return glb;
}

absl::Status AddAnimation(const AvatarAnimation& animation, AvatarGlb* glb) {
  return internal::AppendAnimation(animation, glb->jaw, glb->jaw_baked, glb->mesh_node,
                                   glb->head_node, glb->jaw_node, &glb->model);
}

absl::StatusOr<std::string> SerializeAvatarGlb(const AvatarGlb& glb) {
  tinygltf::TinyGLTF writer;
  std::ostringstream out;
  if (!writer.WriteGltfSceneToStream(&glb.model, out, false, true)) {
    return absl::InternalError("tinygltf failed to serialise the GLB");
  }
  return out.str();
}

absl::Status SaveAvatarGlb(const AvatarGlb& glb, const std::string& path) {
  ASSIGN_OR_RETURN(std::string bytes, SerializeAvatarGlb(glb));
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) return absl::FailedPreconditionError("cannot write '" + path + "' (folder missing?)");
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!f) return absl::UnavailableError("write to '" + path + "' failed");
  return absl::OkStatus();
}

}  // namespace avatar::gltf
