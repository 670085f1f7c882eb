#include "services/motion/motion_stages.h"

namespace avatar {

void RegisterMotionStages(const MotionStageOptions&, StageRegistry*) {}

}  // namespace avatar
