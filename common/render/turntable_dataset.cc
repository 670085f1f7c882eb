#include "common/render/turntable_dataset.h"

#include <algorithm>
#include <utility>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/render/image_io.h"
#include "common/render/dataset_json.h"
#include "common/util/status_macros.h"

namespace avatar::render {
namespace {

using nlohmann::json;

std::string SampleDir(int index) { return absl::StrFormat("samples/%06d", index); }

// u, v and the mask packed into one 16-bit RGB image.
ImageF PackUv(const ImageF& uv, const ImageU8& mask) {
  ImageF packed(uv.width, uv.height, 3);
  for (int i = 0; i < uv.width * uv.height; ++i) {
    packed.data[i * 3] = uv.data[i * 2];
    packed.data[i * 3 + 1] = uv.data[i * 2 + 1];
    packed.data[i * 3 + 2] = mask.data[i] ? 1.f : 0.f;
  }
  return packed;
}

absl::StatusOr<std::string> EncodeOrAnnotate(absl::StatusOr<std::string> png,
                                             absl::string_view what) {
  if (!png.ok()) return Annotate(png.status(), absl::StrCat("encoding ", what));
  return png;
}

}  // namespace

TurntableWriter::TurntableWriter(ObjectStore* store, std::string prefix,
                                 std::vector<TurntableRegion> regions)
    : store_(store) {
  dataset_.prefix = std::move(prefix);
  dataset_.regions = std::move(regions);
}

absl::Status TurntableWriter::Add(const TurntableSample& s) {
  if (finished_) return absl::FailedPreconditionError("TurntableWriter already finished");
  if (store_ == nullptr) return absl::InvalidArgumentError("TurntableWriter has no store");
  if (dataset_.samples.empty()) {
    dataset_.width = s.camera.width;
    dataset_.height = s.camera.height;
  } else if (s.camera.width != dataset_.width || s.camera.height != dataset_.height) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "turntable sample %d is %dx%d, the dataset is %dx%d", s.index, s.camera.width,
        s.camera.height, dataset_.width, dataset_.height));
  }
  TurntableSampleInfo info;
  info.index = s.index;
  info.view = s.view;
  info.camera = s.camera;
  info.landmarks_head = s.landmarks_head;
  info.landmarks = s.landmarks;
  const std::string dir = JoinKey(dataset_.prefix, SampleDir(s.index));
  info.color_key = JoinKey(dir, "color.png");
  info.segmentation_key = JoinKey(dir, "segmentation.png");
  info.labels_key = JoinKey(dir, "labels.png");
  info.uv_key = JoinKey(dir, "uv.png");
  ASSIGN_OR_RETURN(std::string color, EncodeOrAnnotate(EncodePng(s.color), "colour"));
  ASSIGN_OR_RETURN(std::string seg,
                   EncodeOrAnnotate(EncodePng(s.segmentation), "segmentation"));
  ASSIGN_OR_RETURN(std::string labels, EncodeOrAnnotate(EncodePng(s.labels), "labels"));
  ASSIGN_OR_RETURN(std::string uv,
                   EncodeOrAnnotate(EncodePng(PackUv(s.uv, s.uv_mask), 16), "uv"));
  const std::pair<const std::string*, const std::string*> files[] = {
      {&info.color_key, &color},
      {&info.segmentation_key, &seg},
      {&info.labels_key, &labels},
      {&info.uv_key, &uv}};
  for (const auto& [key, data] : files) {
    auto put = store_->Put(*key, *data);
    if (!put.ok()) return Annotate(put.status(), absl::StrCat("writing ", *key));
  }
  dataset_.samples.push_back(std::move(info));
  return absl::OkStatus();
}

absl::StatusOr<ObjectInfo> TurntableWriter::Finish() {
  if (finished_) return absl::FailedPreconditionError("TurntableWriter already finished");
  finished_ = true;
  json regions = json::array();
  for (const TurntableRegion& r : dataset_.regions) {
    regions.push_back({{"label", r.label},
                       {"name", r.name},
                       {"rgb", {r.rgb.x(), r.rgb.y(), r.rgb.z()}}});
  }
  json samples = json::array();
  const size_t rel_start = dataset_.prefix.size() + 1;
  for (const TurntableSampleInfo& s : dataset_.samples) {
    json lms = LandmarksToJson(s.landmarks, s.landmarks_head);
    samples.push_back({{"index", s.index},
                       {"yaw_deg", s.view.yaw_deg},
                       {"pitch_deg", s.view.pitch_deg},
                       {"camera", CameraToJson(s.camera)},
                       {"files",
                        {{"color", s.color_key.substr(rel_start)},
                         {"segmentation", s.segmentation_key.substr(rel_start)},
                         {"labels", s.labels_key.substr(rel_start)},
                         {"uv", s.uv_key.substr(rel_start)}}},
                       {"landmarks", std::move(lms)}});
  }
  const json manifest = {
      {"format", kTurntableFormat},
      {"count", dataset_.samples.size()},
      {"width", dataset_.width},
      {"height", dataset_.height},
      {"conventions",
       {{"camera", "x right, y down, looking down +z; pixel (i, j) centre at (i, j)"},
        {"head", "metres; +Y up, +Z out of the face, +X the subject's left"},
        {"cam_from_head", "x_cam = rotation (row-major) * x_head + translation"},
        {"uv", "glTF: (0, 0) top-left of the texture, v down"},
        {"uv_png", "16-bit RGB: R = u, G = v scaled [0, 1] -> 0..65535, B = 65535 valid"},
        {"labels_png", "8-bit grey region label, 255 = background"}}},
      {"regions", std::move(regions)},
      {"samples", std::move(samples)}};
  const std::string key = JoinKey(dataset_.prefix, "manifest.json");
  auto put = store_->Put(key, manifest.dump(1));
  if (!put.ok()) return Annotate(put.status(), absl::StrCat("writing ", key));
  return put;
}

