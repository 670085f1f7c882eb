#include "common/motion/segset_dataset.h"

#include <utility>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/head/head_mesh.h"
#include "common/render/image_io.h"
#include "common/render/dataset_json.h"
#include "common/util/status_macros.h"

namespace avatar::motion {
namespace {

using nlohmann::json;

json OptionsJson(const RandomRigSetOptions& o) {
  json max_active = json::object();
  for (int g = 0; g < kNumShapeGroups; ++g) {
    max_active[ShapeGroupName(static_cast<ShapeGroup>(g))] = o.max_active[g];
  }
  return {{"count", o.count},
          {"seed", o.seed},
          {"pitch_sigma_deg", o.pitch_sigma_deg},
          {"pitch_max_deg", o.pitch_max_deg},
          {"yaw_sigma_deg", o.yaw_sigma_deg},
          {"yaw_max_deg", o.yaw_max_deg},
          {"roll_sigma_deg", o.roll_sigma_deg},
          {"roll_max_deg", o.roll_max_deg},
          {"max_active", std::move(max_active)},
          {"resolution", o.resolution},
          {"fov_x_deg", o.fov_x_deg},
          {"fill", o.fill},
          {"supersampling", o.render.supersampling}};
}

}  // namespace

SegSetWriter::SegSetWriter(ObjectStore* store, std::string prefix,
                           const RandomRigSetOptions& options)
    : store_(store), options_(options) {
  dataset_.prefix = std::move(prefix);
}

absl::Status SegSetWriter::Add(const SegSample& s) {
  if (finished_) return absl::FailedPreconditionError("SegSetWriter already finished");
  if (store_ == nullptr) return absl::InvalidArgumentError("SegSetWriter has no store");
  if (dataset_.samples.empty()) {
    dataset_.width = s.camera.width;
    dataset_.height = s.camera.height;
  } else if (s.camera.width != dataset_.width || s.camera.height != dataset_.height) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "segset sample %d is %dx%d, the set is %dx%d", s.params.index, s.camera.width,
        s.camera.height, dataset_.width, dataset_.height));
  }
  SegSampleInfo info;
  info.params = s.params;
  info.camera = s.camera;
  info.landmarks_head = s.landmarks_head;
  info.landmarks = s.landmarks;
  const std::string dir =
      render::JoinKey(dataset_.prefix, absl::StrFormat("samples/%06d", s.params.index));
  info.segmentation_key = render::JoinKey(dir, "segmentation.png");
  info.labels_key = render::JoinKey(dir, "labels.png");
  auto seg = render::EncodePng(s.segmentation);
  if (!seg.ok()) return Annotate(seg.status(), "encoding segmentation");
  auto labels = render::EncodePng(s.labels);
  if (!labels.ok()) return Annotate(labels.status(), "encoding labels");
  for (const auto& [key, data] : {std::pair<const std::string&, const std::string&>(
                                      info.segmentation_key, *seg),
                                  {info.labels_key, *labels}}) {
    auto put = store_->Put(key, data);
    if (!put.ok()) return Annotate(put.status(), absl::StrCat("writing ", key));
  }
  dataset_.samples.push_back(std::move(info));
  return absl::OkStatus();
}

absl::StatusOr<ObjectInfo> SegSetWriter::Finish() {
  if (finished_) return absl::FailedPreconditionError("SegSetWriter already finished");
  finished_ = true;
  json names = json::array(), groups = json::array();
  for (int k = 0; k < rig::kNumArkitShapes; ++k) {
    names.push_back(rig::ArkitShapeNames()[k]);
    groups.push_back(ShapeGroupName(ShapeGroupOf(k)));
  }
  json regions = json::array();
  for (int r = 0; r < head::kNumRegions; ++r) {
    const auto rgb = head::RegionColor(static_cast<head::Region>(r));
    regions.push_back({{"label", r},
                       {"name", head::RegionName(static_cast<head::Region>(r))},
                       {"rgb8", {rgb[0], rgb[1], rgb[2]}}});
  }
  json samples = json::array();
  const size_t rel_start = dataset_.prefix.size() + 1;
  for (const SegSampleInfo& s : dataset_.samples) {
    json lms = render::LandmarksToJson(s.landmarks, s.landmarks_head);
    json w = json::array();
    for (int k = 0; k < s.params.weights.size(); ++k) w.push_back(s.params.weights[k]);
    samples.push_back({{"index", s.params.index},
                       {"pitch_deg", s.params.pitch_deg},
                       {"yaw_deg", s.params.yaw_deg},
                       {"roll_deg", s.params.roll_deg},
                       {"weights", std::move(w)},
                       {"camera", render::CameraToJson(s.camera)},
                       {"files",
                        {{"segmentation", s.segmentation_key.substr(rel_start)},
                         {"labels", s.labels_key.substr(rel_start)}}},
                       {"landmarks", std::move(lms)}});
  }
  const json manifest = {
      {"format", kSegSetFormat},
      {"count", dataset_.samples.size()},
      {"width", dataset_.width},
      {"height", dataset_.height},
      {"shape_names", std::move(names)},
      {"shape_groups", std::move(groups)},
      {"options", OptionsJson(options_)},
      {"conventions",
       {{"pose", "world_from_head = Ry(yaw) Rx(pitch) Rz(roll) (rig::HeadPoseFromEuler): pitch > "
                 "0 nose down, yaw > 0 nose toward +X (subject's left)"},
        {"camera", "x right, y down, looking down +z; pixel (i, j) centre at (i, j)"},
        {"head", "metres; +Y up, +Z out of the face, +X the subject's left"},
        {"cam_from_head", "x_cam = rotation (row-major) * x_head + translation, posed head"},
        {"labels_png", "8-bit grey region label, 255 = background"}}},
      {"regions", std::move(regions)},
      {"samples", std::move(samples)}};
  const std::string key = render::JoinKey(dataset_.prefix, "manifest.json");
  auto put = store_->Put(key, manifest.dump(1));
  if (!put.ok()) return Annotate(put.status(), absl::StrCat("writing ", key));
  return put;
}

