#include "services/motion/motion_head.h"

#include "absl/strings/str_cat.h"
#include "common/gltf/gltf_export.h"
#include "common/gltf/gltf_load.h"
#include "common/head/template_head.h"
#include "common/util/status_macros.h"

namespace avatar {

absl::StatusOr<MotionHead> LoadMotionHead(const StageContext& ctx) {
  MotionHead h;
  ASSIGN_OR_RETURN(h.mesh, head::LoadTemplateHead());
  auto key = ctx.Input("avatar");
  if (key.ok()) {
    ASSIGN_OR_RETURN(h.glb, ctx.store->Get(*key));
    auto parsed = gltf::ParseAvatarGlb(h.glb);
    if (!parsed.ok()) {
      return absl::FailedPreconditionError(
          absl::StrCat("the avatar cannot be animated: ", parsed.status().message()));
    }
    if (parsed->num_vertices != h.mesh.num_vertices()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the avatar is not one of ours: ", parsed->num_vertices, " vertices, the template has ",
          h.mesh.num_vertices()));
    }
    h.mesh.positions = parsed->neutral;
    h.is_avatar = true;
  }
  ASSIGN_OR_RETURN(h.rig, rig::BuildArkitRig(h.mesh));
  if (!h.is_avatar) {
    ASSIGN_OR_RETURN(h.glb, gltf::ExportAvatarGlb(h.mesh, h.rig, nullptr, {}));
  }
  return h;
}

}  // namespace avatar
