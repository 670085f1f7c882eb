#include "services/stage/analysed_frames.h"

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "common/util/status_macros.h"
#include "services/stage/stage_io.h"

namespace avatar {

using nlohmann::json;

std::vector<const AnalysedFrame*> AnalysedFrameSet::Training() const {
  std::vector<const AnalysedFrame*> out;
  for (const auto& f : frames) if (!f.held_out) out.push_back(&f);
  return out;
}

std::vector<const AnalysedFrame*> AnalysedFrameSet::HeldOut() const {
  std::vector<const AnalysedFrame*> out;
  for (const auto& f : frames) if (f.held_out) out.push_back(&f);
  return out;
}

absl::StatusOr<const AnalysedFrame*> AnalysedFrameSet::Find(const std::string& id) const {
  for (const auto& f : frames) if (f.id == id) return &f;
  return absl::NotFoundError(absl::StrCat("frame ", id, " is not in the analysed set"));
}

absl::Status WriteAnalysedFrames(ObjectStore* store, const std::string& key,
                                 const AnalysedFrameSet& set) {
  json frames = json::array();
  for (const AnalysedFrame& f : set.frames) {
    json lm = json::array();
    for (const auto& p : f.landmarks) lm.push_back({p.x(), p.y()});
    const auto& T = f.image_from_crop;
    frames.push_back({{"id", f.id},
                      {"video", f.video},
                      {"frame", f.frame},
                      {"frame_key", f.frame_key},
                      {"width", f.width},
                      {"height", f.height},
                      {"timestamp_s", f.timestamp_s},
                      {"crop_key", f.crop_key},
                      {"image_from_crop", {T(0, 0), T(0, 1), T(0, 2), T(1, 0), T(1, 1), T(1, 2)}},
                      {"landmarks", lm},
                      {"pitch_deg", f.pitch_deg},
                      {"yaw_deg", f.yaw_deg},
                      {"roll_deg", f.roll_deg},
                      {"lighting", f.lighting},
                      {"expression", f.expression},
                      {"expression_norm", f.expression_norm},
                      {"sharpness", f.sharpness},
                      {"held_out", f.held_out}});
  }
  return PutJson(store, key,
                 {{"format", kAnalysedFramesFormat},
                  {"crop_px", set.crop_px},
                  {"template", set.template_name},
                  {"frames", frames}});
}

absl::StatusOr<AnalysedFrameSet> ReadAnalysedFrames(ObjectStore* store, const std::string& key) {
  ASSIGN_OR_RETURN(json j, GetJson(store, key));
  auto bad = [&](const std::string& why) {
    return absl::DataLossError(absl::StrCat(key, " is not an analysed-frame set: ", why));
  };
  if (j.value("format", "") != kAnalysedFramesFormat) return bad("wrong format tag");
  AnalysedFrameSet set;
  try {
    set.crop_px = j.at("crop_px").get<int>();
    set.template_name = j.value("template", "");
    for (const json& e : j.at("frames")) {
      AnalysedFrame f;
      f.id = e.at("id").get<std::string>();
      f.video = e.at("video").get<std::string>();
      f.frame = e.at("frame").get<int>();
      f.frame_key = e.at("frame_key").get<std::string>();
      f.width = e.at("width").get<int>();
      f.height = e.at("height").get<int>();
      f.timestamp_s = e.value("timestamp_s", 0.0);
      f.crop_key = e.at("crop_key").get<std::string>();
      const auto& T = e.at("image_from_crop");
      if (T.size() != 6) return bad("image_from_crop needs 6 numbers");
      for (int i = 0; i < 6; ++i) f.image_from_crop(i / 3, i % 3) = T[i].get<double>();
      const auto& lm = e.at("landmarks");
      if (lm.size() != 68) return bad(absl::StrCat("frame ", f.id, " has ", lm.size(), " landmarks"));
      for (int i = 0; i < 68; ++i) f.landmarks[i] = {lm[i][0].get<double>(), lm[i][1].get<double>()};
      f.pitch_deg = e.at("pitch_deg").get<double>();
      f.yaw_deg = e.at("yaw_deg").get<double>();
      f.roll_deg = e.value("roll_deg", 0.0);
      f.lighting = e.at("lighting").get<std::vector<float>>();
      f.expression = e.at("expression").get<std::vector<float>>();
      f.expression_norm = e.value("expression_norm", 0.0);
      f.sharpness = e.value("sharpness", 0.0);
      f.held_out = e.value("held_out", false);
      set.frames.push_back(std::move(f));
    }
  } catch (const json::exception& e) {
    return bad(e.what());
  }
  return set;
}

absl::StatusOr<std::vector<cv::Mat>> ReadFrameCrops(ObjectStore* store, const AnalysedFrameSet& set,
                                                    const CancelToken* cancel) {
  std::vector<cv::Mat> out;
  for (const AnalysedFrame& f : set.frames) {
    if (cancel != nullptr) RETURN_IF_ERROR(cancel->Check());
    ASSIGN_OR_RETURN(cv::Mat img, GetImage(store, f.crop_key));
    out.push_back(std::move(img));
  }
  return out;
}

}  // namespace avatar
