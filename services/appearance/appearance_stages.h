// Stages of the appearance worker (METHOD.md §5): "geometry" (personalise the template to
// the subject's landmarks), "turntable" (renders of the personalised head over a pitch × yaw
// grid), "texture" (deepfake face texture + real head texture, merged and filled; the
// baseline texture without the deepfake) and "export" (the textured rigged GLB, previews and
// the held-out evaluation).
#ifndef AVATAR_SERVICES_APPEARANCE_APPEARANCE_STAGES_H_
#define AVATAR_SERVICES_APPEARANCE_APPEARANCE_STAGES_H_

#include "common/fit/shape_fit.h"
#include "common/render/turntable.h"
#include "services/appearance/evaluation.h"
#include "services/appearance/texture_capture.h"
#include "services/stage/stage.h"

namespace avatar {

struct GeometryStageOptions {
  fit::ShapeFitOptions shape;
  int max_frames = 60;  // near-neutral frames used, spread over yaw
  // Frames are ranked by expression (f_expression norm); this fraction with the least
  // expression is eligible.
  double neutral_fraction = 0.6;
};

struct AppearanceStageOptions {
  GeometryStageOptions geometry;
  // Defaults of the turntable; AvatarOptions.turntable_count overrides count.
  render::TurntableOptions turntable;
  // AvatarOptions.texture_size / texture_views override texture_size / face_views.
  TextureCaptureOptions texture;
  EvaluationOptions evaluation;
  int preview_px = 256;     // turntable strip cell size
  int preview_views = 9;    // yaw -80..80
};

void RegisterAppearanceStages(const AppearanceStageOptions& options, StageRegistry* registry);

absl::StatusOr<StageResult> RunGeometryStage(const AppearanceStageOptions& options,
                                             const StageContext& context);
absl::StatusOr<StageResult> RunTurntableStage(const AppearanceStageOptions& options,
                                              const StageContext& context);
absl::StatusOr<StageResult> RunTextureStage(const AppearanceStageOptions& options,
                                            const StageContext& context);
absl::StatusOr<StageResult> RunExportStage(const AppearanceStageOptions& options,
                                           const StageContext& context);

// options.texture with the job's AvatarOptions overrides (texture_size, texture_views), as
// the texture stage applies them; INVALID_ARGUMENT when the result is not valid.
absl::StatusOr<TextureCaptureOptions> JobTextureOptions(const AppearanceStageOptions& options,
                                                        const StageContext& context);

// The job's held-out frames (analyze.frames' split), at most max_frames, images loaded.
absl::StatusOr<std::vector<RealView>> LoadHeldOutViews(const StageContext& context, int max_frames);

}  // namespace avatar

#endif  // AVATAR_SERVICES_APPEARANCE_APPEARANCE_STAGES_H_
