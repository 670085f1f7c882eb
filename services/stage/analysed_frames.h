// The analysed-frame set: every usable video frame of a CreateAvatar job with its 68
// landmarks, features and aligned crop, and whether it is held out for evaluation. The
// analyze stage writes it (frames.json); geometry, curate, texture and evaluation read it.
#ifndef AVATAR_SERVICES_STAGE_ANALYSED_FRAMES_H_
#define AVATAR_SERVICES_STAGE_ANALYSED_FRAMES_H_

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/objstore/object_store.h"
#include "common/util/cancel.h"
#include "opencv2/core.hpp"

namespace avatar {

inline constexpr char kAnalysedFramesFormat[] = "avatar.frames/1";

struct AnalysedFrame {
  std::string id;         // "<video id>/<frame index>": the tree's item id
  std::string video;
  int frame = 0;          // index in the video's frame manifest
  std::string frame_key;  // the full frame (encoded image) in the store
  int width = 0, height = 0;
  double timestamp_s = 0;
  std::string crop_key;   // similarity-aligned crop (PNG)
  // crop pixel -> frame pixel: x_frame = image_from_crop * [x_crop, y_crop, 1].
  Eigen::Matrix<double, 2, 3> image_from_crop = Eigen::Matrix<double, 2, 3>::Zero();
  std::array<Eigen::Vector2d, 68> landmarks;  // frame pixels (dlib order)
  double pitch_deg = 0, yaw_deg = 0, roll_deg = 0;
  std::vector<float> lighting;
  std::vector<float> expression;
  double expression_norm = 0;  // L2 norm of `expression` (mm): 0 = the template's neutral
  double sharpness = 0;
  bool held_out = false;       // kept out of the tree, geometry and texture: evaluation only
};

struct AnalysedFrameSet {
  int crop_px = 0;
  std::string template_name;
  std::vector<AnalysedFrame> frames;

  std::vector<const AnalysedFrame*> Training() const;
  std::vector<const AnalysedFrame*> HeldOut() const;
  // Index by id; NOT_FOUND when absent.
  absl::StatusOr<const AnalysedFrame*> Find(const std::string& id) const;
};

absl::Status WriteAnalysedFrames(ObjectStore* store, const std::string& key,
                                 const AnalysedFrameSet& set);
// DATA_LOSS when the object is not an analysed-frame set.
absl::StatusOr<AnalysedFrameSet> ReadAnalysedFrames(ObjectStore* store, const std::string& key);

// Every frame's aligned crop (8-bit BGR, the set's crop_px), in the set's order; CANCELLED
// between frames.
absl::StatusOr<std::vector<cv::Mat>> ReadFrameCrops(ObjectStore* store, const AnalysedFrameSet& set,
                                                    const CancelToken* cancel = nullptr);

}  // namespace avatar

#endif  // AVATAR_SERVICES_STAGE_ANALYSED_FRAMES_H_
