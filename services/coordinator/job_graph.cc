#include "services/coordinator/job_graph.h"

namespace avatar {

const char* WorkerTypeName(WorkerType type) {
  switch (type) {
    case WorkerType::kIngestion: return "ingestion";
    case WorkerType::kTraining: return "training";
    case WorkerType::kAppearance: return "appearance";
    case WorkerType::kMotion: return "motion";
  }
  return "unknown";
}

bool ParseWorkerType(const std::string& name, WorkerType* type) {
  for (int i = 0; i < kNumWorkerTypes; ++i) {
    if (name == WorkerTypeName(static_cast<WorkerType>(i))) {
      *type = static_cast<WorkerType>(i);
      return true;
    }
  }
  return false;
}

const std::vector<StageSpec>& StagesFor(v1::JobKind kind) {
  // Weights reflect the measured (or, for stages not yet built, expected) share of time on
  // 2 cores; training dominates both jobs.
  static const auto* kAvatar = new std::vector<StageSpec>{
      {"ingest", {}, WorkerType::kIngestion, 0.03},
      {"analyze", {"ingest"}, WorkerType::kIngestion, 0.05},
      {"geometry", {"analyze"}, WorkerType::kAppearance, 0.02},
      {"turntable", {"geometry"}, WorkerType::kAppearance, 0.03},
      {"curate", {"turntable"}, WorkerType::kIngestion, 0.02},
      {"train", {"curate"}, WorkerType::kTraining, 0.70},
      {"texture", {"train"}, WorkerType::kAppearance, 0.10},
      {"export", {"texture"}, WorkerType::kAppearance, 0.05},
  };
  static const auto* kMotion = new std::vector<StageSpec>{
      {"ingest", {}, WorkerType::kIngestion, 0.05},
      {"analyze", {"ingest"}, WorkerType::kIngestion, 0.05},
      {"synth-dataset", {"analyze"}, WorkerType::kMotion, 0.10},
      {"train", {"synth-dataset"}, WorkerType::kTraining, 0.53},
      {"refine", {"train"}, WorkerType::kMotion, 0.04},
      {"regress", {"refine"}, WorkerType::kMotion, 0.08},
      {"solve", {"regress"}, WorkerType::kMotion, 0.15},
      {"export", {"solve"}, WorkerType::kMotion, 0.05},
  };
  static const auto* kNone = new std::vector<StageSpec>{};
  switch (kind) {
    case v1::CREATE_AVATAR: return *kAvatar;
    case v1::TRACK_MOTION: return *kMotion;
    default: return *kNone;
  }
}

const StageSpec* FindStage(v1::JobKind kind, const std::string& name) {
  for (const auto& s : StagesFor(kind)) {
    if (s.name == name) return &s;
  }
  return nullptr;
}

}  // namespace avatar
