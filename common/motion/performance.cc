#include "common/motion/performance.h"

#include <cctype>
#include <cmath>
#include <utility>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/gltf/gltf_load.h"
#include "common/rig/rig.h"
#include "common/util/status_macros.h"

namespace avatar::motion {
namespace {

using nlohmann::json;

constexpr double kRadPerDeg = M_PI / 180.0;
// Slack for times that sit on a frame boundary but come out a hair below it in floating
// point (e.g. 0.1 * 30 = 2.9999999999999996).
constexpr double kFrameEps = 1e-6;

bool Finite(double v) { return std::isfinite(v); }

absl::Status CheckFrame(const FrameSolve& f, size_t i) {
  if (!Finite(f.time_s) || f.time_s < 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("frame %d: time_s must be finite and >= 0, got %g", i, f.time_s));
  }
  if (!f.face_found) return absl::OkStatus();
  if (!Finite(f.pitch_deg) || !Finite(f.yaw_deg) || !Finite(f.roll_deg) ||
      !f.translation_m.allFinite()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("frame %d: head pose is not finite (pitch %g, yaw %g, roll %g deg)", i,
                        f.pitch_deg, f.yaw_deg, f.roll_deg));
  }
  for (int k = 0; k < kNumWeights; ++k) {
    const float w = f.weights[k];
    if (!std::isfinite(w) || w < 0.f || w > 1.f) {
      return absl::InvalidArgumentError(
          absl::StrFormat("frame %d: weight %s = %g, weights must be finite and in [0, 1]", i,
                          rig::ArkitShapeNames()[k], w));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status Performance::Validate() const {
  if (!Finite(fps) || fps <= 0 || fps > 1000) {
    return absl::InvalidArgumentError(
        absl::StrFormat("performance fps must be in (0, 1000], got %g", fps));
  }
  for (size_t i = 0; i < frames.size(); ++i) {
    RETURN_IF_ERROR(CheckFrame(frames[i], i));
    if (i > 0 && !(frames[i].time_s > frames[i - 1].time_s)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "frame %d: time_s %g is not after frame %d's %g (times must increase)", i,
          frames[i].time_s, i - 1, frames[i - 1].time_s));
    }
  }
  return absl::OkStatus();
}

absl::Status SetWeights(const Eigen::Ref<const Eigen::VectorXf>& weights, FrameSolve* frame) {
  if (weights.size() != kNumWeights) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "expected %d ARKit weights, got %d", kNumWeights, weights.size()));
  }
  for (int k = 0; k < kNumWeights; ++k) {
    if (!std::isfinite(weights[k]) || weights[k] < 0.f || weights[k] > 1.f) {
      return absl::InvalidArgumentError(
          absl::StrFormat("weight %s = %g, weights must be finite and in [0, 1]",
                          rig::ArkitShapeNames()[k], weights[k]));
    }
  }
  for (int k = 0; k < kNumWeights; ++k) frame->weights[k] = weights[k];
  return absl::OkStatus();
}

std::string LiveLinkShapeName(int shape) {
  std::string name = rig::ArkitShapeNames()[shape];
  name[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(name[0])));
  return name;
}

std::string LiveLinkTimecode(double time_s, double fps) {
  const double t = std::max(0.0, time_s) + kFrameEps / fps;
  const int64_t whole = static_cast<int64_t>(std::floor(t));
  const double frames = (t - static_cast<double>(whole)) * fps;
  const int ff = static_cast<int>(std::floor(frames));
  const int mmm = std::min(999, static_cast<int>(std::floor((frames - ff) * 1000.0)));
  return absl::StrFormat("%02d:%02d:%02d:%02d.%03d", whole / 3600, (whole / 60) % 60, whole % 60,
                         ff, mmm);
}

