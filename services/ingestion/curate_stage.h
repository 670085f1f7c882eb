// The "curate" stage (METHOD.md §5 step 3): every turntable render queries the k-d tree of
// the analysed frames with its own pose and (neutral) expression, read from its landmarks
// exactly as for real frames; the 200–300 matches become the curated real dataset (aligned
// crops + landmarks + features + which render each serves) with a contact sheet.
#ifndef AVATAR_SERVICES_INGESTION_CURATE_STAGE_H_
#define AVATAR_SERVICES_INGESTION_CURATE_STAGE_H_

#include "common/curation/turntable_match.h"
#include "services/stage/stage.h"

namespace avatar {

struct CurateStageOptions {
  curation::TurntableOptions matching;
  // Crops on the contact sheet (a square grid).
  int contact_sheet_max = 64;
};

// Inputs: analyze.frames, analyze.tree, turntable.dataset. Outputs: "dataset" (curated.json:
// items with crop_key, frame id, query = render index, rank), "contact_sheet".
absl::StatusOr<StageResult> RunCurateStage(const CurateStageOptions& options,
                                           const StageContext& context);

}  // namespace avatar

#endif  // AVATAR_SERVICES_INGESTION_CURATE_STAGE_H_
