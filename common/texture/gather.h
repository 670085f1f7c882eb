// Photon gathering (METHOD.md §5 step 5): per texel, the K nearest photons of the texel's own
// chart, inverse-distance-weighted into a colour, with confidence 1 / (gathering radius).
// Also the confidence-weighted merge of two estimates (§5 step 6).
#ifndef AVATAR_COMMON_TEXTURE_GATHER_H_
#define AVATAR_COMMON_TEXTURE_GATHER_H_

#include <opencv2/core.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/texture/photon_map.h"
#include "common/util/cancel.h"

namespace avatar::texture {

struct TextureEstimate {
  cv::Mat color;       // CV_32FC3, same channel order as the photons; 0 where no data
  cv::Mat confidence;  // CV_32F, 1 / radius in texels; 0 = no data
};

struct GatherOptions {
  int size = 1024;  // texture is size x size texels; texel_chart must match
  int k = 16;       // photons gathered per texel (fewer when a chart has fewer)
  // Texels whose K-th photon lies farther than this (texels) get confidence 0 (no data).
  float max_radius_texels = 8.f;
  // IDW weight w_i = photon weight / (d_i + idw_epsilon_texels): keeps a photon sitting on
  // the texel centre from taking all the weight.
  float idw_epsilon_texels = 0.5f;
  // Confidence is 1 / max(r, min_radius_texels) so it stays finite when photons coincide.
  float min_radius_texels = 1e-3f;
  int num_threads = 0;  // 0: std::thread::hardware_concurrency()
  absl::Status Validate() const;
};

// texel_chart: CV_8U, size x size, chart id per texel (kNoChart: not gathered; see
// RasterizeCharts). Texel (i, j)'s centre is at uv ((i + 0.5) / size, (j + 0.5) / size).
// INVALID_ARGUMENT for an empty photon map, wrong types or sizes; CANCELLED when cancelled.
// progress (may be empty) is called from one thread only.
absl::StatusOr<TextureEstimate> GatherTexture(const PhotonMap& photons, const cv::Mat& texel_chart,
                                              const GatherOptions& options,
                                              const CancelToken* cancel = nullptr,
                                              const ProgressFn& progress = {});

struct MergeOptions {
  // Blend weights are confidence^power: 1 is the plain confidence-weighted mean, larger
  // values let the sharper (higher-confidence) source dominate more.
  float confidence_power = 1.f;
  absl::Status Validate() const;
};

// Per texel: colour = (wa * A + wb * B) / (wa + wb) with w = confidence^power, confidence =
// max(ca, cb) (confidence is a resolution, 1/radius; two sources do not make it finer).
// Texels where both are 0 stay colour 0, confidence 0. INVALID_ARGUMENT on type/size mismatch.
absl::StatusOr<TextureEstimate> MergeByConfidence(const TextureEstimate& a,
                                                  const TextureEstimate& b,
                                                  const MergeOptions& options = {});

// INVALID_ARGUMENT unless color is CV_32FC3 and confidence CV_32F of the same size.
absl::Status ValidateEstimate(const TextureEstimate& e, const char* what);

}  // namespace avatar::texture

#endif  // AVATAR_COMMON_TEXTURE_GATHER_H_