absl::StatusOr<std::string> WriteLiveLinkCsv(const Performance& p) {
  RETURN_IF_ERROR(p.Validate());
  constexpr int kColumns = kNumWeights + 3;  // + HeadYaw, HeadPitch, HeadRoll
  std::string out = "Timecode,BlendShapeCount";
  for (int k = 0; k < kNumWeights; ++k) absl::StrAppend(&out, ",", LiveLinkShapeName(k));
  absl::StrAppend(&out, ",HeadYaw,HeadPitch,HeadRoll\n");
  for (const FrameSolve& f : p.frames) {
    if (!f.face_found) continue;
    absl::StrAppend(&out, LiveLinkTimecode(f.time_s, p.fps), ",", kColumns);
    for (int k = 0; k < kNumWeights; ++k) absl::StrAppendFormat(&out, ",%.6f", f.weights[k]);
    absl::StrAppendFormat(&out, ",%.6f,%.6f,%.6f\n", f.yaw_deg * kRadPerDeg,
                          f.pitch_deg * kRadPerDeg, f.roll_deg * kRadPerDeg);
  }
  return out;
}

absl::StatusOr<std::string> WritePerformanceJson(const Performance& p) {
  RETURN_IF_ERROR(p.Validate());
  json names = json::array();
  for (const char* n : rig::ArkitShapeNames()) names.push_back(n);
  json frames = json::array();
  for (const FrameSolve& f : p.frames) {
    json jf = {{"time_s", f.time_s}, {"face_found", f.face_found}};
    if (f.face_found) {
      jf["pitch_deg"] = f.pitch_deg;
      jf["yaw_deg"] = f.yaw_deg;
      jf["roll_deg"] = f.roll_deg;
      jf["translation_m"] = {f.translation_m.x(), f.translation_m.y(), f.translation_m.z()};
      json w = json::array();
      for (float v : f.weights) w.push_back(v);
      jf["weights"] = std::move(w);
    }
    frames.push_back(std::move(jf));
  }
  const json doc = {
      {"format", kPerformanceFormat},
      {"fps", p.fps},
      {"solver", p.solver},
      {"pose_convention",
       "parent_from_head = T(translation_m) * Ry(yaw) * Rx(pitch) * Rz(roll); head frame +Y up, "
       "+Z out of the face, +X subject's left; pitch > 0 nose down, yaw > 0 nose toward +X"},
      {"shape_names", std::move(names)},
      {"frames", std::move(frames)}};
  return doc.dump(1);
}

absl::StatusOr<Performance> ReadPerformanceJson(absl::string_view text) {
  const json doc = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded() || !doc.is_object()) {
    return absl::InvalidArgumentError("performance JSON does not parse as a JSON object");
  }
  if (doc.value("format", std::string()) != kPerformanceFormat) {
    return absl::InvalidArgumentError(absl::StrCat(
        "performance JSON format is \"", doc.value("format", std::string()), "\", expected \"",
        kPerformanceFormat, "\""));
  }
  Performance p;
  try {
    p.fps = doc.at("fps").get<double>();
    p.solver = doc.value("solver", std::string());
    if (doc.contains("shape_names")) {
      const json& names = doc["shape_names"];
      bool same = names.is_array() && names.size() == kNumWeights;
      for (int k = 0; same && k < kNumWeights; ++k) {
        same = names[k].get<std::string>() == rig::ArkitShapeNames()[k];
      }
      if (!same) {
        return absl::InvalidArgumentError(
            "performance JSON shape_names are not the 52 ARKit names in ARKit order");
      }
    }
    const json& frames = doc.at("frames");
    for (size_t i = 0; i < frames.size(); ++i) {
      const json& jf = frames[i];
      FrameSolve f;
      f.time_s = jf.at("time_s").get<double>();
      f.face_found = jf.at("face_found").get<bool>();
      if (f.face_found) {
        f.pitch_deg = jf.at("pitch_deg").get<double>();
        f.yaw_deg = jf.at("yaw_deg").get<double>();
        f.roll_deg = jf.at("roll_deg").get<double>();
        const json& t = jf.at("translation_m");
        if (t.size() != 3) {
          return absl::InvalidArgumentError(
              absl::StrFormat("frame %d: translation_m has %d values, expected 3", i, t.size()));
        }
        for (int c = 0; c < 3; ++c) f.translation_m[c] = t[c].get<double>();
        const json& w = jf.at("weights");
        if (!w.is_array() || w.size() != kNumWeights) {
          return absl::InvalidArgumentError(absl::StrFormat(
              "frame %d has %d weights, expected %d", i, w.is_array() ? w.size() : 0,
              kNumWeights));
        }
        for (int k = 0; k < kNumWeights; ++k) {
          // JSON has no NaN/Inf: nlohmann writes them as null, which fails get<float>().
          f.weights[k] = w[k].get<float>();
        }
      }
      p.frames.push_back(f);
    }
  } catch (const json::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("performance JSON is missing a field or has a wrong type: ", e.what()));
  }
  RETURN_IF_ERROR(Annotate(p.Validate(), "performance JSON"));
  return p;
}

