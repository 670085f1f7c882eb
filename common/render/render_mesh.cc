#include "common/render/render_mesh.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "common/util/status_macros.h"

namespace avatar::render {

absl::Status RenderMesh::Validate() const {
  const int nv = num_vertices();
  if (uvs.cols() != 0 && uvs.cols() != nv) {
    return absl::InvalidArgumentError(
        absl::StrFormat("mesh has %d vertices but %d uvs", nv, uvs.cols()));
  }
  if (normals.cols() != 0 && normals.cols() != nv) {
    return absl::InvalidArgumentError(
        absl::StrFormat("mesh has %d vertices but %d normals", nv, normals.cols()));
  }
  if (!triangle_region.empty() &&
      triangle_region.size() != static_cast<size_t>(num_triangles())) {
    return absl::InvalidArgumentError(
        absl::StrFormat("mesh has %d triangles but %d triangle_region labels",
                        num_triangles(), triangle_region.size()));
  }
  if (!positions.allFinite()) {
    return absl::InvalidArgumentError("mesh positions contain NaN or infinity");
  }
  for (int t = 0; t < num_triangles(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int v = triangles(k, t);
      if (v < 0 || v >= nv) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "triangle %d references vertex %d, mesh has %d vertices", t, v, nv));
      }
    }
  }
  return absl::OkStatus();
}

Eigen::Matrix3Xf ComputeVertexNormals(const Eigen::Matrix3Xf& positions,
                                      const Eigen::Matrix3Xi& triangles) {
  Eigen::Matrix3Xf normals = Eigen::Matrix3Xf::Zero(3, positions.cols());
  for (int t = 0; t < triangles.cols(); ++t) {
    const int i0 = triangles(0, t), i1 = triangles(1, t), i2 = triangles(2, t);
    // The cross product's length is twice the area: area weighting for free.
    const Eigen::Vector3f n = (positions.col(i1) - positions.col(i0))
                                  .cross(positions.col(i2) - positions.col(i0));
    normals.col(i0) += n;
    normals.col(i1) += n;
    normals.col(i2) += n;
  }
  for (int v = 0; v < normals.cols(); ++v) {
    const float len = normals.col(v).norm();
    if (len > 0) normals.col(v) /= len;
  }
  return normals;
}

absl::Status Texture::Validate() const {
  if (width < 1 || height < 1 || width > 65536 || height > 65536) {
    return absl::InvalidArgumentError(
        absl::StrFormat("texture size %dx%d must be within 1..65536", width, height));
  }
  if (rgb.size() != static_cast<size_t>(width) * height * 3) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "texture of %dx%d needs %d floats, has %d", width, height, width * height * 3,
        rgb.size()));
  }
  return absl::OkStatus();
}

namespace {

template <typename T>
absl::StatusOr<Texture> ToTexture(const Image<T>& image, float scale) {
  const int c = image.channels;
  if (image.width < 1 || image.height < 1 || (c != 1 && c != 3 && c != 4) ||
      image.data.size() != static_cast<size_t>(image.width) * image.height * c) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "texture image must be non-empty with 1, 3 or 4 channels, got %dx%d with %d",
        image.width, image.height, c));
  }
  Texture t;
  t.width = image.width;
  t.height = image.height;
  t.rgb.resize(static_cast<size_t>(t.width) * t.height * 3);
  for (size_t i = 0; i < static_cast<size_t>(t.width) * t.height; ++i) {
    for (int k = 0; k < 3; ++k) {
      t.rgb[i * 3 + k] = scale * static_cast<float>(image.data[i * c + (c == 1 ? 0 : k)]);
    }
  }
  RETURN_IF_ERROR(t.Validate());
  return t;
}

}  // namespace

absl::StatusOr<Texture> TextureFromImage(const ImageF& image) { return ToTexture(image, 1.f); }
absl::StatusOr<Texture> TextureFromImage(const ImageU8& image) {
  return ToTexture(image, 1.f / 255);
}

}  // namespace avatar::render
