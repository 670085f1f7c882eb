// T_seg as a texture: each region's flat colour painted into the head's UV atlas, so any
// textured renderer (or a glTF viewer) can show the segmentation without per-triangle colours.
#ifndef AVATAR_COMMON_HEAD_SEGMENTATION_ATLAS_H_
#define AVATAR_COMMON_HEAD_SEGMENTATION_ATLAS_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/head/head_mesh.h"

namespace avatar::head {

struct AtlasImage {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> rgb;  // row-major, top row = v 0
};

// Rasterises every triangle's UV footprint with RegionColor(triangle_region), then grows the
// painted area by gutter_px texels so bilinear lookups at chart borders stay in-region.
// Texels outside every chart stay black. INVALID_ARGUMENT unless 16 <= size_px <= 8192.
absl::StatusOr<AtlasImage> SegmentationAtlas(const HeadMesh& mesh, int size_px = 1024,
                                             int gutter_px = 2);

}  // namespace avatar::head

#endif  // AVATAR_COMMON_HEAD_SEGMENTATION_ATLAS_H_
