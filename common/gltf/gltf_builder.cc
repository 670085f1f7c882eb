#include "common/gltf/gltf_builder.h"

#include <algorithm>
#include <cstring>
#include <limits>

#include <Eigen/Geometry>

#include "absl/strings/str_cat.h"

namespace avatar::gltf::internal {
namespace {

int Components(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR: return 1;
    case TINYGLTF_TYPE_VEC2: return 2;
    case TINYGLTF_TYPE_VEC3: return 3;
    case TINYGLTF_TYPE_VEC4: return 4;
    case TINYGLTF_TYPE_MAT4: return 16;
    default: return 0;
  }
}

int ComponentBytes(int component) {
  switch (component) {
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
    default: return 4;
  }
}

tinygltf::Value Vec3Value(const Eigen::Vector3f& v) {
  return tinygltf::Value(tinygltf::Value::Array{tinygltf::Value(double(v.x())),
                                                tinygltf::Value(double(v.y())),
                                                tinygltf::Value(double(v.z()))});
}

bool Vec3FromValue(const tinygltf::Value& v, Eigen::Vector3f* out) {
  if (!v.IsArray() || v.ArrayLen() != 3) return false;
  for (int k = 0; k < 3; ++k) {
    if (!v.Get(k).IsNumber()) return false;
    (*out)[k] = static_cast<float>(v.Get(k).GetNumberAsDouble());
  }
  return true;
}

Eigen::Matrix3f EulerXyz(const Eigen::Vector3f& e) {
  return (Eigen::AngleAxisf(e.z(), Eigen::Vector3f::UnitZ()) *
          Eigen::AngleAxisf(e.y(), Eigen::Vector3f::UnitY()) *
          Eigen::AngleAxisf(e.x(), Eigen::Vector3f::UnitX()))
      .toRotationMatrix();
}

}  // namespace

int AddBufferView(tinygltf::Model* model, const void* data, size_t bytes, int target) {
  if (model->buffers.empty()) model->buffers.emplace_back();
  std::vector<unsigned char>& buf = model->buffers[0].data;
  while (buf.size() % 4 != 0) buf.push_back(0);
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = buf.size();
  view.byteLength = bytes;
  view.target = target;
  const auto* p = static_cast<const unsigned char*>(data);
  buf.insert(buf.end(), p, p + bytes);
  model->bufferViews.push_back(view);
  return static_cast<int>(model->bufferViews.size()) - 1;
}

int AddAccessor(tinygltf::Model* model, const void* data, size_t count, int component, int type,
                int target, bool with_min_max) {
  const int n = Components(type);
  tinygltf::Accessor acc;
  acc.bufferView = AddBufferView(model, data, count * n * ComponentBytes(component), target);
  acc.byteOffset = 0;
  acc.componentType = component;
  acc.type = type;
  acc.count = count;
  if (with_min_max && component == TINYGLTF_COMPONENT_TYPE_FLOAT) {
    const float* f = static_cast<const float*>(data);
    acc.minValues.assign(n, std::numeric_limits<double>::max());
    acc.maxValues.assign(n, std::numeric_limits<double>::lowest());
    for (size_t i = 0; i < count; ++i) {
      for (int k = 0; k < n; ++k) {
        acc.minValues[k] = std::min(acc.minValues[k], double(f[i * n + k]));
        acc.maxValues[k] = std::max(acc.maxValues[k], double(f[i * n + k]));
      }
    }
  }
  model->accessors.push_back(acc);
  return static_cast<int>(model->accessors.size()) - 1;
}

int AddSparseVec3Accessor(tinygltf::Model* model, const float* dense, size_t count) {
  std::vector<uint32_t> idx;
  std::vector<float> values;
  tinygltf::Accessor acc;
  acc.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
  acc.type = TINYGLTF_TYPE_VEC3;
  acc.count = count;
  acc.minValues.assign(3, 0.0);
  acc.maxValues.assign(3, 0.0);
  for (size_t i = 0; i < count; ++i) {
    const float* v = dense + 3 * i;
    if (v[0] == 0.f && v[1] == 0.f && v[2] == 0.f) continue;
    idx.push_back(static_cast<uint32_t>(i));
    for (int k = 0; k < 3; ++k) {
      values.push_back(v[k]);
      acc.minValues[k] = std::min(acc.minValues[k], double(v[k]));
      acc.maxValues[k] = std::max(acc.maxValues[k], double(v[k]));
    }
  }
  acc.bufferView = -1;  // implicit zeros
  if (!idx.empty()) {
    acc.sparse.isSparse = true;
    acc.sparse.count = static_cast<int>(idx.size());
    acc.sparse.indices.bufferView = AddBufferView(model, idx.data(), idx.size() * 4, 0);
    acc.sparse.indices.byteOffset = 0;
    acc.sparse.indices.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
    acc.sparse.values.bufferView = AddBufferView(model, values.data(), values.size() * 4, 0);
    acc.sparse.values.byteOffset = 0;
  }
  model->accessors.push_back(acc);
  return static_cast<int>(model->accessors.size()) - 1;
}

JawRigParams JawParamsFromRig(const rig::Rig& rig) {
  JawRigParams p;
  p.pivot_head = rig.jaw_pivot_head;
  p.euler_xyz_rad = rig.jaw_euler_rad;
  p.translation_m = rig.jaw_translation_m;
  return p;
}

