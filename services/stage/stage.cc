#include "services/stage/stage.h"

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace avatar {

absl::StatusOr<std::string> StageContext::Input(const std::string& name) const {
  auto it = request->inputs().find(name);
  if (it == request->inputs().end()) {
    return absl::NotFoundError(
        absl::StrCat("stage '", request->stage(), "' needs input '", name, "'"));
  }
  return it->second;
}

std::map<std::string, std::string> StageContext::InputsWithPrefix(
    const std::string& prefix) const {
  std::map<std::string, std::string> out;
  for (const auto& [k, v] : request->inputs()) {
    if (absl::StartsWith(k, prefix)) out[k.substr(prefix.size())] = v;
  }
  return out;
}

void StageResult::AddArtifact(const std::string& name, const std::string& key,
                              const std::string& media_type) {
  v1::ArtifactRef ref;
  ref.set_name(name);
  ref.set_key(key);
  ref.set_media_type(media_type);
  artifacts.push_back(std::move(ref));
}

void StageRegistry::Register(const std::string& name, std::unique_ptr<Stage> stage) {
  stages_[name] = std::move(stage);
}

Stage* StageRegistry::Find(const std::string& name) const {
  auto it = stages_.find(name);
  return it == stages_.end() ? nullptr : it->second.get();
}

std::vector<std::string> StageRegistry::Names() const {
  std::vector<std::string> names;
  for (const auto& [k, v] : stages_) names.push_back(k);
  return names;
}

}  // namespace avatar
