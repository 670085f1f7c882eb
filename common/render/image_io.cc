#include "common/render/image_io.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <memory>
#include <sstream>
#include <vector>

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace avatar::render {
namespace {

absl::StatusOr<std::string> EncodeRaw(int width, int height, int channels,
                                      OIIO::TypeDesc type, const void* pixels) {
  if (width < 1 || height < 1 || channels < 1 || channels > 4) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "cannot encode a %dx%d image with %d channels as PNG", width, height, channels));
  }
  try {
    std::vector<unsigned char> buf;
    OIIO::Filesystem::IOVecOutput proxy(buf);
    auto out = OIIO::ImageOutput::create("png");
    if (!out) return absl::InternalError("OpenImageIO has no PNG writer");
    OIIO::ImageSpec spec(width, height, channels, type);
    // zlib dominates dataset writing; level 3 is ~2x faster than the default 6 for a few
    // percent more bytes on renders.
    spec.attribute("png:compressionLevel", 3);
    void* proxy_ptr = &proxy;
    spec.attribute("oiio:ioproxy", OIIO::TypeDesc::PTR, &proxy_ptr);
    if (!out->open("mem.png", spec) || !out->write_image(type, pixels) || !out->close()) {
      return absl::InternalError(absl::StrCat("PNG encoding failed: ", out->geterror()));
    }
    return std::string(buf.begin(), buf.end());
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("PNG encoding threw: ", e.what()));
  }
}

template <typename T>
absl::StatusOr<Image<T>> DecodeAs(absl::string_view png, OIIO::TypeDesc type,
                                  bool require_8bit) {
  try {
    OIIO::Filesystem::IOMemReader proxy(png.data(), png.size());
    void* proxy_ptr = &proxy;
    OIIO::ImageSpec config;
    config.attribute("oiio:ioproxy", OIIO::TypeDesc::PTR, &proxy_ptr);
    auto in = OIIO::ImageInput::open("mem.png", &config);
    if (!in) {
      return absl::InvalidArgumentError(
          absl::StrCat("not a readable PNG: ", OIIO::geterror()));
    }
    const OIIO::ImageSpec& spec = in->spec();
    if (require_8bit && spec.format != OIIO::TypeDesc::UINT8) {
      return absl::InvalidArgumentError(
          absl::StrCat("expected an 8-bit PNG, got ", spec.format.c_str()));
    }
    Image<T> img(spec.width, spec.height, spec.nchannels);
    if (!in->read_image(0, 0, 0, spec.nchannels, type, img.data.data())) {
      return absl::InvalidArgumentError(absl::StrCat("PNG decoding failed: ", in->geterror()));
    }
    in->close();
    return img;
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("PNG decoding threw: ", e.what()));
  }
}

}  // namespace

absl::StatusOr<std::string> EncodePng(const ImageF& image, int bits) {
  if (bits != 8 && bits != 16) {
    return absl::InvalidArgumentError(absl::StrFormat("PNG bits must be 8 or 16, got %d", bits));
  }
  if (image.data.size() != static_cast<size_t>(image.width) * image.height * image.channels) {
    return absl::InvalidArgumentError("image data size does not match width*height*channels");
  }
  const double scale = bits == 8 ? 255.0 : 65535.0;
  auto quantize = [&](float v) {
    const double x = std::isfinite(v) ? std::clamp<double>(v, 0.0, 1.0) : 0.0;
    return static_cast<long>(x * scale + 0.5);  // x >= 0: rounds half up, no libm call
  };
  if (bits == 8) {
    std::vector<uint8_t> px(image.data.size());
    for (size_t i = 0; i < px.size(); ++i) px[i] = static_cast<uint8_t>(quantize(image.data[i]));
    return EncodeRaw(image.width, image.height, image.channels, OIIO::TypeDesc::UINT8,
                     px.data());
  }
  std::vector<uint16_t> px(image.data.size());
  for (size_t i = 0; i < px.size(); ++i) px[i] = static_cast<uint16_t>(quantize(image.data[i]));
  return EncodeRaw(image.width, image.height, image.channels, OIIO::TypeDesc::UINT16,
                   px.data());
}

absl::StatusOr<std::string> EncodePng(const ImageU8& image) {
  if (image.data.size() != static_cast<size_t>(image.width) * image.height * image.channels) {
    return absl::InvalidArgumentError("image data size does not match width*height*channels");
  }
  return EncodeRaw(image.width, image.height, image.channels, OIIO::TypeDesc::UINT8,
                   image.data.data());
}

absl::StatusOr<ImageF> DecodePng(absl::string_view png) {
  return DecodeAs<float>(png, OIIO::TypeDesc::FLOAT, false);
}

absl::StatusOr<ImageU8> DecodePngU8(absl::string_view png) {
  return DecodeAs<uint8_t>(png, OIIO::TypeDesc::UINT8, true);
}

absl::Status WriteFile(const std::string& path, absl::string_view data) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) return absl::NotFoundError(absl::StrCat("cannot open ", path, " for writing"));
  f.write(data.data(), static_cast<std::streamsize>(data.size()));
  if (!f) return absl::DataLossError(absl::StrCat("short write to ", path));
  return absl::OkStatus();
}

absl::StatusOr<std::string> ReadFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return absl::NotFoundError(absl::StrCat("cannot open ", path));
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

}  // namespace avatar::render
