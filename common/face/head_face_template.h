// The production face template: the 68 markers of the project's template head
// (common/head), so real frames and synthetic renders share one definition of "frontal".
#ifndef AVATAR_COMMON_FACE_HEAD_FACE_TEMPLATE_H_
#define AVATAR_COMMON_FACE_HEAD_FACE_TEMPLATE_H_

#include "absl/status/statusor.h"
#include "common/face/face_template.h"

namespace avatar::face {

// Loads the template head (MediaPipe canonical mesh asset) and converts its markers.
// NOT_FOUND / FAILED_PRECONDITION from the head loader when the asset is missing.
absl::StatusOr<FaceTemplate> LoadHeadFaceTemplate();

}  // namespace avatar::face

#endif  // AVATAR_COMMON_FACE_HEAD_FACE_TEMPLATE_H_
