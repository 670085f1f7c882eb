// Stages of the motion worker. Its algorithms land with their issues; until then the
// worker answers ListStages without them and the coordinator fails a job that needs one
// with FAILED_PRECONDITION "stage '<name>' not available in this build".
#ifndef AVATAR_SERVICES_MOTION_MOTION_STAGES_H_
#define AVATAR_SERVICES_MOTION_MOTION_STAGES_H_

#include "services/stage/stage.h"

namespace avatar {

struct MotionStageOptions {};

void RegisterMotionStages(const MotionStageOptions& options, StageRegistry* registry);

}  // namespace avatar

#endif  // AVATAR_SERVICES_MOTION_MOTION_STAGES_H_
