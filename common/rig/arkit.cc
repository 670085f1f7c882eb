#include "common/rig/arkit.h"

#include <string>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"

namespace avatar::rig {

const std::array<const char*, kNumArkitShapes>& ArkitShapeNames() {
  static constexpr std::array<const char*, kNumArkitShapes> kNames = {
      "eyeBlinkLeft",     "eyeLookDownLeft",  "eyeLookInLeft",     "eyeLookOutLeft",
      "eyeLookUpLeft",    "eyeSquintLeft",    "eyeWideLeft",       "eyeBlinkRight",
      "eyeLookDownRight", "eyeLookInRight",   "eyeLookOutRight",   "eyeLookUpRight",
      "eyeSquintRight",   "eyeWideRight",     "jawForward",        "jawLeft",
      "jawRight",         "jawOpen",          "mouthClose",        "mouthFunnel",
      "mouthPucker",      "mouthLeft",        "mouthRight",        "mouthSmileLeft",
      "mouthSmileRight",  "mouthFrownLeft",   "mouthFrownRight",   "mouthDimpleLeft",
      "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight", "mouthRollLower",
      "mouthRollUpper",   "mouthShrugLower",  "mouthShrugUpper",   "mouthPressLeft",
      "mouthPressRight",  "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft",
      "mouthUpperUpRight", "browDownLeft",    "browDownRight",     "browInnerUp",
      "browOuterUpLeft",  "browOuterUpRight", "cheekPuff",         "cheekSquintLeft",
      "cheekSquintRight", "noseSneerLeft",    "noseSneerRight",    "tongueOut",
  };
  return kNames;
}

absl::StatusOr<int> ArkitShapeIndex(absl::string_view name) {
  const auto& names = ArkitShapeNames();
  for (int i = 0; i < kNumArkitShapes; ++i) {
    if (name == names[i]) return i;
  }
  return absl::NotFoundError(
      absl::StrCat("'", name, "' is not an ARKit blendshape name (e.g. jawOpen, eyeBlinkLeft)"));
}

int MirrorShape(int shape) {
  const std::string name = ArkitShapeNames()[shape];
  std::string partner;
  if (name == "mouthLeft") partner = "mouthRight";
  else if (name == "mouthRight") partner = "mouthLeft";
  else if (name == "jawLeft") partner = "jawRight";
  else if (name == "jawRight") partner = "jawLeft";
  else if (absl::EndsWith(name, "Left")) partner = name.substr(0, name.size() - 4) + "Right";
  else if (absl::EndsWith(name, "Right")) partner = name.substr(0, name.size() - 5) + "Left";
  else return shape;
  return *ArkitShapeIndex(partner);
}

absl::StatusOr<Eigen::VectorXf> ParseArkitWeights(absl::string_view spec) {
  Eigen::VectorXf w = Eigen::VectorXf::Zero(kNumArkitShapes);
  for (absl::string_view item : absl::StrSplit(spec, ',', absl::SkipWhitespace())) {
    item = absl::StripAsciiWhitespace(item);
    std::pair<absl::string_view, absl::string_view> kv = absl::StrSplit(item, absl::MaxSplits('=', 1));
    const absl::string_view name = absl::StripAsciiWhitespace(kv.first);
    auto idx = ArkitShapeIndex(name);
    if (!idx.ok()) return absl::InvalidArgumentError(idx.status().message());
    float value = 1.f;
    if (!kv.second.empty() && !absl::SimpleAtof(absl::StripAsciiWhitespace(kv.second), &value)) {
      return absl::InvalidArgumentError(absl::StrCat("bad weight '", kv.second, "' for ", name));
    }
    if (!(value >= 0.f && value <= 1.f)) {
      return absl::InvalidArgumentError(
          absl::StrCat("weight for ", name, " must be in [0, 1], got ", kv.second));
    }
    w[*idx] = value;
  }
  return w;
}

}  // namespace avatar::rig
