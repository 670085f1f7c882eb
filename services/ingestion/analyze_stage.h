// The "analyze" stage (METHOD.md §1–2): face analysis of every ingested frame, the usable
// set with a held-out split for evaluation, the hierarchical k-d tree over the training
// frames, and the input gates a CreateAvatar job needs (enough usable frames, enough pose
// coverage) so a bad video fails here with an actionable message instead of producing a
// broken avatar.
#ifndef AVATAR_SERVICES_INGESTION_ANALYZE_STAGE_H_
#define AVATAR_SERVICES_INGESTION_ANALYZE_STAGE_H_

#include "common/curation/hierarchical_tree.h"
#include "common/face/face_analyzer.h"
#include "services/stage/stage.h"

namespace avatar {

struct AnalyzeStageOptions {
  face::FaceAnalyzerOptions analyzer;
  curation::TreeOptions tree;
  // Aligned crop size when the job does not set train_resolution.
  int default_crop_px = 128;
  // Gates (AvatarOptions may override each). Fewer usable frames than this fails the job
  // with FAILED_PRECONDITION.
  int min_usable_frames = 50;
  // Some usable frame must have |yaw| >= this (degrees), or the sides of the head are never
  // seen. <= 0 disables the gate.
  double min_yaw_coverage_deg = 15;
  // Every round(1/holdout_fraction)-th usable frame (time order) is held out for evaluation;
  // <= 0 holds out none.
  double holdout_fraction = 0.1;
};

// Outputs: "frames" (analysed-frame set, services/stage/analysed_frames.h), "analysis"
// (per-frame JSON incl. drop reasons), "tree" (curation tree over the training frames).
absl::StatusOr<StageResult> RunAnalyzeStage(const AnalyzeStageOptions& options,
                                            const StageContext& context);

}  // namespace avatar

#endif  // AVATAR_SERVICES_INGESTION_ANALYZE_STAGE_H_
