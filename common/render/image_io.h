// PNG encoding/decoding of renderer images through OpenImageIO, in memory (for the
// ObjectStore) or on disk (golden images). Floats map [0, 1] to the full 8- or 16-bit range.
#ifndef AVATAR_COMMON_RENDER_IMAGE_IO_H_
#define AVATAR_COMMON_RENDER_IMAGE_IO_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/render/image.h"

namespace avatar::render {

// 1..4 channels; values are clamped to [0, 1] and rounded. bits is 8 or 16.
absl::StatusOr<std::string> EncodePng(const ImageF& image, int bits = 8);
absl::StatusOr<std::string> EncodePng(const ImageU8& image);
// Any PNG (8 or 16 bit) to floats in [0, 1]; keeps the file's channel count.
absl::StatusOr<ImageF> DecodePng(absl::string_view png);
// Raw 8-bit samples (fails on a 16-bit PNG).
absl::StatusOr<ImageU8> DecodePngU8(absl::string_view png);

absl::Status WriteFile(const std::string& path, absl::string_view data);
absl::StatusOr<std::string> ReadFile(const std::string& path);

}  // namespace avatar::render

#endif  // AVATAR_COMMON_RENDER_IMAGE_IO_H_
