// The motion-capture result of one clip (per frame: head pose + 52 ARKit weights, or "face
// lost") and its deliverables: Live Link Face CSV, our JSON (with a reader), and a glTF
// animation added to a delivered avatar GLB.
#ifndef AVATAR_COMMON_MOTION_PERFORMANCE_H_
#define AVATAR_COMMON_MOTION_PERFORMANCE_H_

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/gltf/gltf_export.h"
#include "common/rig/arkit.h"

namespace avatar::motion {

inline constexpr int kNumWeights = rig::kNumArkitShapes;
inline constexpr char kPerformanceFormat[] = "avatar.performance/1";

// One video frame's solve. The head pose uses the rig's convention (rig::HeadPoseFromEuler):
// parent_from_head = T(translation_m) * Ry(yaw) * Rx(pitch) * Rz(roll) in the head frame
// (+Y up, +Z out of the face, +X the subject's left): pitch > 0 nose down, yaw > 0 nose
// toward +X, roll about +Z. When face_found is false the other fields are ignored (not
// validated, not written).
struct FrameSolve {
  double time_s = 0;  // presentation time from the clip start
  bool face_found = false;
  double pitch_deg = 0;
  double yaw_deg = 0;
  double roll_deg = 0;
  Eigen::Vector3d translation_m = Eigen::Vector3d::Zero();
  std::array<float, kNumWeights> weights{};  // ARKit order (rig::ArkitShapeNames), [0, 1]
};

struct Performance {
  double fps = 30;          // the clip's frame rate (timecodes count frames at this rate)
  std::vector<FrameSolve> frames;  // time_s strictly increasing
  std::string solver;       // which solver produced it, e.g. "landmark_fit" (free text)
  // INVALID_ARGUMENT naming the frame: fps not in (0, 1000], times not finite/increasing,
  // non-finite pose, weights outside [0, 1] or non-finite on a found frame.
  absl::Status Validate() const;
};

// Copies a 52-vector into frame->weights; INVALID_ARGUMENT for a wrong size, a non-finite
// value or a value outside [0, 1].
absl::Status SetWeights(const Eigen::Ref<const Eigen::VectorXf>& weights, FrameSolve* frame);

// Live Link Face CSV. Header: Timecode,BlendShapeCount, the 52 shapes in ARKit order with
// Live Link's capitalised names (EyeBlinkLeft ... TongueOut), then HeadYaw,HeadPitch,HeadRoll
// (radians, our pose convention above). The six eye-rotation columns are left out: our
// solvers only produce the eyeLook* shapes, and a made-up gaze would be worse than none, so
// BlendShapeCount is 55. Timecode HH:MM:SS:FF.mmm from time_s: whole seconds, then the frame
// within the second at `fps`, then the sub-frame fraction in thousandths. Lost frames are
// left out (no row): the timecodes of the remaining rows keep the gaps visible, and a zero
// row would snap the face to neutral in Unreal. Weights and angles with 6 decimals.
absl::StatusOr<std::string> WriteLiveLinkCsv(const Performance& performance);
// HH:MM:SS:FF.mmm of a time (exposed for tests and tools).
std::string LiveLinkTimecode(double time_s, double fps);
// "EyeBlinkLeft" for shape 0 etc.: the ARKit name with its first letter capitalised.
std::string LiveLinkShapeName(int shape);

// JSON ("format": "avatar.performance/1"): fps, solver, shape_names, pose convention, and per
// frame time_s + face_found (+ pitch/yaw/roll_deg, translation_m, weights when found).
absl::StatusOr<std::string> WritePerformanceJson(const Performance& performance);
// INVALID_ARGUMENT for malformed JSON, another format, a wrong weight count or names, or a
// performance failing Validate().
absl::StatusOr<Performance> ReadPerformanceJson(absl::string_view json);

struct AnimationOptions {
  std::string name = "capture";  // the glTF animation's name
  // Head translation in the animation. Solvers' translations are camera-relative, which
  // would move the avatar far from its origin, so by default only rotation is keyed; when
  // true each key holds translation_m minus the first found frame's.
  bool relative_translation = false;
  absl::Status Validate() const;
};

// One key per frame (at time_s): weights and head rotation (+ translation, see options).
// Lost frames hold the last found frame's values (leading lost frames the first found
// frame's), so the avatar freezes instead of snapping to neutral; a key per lost frame makes
// the hold exact under LINEAR interpolation. INVALID_ARGUMENT when no frame has a face.
absl::StatusOr<gltf::AvatarAnimation> MakeAnimation(const Performance& performance,
                                                    const AnimationOptions& options = {});

// Parses one of our avatar GLBs, adds MakeAnimation's animation and serialises it again.
// FAILED_PRECONDITION "not an avatar GLB: ..." when the rig is missing, INVALID_ARGUMENT for
// bytes that are not GLB or a bad performance.
absl::StatusOr<std::string> AnimateAvatarGlb(const std::string& avatar_glb_bytes,
                                             const Performance& performance,
                                             const AnimationOptions& options = {});

}  // namespace avatar::motion

#endif  // AVATAR_COMMON_MOTION_PERFORMANCE_H_
