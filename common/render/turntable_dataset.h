// Stores a turntable as a synthetic dataset in an ObjectStore, and reads it back.
// Layout under <prefix>/:
//   manifest.json                 written last: its presence means the dataset is complete
//   samples/NNNNNN/color.png      8-bit RGB, rendered values (linear, no gamma applied)
//   samples/NNNNNN/segmentation.png  8-bit RGB, T_seg region colours (antialiased edges)
//   samples/NNNNNN/labels.png     8-bit grey, region label per pixel, 255 = background
//   samples/NNNNNN/uv.png         16-bit RGB: R = u, G = v (glTF UV, [0, 1] -> 0..65535,
//                                 clamped), B = 65535 where the pixel has a surface, else 0
// manifest.json ("format": "avatar.turntable/1") holds per sample the view (yaw_deg,
// pitch_deg), the camera (fx, fy, cx, cy, width, height, near_m), cam_from_head (row-major
// rotation + translation: x_cam = R x_head + t, camera x right, y down, looking down +z),
// the file keys (relative to the prefix) and the 68 landmarks (pixel x, y in the renderer's
// convention, depth, visible, head-frame point); plus the region names and colours.
#ifndef AVATAR_COMMON_RENDER_TURNTABLE_DATASET_H_
#define AVATAR_COMMON_RENDER_TURNTABLE_DATASET_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/objstore/object_store.h"
#include "common/render/turntable.h"
#include "common/util/cancel.h"

namespace avatar::render {

inline constexpr char kTurntableFormat[] = "avatar.turntable/1";

struct TurntableRegion {
  int label = 0;
  std::string name;
  Eigen::Vector3f rgb = Eigen::Vector3f::Zero();  // [0, 1]
};

// A sample's metadata as stored in the manifest (images stay in the store).
struct TurntableSampleInfo {
  int index = 0;
  TurntableView view;
  Camera camera;
  std::string color_key, segmentation_key, labels_key, uv_key;  // full store keys
  std::vector<Eigen::Vector3f> landmarks_head;
  std::vector<ProjectedLandmark> landmarks;
};

struct TurntableDataset {
  std::string prefix;
  int width = 0, height = 0;
  std::vector<TurntableRegion> regions;
  std::vector<TurntableSampleInfo> samples;
};

// Writes samples as they come, then the manifest on Finish(). Not thread-safe.
class TurntableWriter {
 public:
  // prefix: a valid key without trailing '/', e.g. "users/u1/turntable".
  TurntableWriter(ObjectStore* store, std::string prefix, std::vector<TurntableRegion> regions);
  absl::Status Add(const TurntableSample& sample);
  // Writes manifest.json; the writer is unusable afterwards.
  absl::StatusOr<ObjectInfo> Finish();

 private:
  ObjectStore* store_;
  TurntableDataset dataset_;
  bool finished_ = false;
};

// Renders the turntable and stores it under prefix; returns the manifest's ObjectInfo.
absl::StatusOr<ObjectInfo> WriteTurntableDataset(const TurntableScene& scene,
                                                 const TurntableOptions& options,
                                                 ObjectStore* store, absl::string_view prefix,
                                                 const CancelToken* cancel = nullptr,
                                                 const ProgressFn& progress = {});

// NOT_FOUND when there is no manifest (absent or incomplete dataset); DATA_LOSS when the
// manifest is not a valid turntable manifest.
absl::StatusOr<TurntableDataset> ReadTurntableManifest(ObjectStore* store,
                                                       absl::string_view prefix);
// Loads and decodes one sample's images (uv and uv_mask from uv.png).
absl::StatusOr<TurntableSample> ReadTurntableSample(ObjectStore* store,
                                                    const TurntableSampleInfo& info);

}  // namespace avatar::render

#endif  // AVATAR_COMMON_RENDER_TURNTABLE_DATASET_H_
