#include "common/render/dataset_json.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/render/image_io.h"
#include "common/util/status_macros.h"

namespace avatar::render {

using nlohmann::json;

std::string JoinKey(absl::string_view prefix, absl::string_view rel) {
  return absl::StrCat(prefix, "/", rel);
}

json CameraToJson(const Camera& c) {
  json rot = json::array();
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) rot.push_back(c.cam_from_world.linear()(r, k));
  }
  const Eigen::Vector3d t = c.cam_from_world.translation();
  return {{"width", c.width},   {"height", c.height}, {"fx", c.fx},
          {"fy", c.fy},         {"cx", c.cx},         {"cy", c.cy},
          {"near_m", c.near_m}, {"cam_from_head", {{"rotation", rot},
                                                   {"translation", {t.x(), t.y(), t.z()}}}}};
}

Camera CameraFromJson(const json& j) {
  Camera c;
  c.width = j.at("width").get<int>();
  c.height = j.at("height").get<int>();
  c.fx = j.at("fx").get<double>();
  c.fy = j.at("fy").get<double>();
  c.cx = j.at("cx").get<double>();
  c.cy = j.at("cy").get<double>();
  c.near_m = j.at("near_m").get<double>();
  const json& rot = j.at("cam_from_head").at("rotation");
  const json& t = j.at("cam_from_head").at("translation");
  Eigen::Matrix3d r;
  for (int i = 0; i < 9; ++i) r(i / 3, i % 3) = rot.at(i).get<double>();
  c.cam_from_world = Eigen::Isometry3d::Identity();
  c.cam_from_world.linear() = r;
  c.cam_from_world.translation() << t.at(0).get<double>(), t.at(1).get<double>(),
      t.at(2).get<double>();
  return c;
}

json LandmarksToJson(const std::vector<ProjectedLandmark>& landmarks,
                     const std::vector<Eigen::Vector3f>& landmarks_head) {
  json lms = json::array();
  for (size_t k = 0; k < landmarks.size(); ++k) {
    const ProjectedLandmark& l = landmarks[k];
    json lm = {{"x", l.pixel.x()},
               {"y", l.pixel.y()},
               {"depth", l.depth},
               {"visible", l.visible},
               {"in_front", l.in_front}};
    if (k < landmarks_head.size()) {
      const Eigen::Vector3f& p = landmarks_head[k];
      lm["head"] = {p.x(), p.y(), p.z()};
    }
    lms.push_back(std::move(lm));
  }
  return lms;
}

void LandmarksFromJson(const json& j, std::vector<ProjectedLandmark>* landmarks,
                       std::vector<Eigen::Vector3f>* landmarks_head) {
  for (const json& l : j) {
    ProjectedLandmark lm;
    lm.pixel = {l.at("x").get<float>(), l.at("y").get<float>()};
    lm.depth = l.at("depth").get<float>();
    lm.visible = l.at("visible").get<bool>();
    lm.in_front = l.at("in_front").get<bool>();
    landmarks->push_back(lm);
    if (l.contains("head")) {
      const json& h = l.at("head");
      landmarks_head->emplace_back(h.at(0).get<float>(), h.at(1).get<float>(),
                                   h.at(2).get<float>());
    }
  }
}

namespace {

absl::StatusOr<std::string> ReadObject(ObjectStore* store, const std::string& key) {
  auto bytes = store->Get(key);
  if (!bytes.ok()) return Annotate(bytes.status(), absl::StrCat("reading ", key));
  return bytes;
}

template <typename T>
absl::Status CheckSize(const Image<T>& image, const std::string& key, const Camera& camera) {
  if (image.width != camera.width || image.height != camera.height) {
    return absl::DataLossError(absl::StrFormat("%s is %dx%d, the camera is %dx%d", key, image.width,
                                               image.height, camera.width, camera.height));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<nlohmann::json> ReadManifestJson(ObjectStore* store, absl::string_view prefix,
                                                absl::string_view format, absl::string_view what) {
  const std::string key = JoinKey(prefix, "manifest.json");
  ASSIGN_OR_RETURN(std::string bytes, ReadObject(store, key));
  json j = json::parse(bytes, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) {
    return absl::DataLossError(absl::StrCat(key, " is not a valid ", what, " manifest: not JSON"));
  }
  const auto it = j.find("format");
  const std::string got = it != j.end() && it->is_string() ? it->get<std::string>() : "";
  if (got != format) {
    return absl::DataLossError(absl::StrCat(key, " is not a valid ", what, " manifest: format '",
                                            got, "', expected ", format));
  }
  return j;
}

absl::StatusOr<ImageF> ReadSampleImage(ObjectStore* store, const std::string& key,
                                       const Camera& camera) {
  ASSIGN_OR_RETURN(std::string png, ReadObject(store, key));
  ASSIGN_OR_RETURN(ImageF image, DecodePng(png));
  RETURN_IF_ERROR(CheckSize(image, key, camera));
  return image;
}

absl::StatusOr<ImageU8> ReadSampleLabels(ObjectStore* store, const std::string& key,
                                         const Camera& camera) {
  ASSIGN_OR_RETURN(std::string png, ReadObject(store, key));
  ASSIGN_OR_RETURN(ImageU8 image, DecodePngU8(png));
  RETURN_IF_ERROR(CheckSize(image, key, camera));
  return image;
}

}  // namespace avatar::render
