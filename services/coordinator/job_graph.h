// The stage DAG of each job kind and which worker type runs each stage.
#ifndef AVATAR_SERVICES_COORDINATOR_JOB_GRAPH_H_
#define AVATAR_SERVICES_COORDINATOR_JOB_GRAPH_H_

#include <string>
#include <vector>

#include "avatar/v1/avatar_service.pb.h"

namespace avatar {

enum class WorkerType { kIngestion = 0, kTraining = 1, kAppearance = 2, kMotion = 3 };
constexpr int kNumWorkerTypes = 4;

// "ingestion", "training", "appearance", "motion".
const char* WorkerTypeName(WorkerType type);
bool ParseWorkerType(const std::string& name, WorkerType* type);

struct StageSpec {
  std::string name;
  std::vector<std::string> depends_on;
  WorkerType worker;
  // Share of the whole job's expected time, for job-level progress and ETA.
  double weight;
};

// CreateAvatar: ingest -> analyze -> geometry -> turntable -> curate -> train -> texture ->
// export.
// TrackMotion: ingest -> analyze -> synth-dataset -> train -> refine -> regress -> solve ->
// export.
const std::vector<StageSpec>& StagesFor(v1::JobKind kind);

// Null if the kind has no such stage.
const StageSpec* FindStage(v1::JobKind kind, const std::string& name);

}  // namespace avatar

#endif  // AVATAR_SERVICES_COORDINATOR_JOB_GRAPH_H_