tinygltf::Value JawParamsToValue(const JawRigParams& params) {
  tinygltf::Value::Object shapes;
  for (int s = 0; s < rig::kNumArkitShapes; ++s) {
    if (params.euler_xyz_rad[s].isZero() && params.translation_m[s].isZero()) continue;
    tinygltf::Value::Object shape;
    shape["eulerXyzRad"] = Vec3Value(params.euler_xyz_rad[s]);
    shape["translationM"] = Vec3Value(params.translation_m[s]);
    shapes[rig::ArkitShapeNames()[s]] = tinygltf::Value(shape);
  }
  tinygltf::Value::Object obj;
  obj["version"] = tinygltf::Value(1);
  obj["jawPivot"] = Vec3Value(params.pivot_head);
  obj["jawShapes"] = tinygltf::Value(shapes);
  return tinygltf::Value(obj);
}

absl::Status JawParamsFromValue(const tinygltf::Value& value, JawRigParams* params) {
  const absl::Status bad = absl::FailedPreconditionError(
      "not an avatar GLB: mesh.extras.avatarRig (jaw parameters) missing or malformed");
  if (!value.IsObject() || !value.Has("jawPivot") || !value.Has("jawShapes")) return bad;
  if (!Vec3FromValue(value.Get("jawPivot"), &params->pivot_head)) return bad;
  for (int s = 0; s < rig::kNumArkitShapes; ++s) {
    params->euler_xyz_rad[s].setZero();
    params->translation_m[s].setZero();
  }
  const tinygltf::Value& shapes = value.Get("jawShapes");
  if (!shapes.IsObject()) return bad;
  for (const std::string& key : shapes.Keys()) {
    auto idx = rig::ArkitShapeIndex(key);
    if (!idx.ok()) return bad;
    const tinygltf::Value& s = shapes.Get(key);
    if (!s.IsObject() || !Vec3FromValue(s.Get("eulerXyzRad"), &params->euler_xyz_rad[*idx]) ||
        !Vec3FromValue(s.Get("translationM"), &params->translation_m[*idx])) {
      return bad;
    }
  }
  return absl::OkStatus();
}

absl::Status AppendAnimation(const AvatarAnimation& animation, const JawRigParams& jaw,
                             bool jaw_baked, int mesh_node, int head_node, int jaw_node,
                             tinygltf::Model* model) {
  if (auto s = animation.Validate(); !s.ok()) return s;
  const size_t k = animation.times_s.size();
  tinygltf::Animation anim;
  anim.name = animation.name;
  const int input = AddAccessor(model, animation.times_s.data(), k,
                                TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, 0, true);
  auto add_channel = [&](const void* data, size_t count, int type, int node, const char* path) {
    tinygltf::AnimationSampler sampler;
    sampler.input = input;
    sampler.interpolation = "LINEAR";
    sampler.output = AddAccessor(model, data, count, TINYGLTF_COMPONENT_TYPE_FLOAT, type, 0, false);
    anim.samplers.push_back(sampler);
    tinygltf::AnimationChannel channel;
    channel.sampler = static_cast<int>(anim.samplers.size()) - 1;
    channel.target_node = node;
    channel.target_path = path;
    anim.channels.push_back(channel);
  };
  const Eigen::MatrixXf w = animation.weights.cwiseMax(0.f).cwiseMin(1.f);
  // Column-major 52 x K is exactly glTF's K groups of 52 weights.
  add_channel(w.data(), w.size(), TINYGLTF_TYPE_SCALAR, mesh_node, "weights");
  if (!jaw_baked) {
    std::vector<float> rot(4 * k), trans(3 * k);
    for (size_t i = 0; i < k; ++i) {
      Eigen::Vector3f e = Eigen::Vector3f::Zero(), t = Eigen::Vector3f::Zero();
      for (int s = 0; s < rig::kNumArkitShapes; ++s) {
        e += w(s, i) * jaw.euler_xyz_rad[s];
        t += w(s, i) * jaw.translation_m[s];
      }
      Eigen::Quaternionf q(EulerXyz(e));
      q.normalize();
      rot[4 * i] = q.x(); rot[4 * i + 1] = q.y(); rot[4 * i + 2] = q.z(); rot[4 * i + 3] = q.w();
      const Eigen::Vector3f p = jaw.pivot_head + t;
      trans[3 * i] = p.x(); trans[3 * i + 1] = p.y(); trans[3 * i + 2] = p.z();
    }
    add_channel(rot.data(), k, TINYGLTF_TYPE_VEC4, jaw_node, "rotation");
    add_channel(trans.data(), k, TINYGLTF_TYPE_VEC3, jaw_node, "translation");
  }
  if (!animation.head_rotation.empty()) {
    std::vector<float> rot(4 * k);
    for (size_t i = 0; i < k; ++i) {
      const Eigen::Quaternionf q = animation.head_rotation[i].normalized();
      rot[4 * i] = q.x(); rot[4 * i + 1] = q.y(); rot[4 * i + 2] = q.z(); rot[4 * i + 3] = q.w();
    }
    add_channel(rot.data(), k, TINYGLTF_TYPE_VEC4, head_node, "rotation");
  }
  if (!animation.head_translation_m.empty()) {
    std::vector<float> trans(3 * k);
    for (size_t i = 0; i < k; ++i) {
      for (int c = 0; c < 3; ++c) trans[3 * i + c] = animation.head_translation_m[i][c];
    }
    add_channel(trans.data(), k, TINYGLTF_TYPE_VEC3, head_node, "translation");
  }
  model->animations.push_back(std::move(anim));
  return absl::OkStatus();
}

}  // namespace avatar::gltf::internal
