// Stores the random rig set (random_rig_set.h) as a dataset in an ObjectStore, and reads it
// back. Layout under <prefix>/ (like render/turntable_dataset.h):
//   manifest.json                    written last: its presence means the set is complete
//   samples/NNNNNN/segmentation.png  8-bit RGB, T_seg region colours (antialiased edges)
//   samples/NNNNNN/labels.png        8-bit grey, head::Region per pixel, 255 = background
// manifest.json ("format": "avatar.segset/1") holds the shape names and groups, the sampling
// options, the regions, and per sample the parameters (pitch/yaw/roll_deg, 52 weights), the
// camera (intrinsics + cam_from_head of the posed head), the file keys (relative to the
// prefix) and the 68 landmarks (pixel x, y, depth, visible, in_front, head-frame point).
#ifndef AVATAR_COMMON_MOTION_SEGSET_DATASET_H_
#define AVATAR_COMMON_MOTION_SEGSET_DATASET_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/motion/random_rig_set.h"
#include "common/objstore/object_store.h"
#include "common/util/cancel.h"

namespace avatar::motion {

inline constexpr char kSegSetFormat[] = "avatar.segset/1";

// A sample's metadata as stored in the manifest (images stay in the store).
struct SegSampleInfo {
  RigSample params;
  render::Camera camera;
  std::string segmentation_key, labels_key;  // full store keys
  std::vector<Eigen::Vector3f> landmarks_head;
  std::vector<render::ProjectedLandmark> landmarks;
};

struct SegSetDataset {
  std::string prefix;
  int width = 0, height = 0;
  std::vector<SegSampleInfo> samples;
};

// Writes samples as they come, then the manifest on Finish(). Not thread-safe.
class SegSetWriter {
 public:
  // prefix: a valid key without trailing '/'; options are recorded in the manifest.
  SegSetWriter(ObjectStore* store, std::string prefix, const RandomRigSetOptions& options);
  absl::Status Add(const SegSample& sample);
  absl::StatusOr<ObjectInfo> Finish();  // writes manifest.json; unusable afterwards

 private:
  ObjectStore* store_;
  RandomRigSetOptions options_;
  SegSetDataset dataset_;
  bool finished_ = false;
};

// Samples, renders and stores the set under prefix; returns the manifest's ObjectInfo.
absl::StatusOr<ObjectInfo> WriteRandomRigSet(const head::HeadMesh& head, const rig::Rig& rig,
                                             const RandomRigSetOptions& options,
                                             ObjectStore* store, absl::string_view prefix,
                                             const CancelToken* cancel = nullptr,
                                             const ProgressFn& progress = {});

// NOT_FOUND when there is no manifest (absent or incomplete set); DATA_LOSS when it is not a
// valid segset manifest.
absl::StatusOr<SegSetDataset> ReadSegSetManifest(ObjectStore* store, absl::string_view prefix);
// Loads and decodes one sample's images.
absl::StatusOr<SegSample> ReadSegSetSample(ObjectStore* store, const SegSampleInfo& info);

}  // namespace avatar::motion

#endif  // AVATAR_COMMON_MOTION_SEGSET_DATASET_H_
