// Stages of the appearance worker: "turntable" (synthetic renders of the head over a pitch ×
// yaw grid, the dataset curation and training consume). Texture and export land with the
// appearance-capture issue; until then the coordinator stops the job there with
// FAILED_PRECONDITION "stage '<name>' not available in this build".
#ifndef AVATAR_SERVICES_APPEARANCE_APPEARANCE_STAGES_H_
#define AVATAR_SERVICES_APPEARANCE_APPEARANCE_STAGES_H_

#include "common/render/turntable.h"
#include "services/stage/stage.h"

namespace avatar {

struct AppearanceStageOptions {
  // Defaults of the turntable; AvatarOptions.turntable_count overrides count.
  render::TurntableOptions turntable;
};

void RegisterAppearanceStages(const AppearanceStageOptions& options, StageRegistry* registry);

absl::StatusOr<StageResult> RunTurntableStage(const AppearanceStageOptions& options,
                                              const StageContext& context);

}  // namespace avatar

#endif  // AVATAR_SERVICES_APPEARANCE_APPEARANCE_STAGES_H_