absl::StatusOr<ObjectInfo> WriteRandomRigSet(const head::HeadMesh& head, const rig::Rig& rig,
                                             const RandomRigSetOptions& options,
                                             ObjectStore* store, absl::string_view prefix,
                                             const CancelToken* cancel,
                                             const ProgressFn& progress) {
  if (store == nullptr) return absl::InvalidArgumentError("WriteRandomRigSet: null store");
  RETURN_IF_ERROR(
      Annotate(ValidateKey(render::JoinKey(prefix, "manifest.json")), "segset prefix"));
  SegSetWriter writer(store, std::string(prefix), options);
  RETURN_IF_ERROR(RenderRandomRigSet(
      head, rig, options, [&](SegSample&& s) { return writer.Add(s); }, cancel, progress));
  return writer.Finish();
}

absl::StatusOr<SegSetDataset> ReadSegSetManifest(ObjectStore* store, absl::string_view prefix) {
  if (store == nullptr) return absl::InvalidArgumentError("ReadSegSetManifest: null store");
  const std::string key = render::JoinKey(prefix, "manifest.json");
  ASSIGN_OR_RETURN(const json j, render::ReadManifestJson(store, prefix, kSegSetFormat, "segset"));
  SegSetDataset ds;
  ds.prefix = std::string(prefix);
  try {
    ds.width = j.at("width").get<int>();
    ds.height = j.at("height").get<int>();
    for (const json& s : j.at("samples")) {
      SegSampleInfo info;
      info.params.index = s.at("index").get<int>();
      info.params.pitch_deg = s.at("pitch_deg").get<double>();
      info.params.yaw_deg = s.at("yaw_deg").get<double>();
      info.params.roll_deg = s.at("roll_deg").get<double>();
      const json& w = s.at("weights");
      if (w.size() != rig::kNumArkitShapes) {
        return absl::DataLossError(absl::StrFormat("%s: sample %d has %d weights, expected %d",
                                                   key, info.params.index, w.size(),
                                                   rig::kNumArkitShapes));
      }
      info.params.weights.resize(rig::kNumArkitShapes);
      for (int k = 0; k < rig::kNumArkitShapes; ++k) info.params.weights[k] = w[k].get<float>();
      info.camera = render::CameraFromJson(s.at("camera"));
      const json& files = s.at("files");
      info.segmentation_key =
          render::JoinKey(prefix, files.at("segmentation").get<std::string>());
      info.labels_key = render::JoinKey(prefix, files.at("labels").get<std::string>());
      render::LandmarksFromJson(s.at("landmarks"), &info.landmarks, &info.landmarks_head);
      ds.samples.push_back(std::move(info));
    }
    if (j.at("count").get<size_t>() != ds.samples.size()) {
      return absl::DataLossError(absl::StrCat(key, " lists ", ds.samples.size(),
                                              " samples but count is ",
                                              j.at("count").get<size_t>()));
    }
  } catch (const json::exception& e) {
    return absl::DataLossError(absl::StrCat(key, " is not a valid segset manifest: ", e.what()));
  }
  return ds;
}

absl::StatusOr<SegSample> ReadSegSetSample(ObjectStore* store, const SegSampleInfo& info) {
  if (store == nullptr) return absl::InvalidArgumentError("ReadSegSetSample: null store");
  SegSample s;
  s.params = info.params;
  s.camera = info.camera;
  s.landmarks_head = info.landmarks_head;
  s.landmarks = info.landmarks;
  ASSIGN_OR_RETURN(s.segmentation,
                   render::ReadSampleImage(store, info.segmentation_key, info.camera));
  ASSIGN_OR_RETURN(s.labels, render::ReadSampleLabels(store, info.labels_key, info.camera));
  return s;
}

}  // namespace avatar::motion