absl::StatusOr<ObjectInfo> WriteTurntableDataset(const TurntableScene& scene,
                                                 const TurntableOptions& options,
                                                 ObjectStore* store, absl::string_view prefix,
                                                 const CancelToken* cancel,
                                                 const ProgressFn& progress) {
  if (store == nullptr) return absl::InvalidArgumentError("WriteTurntableDataset: null store");
  RETURN_IF_ERROR(Annotate(ValidateKey(JoinKey(prefix, "manifest.json")), "turntable prefix"));
  std::vector<TurntableRegion> regions;
  for (size_t r = 0; r < scene.region_colors.size(); ++r) {
    TurntableRegion reg;
    reg.label = static_cast<int>(r);
    reg.name = r < scene.region_names.size() ? scene.region_names[r] : absl::StrCat(r);
    reg.rgb = scene.region_colors[r];
    regions.push_back(std::move(reg));
  }
  TurntableWriter writer(store, std::string(prefix), std::move(regions));
  RETURN_IF_ERROR(RenderTurntable(
      scene, options, [&](TurntableSample&& s) { return writer.Add(s); }, cancel, progress));
  return writer.Finish();
}

absl::StatusOr<TurntableDataset> ReadTurntableManifest(ObjectStore* store,
                                                       absl::string_view prefix) {
  if (store == nullptr) return absl::InvalidArgumentError("ReadTurntableManifest: null store");
  const std::string key = JoinKey(prefix, "manifest.json");
  ASSIGN_OR_RETURN(const json j, ReadManifestJson(store, prefix, kTurntableFormat, "turntable"));
  TurntableDataset ds;
  ds.prefix = std::string(prefix);
  try {
    ds.width = j.at("width").get<int>();
    ds.height = j.at("height").get<int>();
    for (const json& r : j.at("regions")) {
      TurntableRegion reg;
      reg.label = r.at("label").get<int>();
      reg.name = r.at("name").get<std::string>();
      for (int c = 0; c < 3; ++c) reg.rgb[c] = r.at("rgb").at(c).get<float>();
      ds.regions.push_back(std::move(reg));
    }
    for (const json& s : j.at("samples")) {
      TurntableSampleInfo info;
      info.index = s.at("index").get<int>();
      info.view.yaw_deg = s.at("yaw_deg").get<double>();
      info.view.pitch_deg = s.at("pitch_deg").get<double>();
      info.camera = CameraFromJson(s.at("camera"));
      const json& files = s.at("files");
      info.color_key = JoinKey(prefix, files.at("color").get<std::string>());
      info.segmentation_key = JoinKey(prefix, files.at("segmentation").get<std::string>());
      info.labels_key = JoinKey(prefix, files.at("labels").get<std::string>());
      info.uv_key = JoinKey(prefix, files.at("uv").get<std::string>());
      LandmarksFromJson(s.at("landmarks"), &info.landmarks, &info.landmarks_head);
      ds.samples.push_back(std::move(info));
    }
    if (j.at("count").get<size_t>() != ds.samples.size()) {
      return absl::DataLossError(absl::StrCat(key, " lists ", ds.samples.size(),
                                              " samples but count is ",
                                              j.at("count").get<size_t>()));
    }
  } catch (const json::exception& e) {
    return absl::DataLossError(absl::StrCat(key, " is not a valid turntable manifest: ",
                                            e.what()));
  }
  return ds;
}

absl::StatusOr<TurntableSample> ReadTurntableSample(ObjectStore* store,
                                                    const TurntableSampleInfo& info) {
  if (store == nullptr) return absl::InvalidArgumentError("ReadTurntableSample: null store");
  TurntableSample s;
  s.index = info.index;
  s.view = info.view;
  s.camera = info.camera;
  s.landmarks_head = info.landmarks_head;
  s.landmarks = info.landmarks;
  ASSIGN_OR_RETURN(s.color, ReadSampleImage(store, info.color_key, info.camera));
  ASSIGN_OR_RETURN(s.segmentation, ReadSampleImage(store, info.segmentation_key, info.camera));
  ASSIGN_OR_RETURN(s.labels, ReadSampleLabels(store, info.labels_key, info.camera));
  ASSIGN_OR_RETURN(ImageF packed, ReadSampleImage(store, info.uv_key, info.camera));
  if (packed.channels != 3) {
    return absl::DataLossError(absl::StrCat(info.uv_key, " must have 3 channels"));
  }
  s.uv.Reset(packed.width, packed.height, 2);
  s.uv_mask.Reset(packed.width, packed.height, 1);
  for (int i = 0; i < packed.width * packed.height; ++i) {
    s.uv.data[i * 2] = packed.data[i * 3];
    s.uv.data[i * 2 + 1] = packed.data[i * 3 + 1];
    s.uv_mask.data[i] = packed.data[i * 3 + 2] > 0.5f ? 1 : 0;
  }
  return s;
}

}  // namespace avatar::render
