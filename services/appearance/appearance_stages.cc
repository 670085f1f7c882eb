#include "services/appearance/appearance_stages.h"

#include "absl/strings/str_cat.h"
#include "common/head/template_head.h"
#include "common/render/turntable_dataset.h"
#include "common/util/status_macros.h"

namespace avatar {

absl::StatusOr<StageResult> RunTurntableStage(const AppearanceStageOptions& options,
                                              const StageContext& ctx) {
  render::TurntableOptions tt = options.turntable;
  if (ctx.request->avatar_options().turntable_count() > 0) {
    tt.count = ctx.request->avatar_options().turntable_count();
  }
  RETURN_IF_ERROR(tt.Validate());
  // The template head; the personalised geometry stage (appearance capture) will hand its
  // fitted positions in here.
  ASSIGN_OR_RETURN(head::HeadMesh head, head::LoadTemplateHead());
  ASSIGN_OR_RETURN(render::TurntableScene scene, render::HeadTurntableScene(head));
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());
  const std::string prefix = absl::StrCat(ctx.output_prefix(), "dataset");
  auto progress = [&](double f, const std::string& msg) { ctx.Report(f, msg); };
  auto manifest = render::WriteTurntableDataset(scene, tt, ctx.store, prefix, ctx.cancel, progress);
  if (!manifest.ok()) {
    ctx.store->DeletePrefix(ctx.output_prefix()).IgnoreError();
    return Annotate(manifest.status(), "turntable");
  }
  StageResult result;
  result.outputs["dataset"] = prefix;
  result.outputs["manifest"] = manifest->key;
  result.AddArtifact("turntable/manifest.json", manifest->key, "application/json");
  return result;
}

void RegisterAppearanceStages(const AppearanceStageOptions& options, StageRegistry* registry) {
  registry->Register("turntable", std::make_unique<FunctionStage>([options](const StageContext& c) {
                       return RunTurntableStage(options, c);
                     }));
}

}  // namespace avatar