absl::Status AnimationOptions::Validate() const {
  if (name.empty()) return absl::InvalidArgumentError("animation name must not be empty");
  return absl::OkStatus();
}

absl::StatusOr<gltf::AvatarAnimation> MakeAnimation(const Performance& p,
                                                    const AnimationOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(p.Validate());
  int first_found = -1;
  for (size_t i = 0; i < p.frames.size() && first_found < 0; ++i) {
    if (p.frames[i].face_found) first_found = static_cast<int>(i);
  }
  if (first_found < 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "no frame of the performance has a face (%d frames): nothing to animate",
        p.frames.size()));
  }
  const int n = static_cast<int>(p.frames.size());
  gltf::AvatarAnimation anim;
  anim.name = options.name;
  anim.times_s.resize(n);
  anim.weights.resize(kNumWeights, n);
  anim.head_rotation.resize(n);
  if (options.relative_translation) anim.head_translation_m.resize(n);
  const Eigen::Vector3d origin_m = p.frames[first_found].translation_m;
  const FrameSolve* held = &p.frames[first_found];
  for (int i = 0; i < n; ++i) {
    if (p.frames[i].face_found) held = &p.frames[i];
    anim.times_s[i] = static_cast<float>(p.frames[i].time_s);
    for (int k = 0; k < kNumWeights; ++k) anim.weights(k, i) = held->weights[k];
    const Eigen::Isometry3f pose = rig::HeadPoseFromEuler(
        static_cast<float>(held->pitch_deg), static_cast<float>(held->yaw_deg),
        static_cast<float>(held->roll_deg));
    anim.head_rotation[i] = Eigen::Quaternionf(pose.linear()).normalized();
    if (options.relative_translation) {
      anim.head_translation_m[i] = (held->translation_m - origin_m).cast<float>();
    }
  }
  // float times can collide for very long clips at high fps; the glTF sampler needs them
  // strictly increasing.
  for (int i = 1; i < n; ++i) {
    if (!(anim.times_s[i] > anim.times_s[i - 1])) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "frames %d and %d have the same time in float seconds (%.9g): clip too long for "
          "glTF's float key times at this frame rate",
          i - 1, i, anim.times_s[i]));
    }
  }
  return anim;
}

absl::StatusOr<std::string> AnimateAvatarGlb(const std::string& avatar_glb_bytes,
                                             const Performance& performance,
                                             const AnimationOptions& options) {
  ASSIGN_OR_RETURN(gltf::AvatarAnimation anim, MakeAnimation(performance, options));
  ASSIGN_OR_RETURN(gltf::AvatarGlb glb, gltf::ParseAvatarGlb(avatar_glb_bytes));
  RETURN_IF_ERROR(Annotate(gltf::AddAnimation(anim, &glb), "adding the capture animation"));
  return gltf::SerializeAvatarGlb(glb);
}

}  // namespace avatar::motion
