// Image<T>: a plain interleaved, row-major pixel buffer (y down, x right) used by the
// renderer's outputs and by the turntable dataset. No colour management: floats are linear.
#ifndef AVATAR_COMMON_RENDER_IMAGE_H_
#define AVATAR_COMMON_RENDER_IMAGE_H_

#include <cstddef>
#include <cstdint>
#include <vector>

namespace avatar::render {

template <typename T>
struct Image {
  int width = 0;
  int height = 0;
  int channels = 0;
  std::vector<T> data;  // size width * height * channels, pixel (x, y) at (y*width + x)*channels

  Image() = default;
  Image(int w, int h, int c, T fill = T()) { Reset(w, h, c, fill); }

  // Resizes (reusing capacity) and fills every element with `fill`.
  void Reset(int w, int h, int c, T fill = T()) {
    width = w;
    height = h;
    channels = c;
    data.assign(static_cast<size_t>(w) * h * c, fill);
  }
  bool empty() const { return data.empty(); }
  T* at(int x, int y) { return data.data() + (static_cast<size_t>(y) * width + x) * channels; }
  const T* at(int x, int y) const {
    return data.data() + (static_cast<size_t>(y) * width + x) * channels;
  }
};

using ImageF = Image<float>;
using ImageU8 = Image<uint8_t>;
using ImageI32 = Image<int32_t>;

}  // namespace avatar::render

#endif  // AVATAR_COMMON_RENDER_IMAGE_H_
