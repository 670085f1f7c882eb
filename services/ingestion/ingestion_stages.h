// Stages of the ingestion worker: "ingest" (decode, validate and extract frames of every
// input video), "analyze" (face analysis, gates, held-out split, k-d tree; analyze_stage.h)
// and "curate" (render queries -> curated real dataset; curate_stage.h).
#ifndef AVATAR_SERVICES_INGESTION_INGESTION_STAGES_H_
#define AVATAR_SERVICES_INGESTION_INGESTION_STAGES_H_

#include "common/media/video_ingest.h"
#include "services/ingestion/analyze_stage.h"
#include "services/ingestion/curate_stage.h"
#include "services/stage/stage.h"

namespace avatar {

struct IngestionStageOptions {
  // Base decode/validation options; extract_fps is overridden per job when set.
  media::IngestOptions ingest;
  AnalyzeStageOptions analyze;
  CurateStageOptions curate;
};

void RegisterIngestionStages(const IngestionStageOptions& options, StageRegistry* registry);

// The ingest stage itself, exposed for direct tests.
absl::StatusOr<StageResult> RunIngestStage(const IngestionStageOptions& options,
                                           const StageContext& context);

}  // namespace avatar

#endif  // AVATAR_SERVICES_INGESTION_INGESTION_STAGES_H_
