// The 52 ARKit blendshape names in ARKit's canonical order (ARFaceAnchor.BlendShapeLocation
// as listed by Apple and used by Live Link Face / three.js ARKit avatars), and their mirrors.
#ifndef AVATAR_COMMON_RIG_ARKIT_H_
#define AVATAR_COMMON_RIG_ARKIT_H_

#include <array>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace avatar::rig {

constexpr int kNumArkitShapes = 52;

enum ArkitShape : int {
  kEyeBlinkLeft = 0, kEyeLookDownLeft, kEyeLookInLeft, kEyeLookOutLeft, kEyeLookUpLeft,
  kEyeSquintLeft, kEyeWideLeft, kEyeBlinkRight, kEyeLookDownRight, kEyeLookInRight,
  kEyeLookOutRight, kEyeLookUpRight, kEyeSquintRight, kEyeWideRight, kJawForward, kJawLeft,
  kJawRight, kJawOpen, kMouthClose, kMouthFunnel, kMouthPucker, kMouthLeft, kMouthRight,
  kMouthSmileLeft, kMouthSmileRight, kMouthFrownLeft, kMouthFrownRight, kMouthDimpleLeft,
  kMouthDimpleRight, kMouthStretchLeft, kMouthStretchRight, kMouthRollLower, kMouthRollUpper,
  kMouthShrugLower, kMouthShrugUpper, kMouthPressLeft, kMouthPressRight, kMouthLowerDownLeft,
  kMouthLowerDownRight, kMouthUpperUpLeft, kMouthUpperUpRight, kBrowDownLeft, kBrowDownRight,
  kBrowInnerUp, kBrowOuterUpLeft, kBrowOuterUpRight, kCheekPuff, kCheekSquintLeft,
  kCheekSquintRight, kNoseSneerLeft, kNoseSneerRight, kTongueOut,
};

// Names exactly as ARKit spells them, indexed by ArkitShape.
const std::array<const char*, kNumArkitShapes>& ArkitShapeNames();
// Index of a name; NOT_FOUND (listing nothing else) for unknown names. Case-sensitive.
absl::StatusOr<int> ArkitShapeIndex(absl::string_view name);
// The left/right partner (eyeBlinkLeft <-> eyeBlinkRight, mouthLeft <-> mouthRight); the
// shape itself for symmetric shapes (jawOpen, browInnerUp, ...).
int MirrorShape(int shape);

// Parses "jawOpen=0.5,eyeBlinkLeft=1" (a bare name means 1) into a 52-vector; unnamed shapes
// are 0. INVALID_ARGUMENT for an unknown name, a bad number or a value outside [0, 1].
absl::StatusOr<Eigen::VectorXf> ParseArkitWeights(absl::string_view spec);

}  // namespace avatar::rig

#endif  // AVATAR_COMMON_RIG_ARKIT_H_
