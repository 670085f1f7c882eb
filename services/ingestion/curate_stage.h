// The "curate" stage (METHOD.md §1–2, §5.2): face analysis of every ingested frame, the
// hierarchical k-d tree over (pose, lighting, expression), the turntable matching against a
// pitch × yaw grid of query poses, and the curated dataset (aligned crops + landmarks +
// features + source references) with a contact sheet for people to look at.
#ifndef AVATAR_SERVICES_INGESTION_CURATE_STAGE_H_
#define AVATAR_SERVICES_INGESTION_CURATE_STAGE_H_

#include "common/curation/hierarchical_tree.h"
#include "common/curation/turntable_match.h"
#include "common/face/face_analyzer.h"
#include "services/stage/stage.h"

namespace avatar {

struct CurateStageOptions {
  face::FaceAnalyzerOptions analyzer;
  curation::TreeOptions tree;
  curation::TurntableOptions matching;
  // Query grid: pitch × yaw poses the curated set should cover (a stand-in for the
  // synthetic turntable's poses until appearance capture feeds them).
  int grid_pitch_steps = 5;
  int grid_yaw_steps = 9;
  double grid_pitch_max_deg = 20;
  double grid_yaw_max_deg = 60;
  // Aligned crop size when the job does not set train_resolution.
  int default_crop_px = 128;
  // Fewer usable frames than this fails the stage with FAILED_PRECONDITION.
  int min_usable_frames = 1;
  // Crops on the contact sheet (a square grid).
  int contact_sheet_max = 64;
};

absl::StatusOr<StageResult> RunCurateStage(const CurateStageOptions& options,
                                           const StageContext& context);

}  // namespace avatar

#endif  // AVATAR_SERVICES_INGESTION_CURATE_STAGE_H_
