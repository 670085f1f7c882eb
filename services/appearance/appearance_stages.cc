#include "services/appearance/appearance_stages.h"

#include "absl/strings/str_cat.h"
#include "common/render/turntable_dataset.h"
#include "common/util/status_macros.h"
#include "common/util/torch_cpu_cache.h"
#include "services/appearance/avatar_head.h"

namespace avatar {

absl::StatusOr<StageResult> RunTurntableStage(const AppearanceStageOptions& options,
                                              const StageContext& ctx) {
  render::TurntableOptions tt = options.turntable;
  if (ctx.request->avatar_options().turntable_count() > 0) {
    tt.count = ctx.request->avatar_options().turntable_count();
  }
  RETURN_IF_ERROR(tt.Validate());
  // The personalised head from the geometry stage (the template when there is none).
  ASSIGN_OR_RETURN(head::HeadMesh head, LoadJobHead(ctx));
  ASSIGN_OR_RETURN(render::TurntableScene scene, render::HeadTurntableScene(head, &head.positions));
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
  auto add = [&](const char* name, absl::StatusOr<StageResult> (*fn)(const AppearanceStageOptions&,
                                                                      const StageContext&)) {
    // The texture stage's deepfake inference leaves blocks in the torch CPU cache; they go
    // back to the system when a stage ends.
    registry->Register(name, std::make_unique<FunctionStage>(ReleasingTorchCpuCache(
                                 [options, fn](const StageContext& c) { return fn(options, c); })));
  };
  add("geometry", &RunGeometryStage);
  add("turntable", &RunTurntableStage);
  add("texture", &RunTextureStage);
  add("export", &RunExportStage);
}

}  // namespace avatar
