#include "common/face/head_face_template.h"

#include "common/head/landmarks68.h"
#include "common/head/template_head.h"
#include "common/util/status_macros.h"

namespace avatar::face {

absl::StatusOr<FaceTemplate> LoadHeadFaceTemplate() {
  ASSIGN_OR_RETURN(head::HeadMesh mesh, head::LoadTemplateHead());
  ASSIGN_OR_RETURN(auto markers, head::TemplateMarkers68(mesh));
  return FaceTemplateFromHeadMarkers(markers, "template head (MediaPipe canonical mesh)");
}

}  // namespace avatar::face
