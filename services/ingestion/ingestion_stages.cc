#include "services/ingestion/ingestion_stages.h"

#include "absl/strings/str_cat.h"
#include "services/ingestion/curate_stage.h"
#include "common/util/status_macros.h"

namespace avatar {

absl::StatusOr<StageResult> RunIngestStage(const IngestionStageOptions& options,
                                           const StageContext& ctx) {
  std::map<std::string, std::string> videos = ctx.InputsWithPrefix("video.");
  if (videos.empty()) return absl::InvalidArgumentError("ingest: the job has no input video");
  media::IngestOptions opts = options.ingest;
  const double fps = ctx.request->kind() == v1::TRACK_MOTION
                         ? ctx.request->motion_options().extract_fps()
                         : ctx.request->avatar_options().extract_fps();
  if (fps > 0) opts.extract_fps = fps;
  if (ctx.request->kind() == v1::TRACK_MOTION && fps == 0) opts.extract_fps = 0;  // every frame
  RETURN_IF_ERROR(opts.Validate());

  // A retried or resumed attempt starts from a clean prefix.
  RETURN_IF_ERROR(ctx.store->DeletePrefix(ctx.output_prefix()).status());

  StageResult result;
  int i = 0;
  const int n = static_cast<int>(videos.size());
  for (const auto& [video_id, key] : videos) {
    const std::string prefix = absl::StrCat(ctx.output_prefix(), video_id);
    auto progress = [&, i](double f, const std::string& msg) {
      ctx.Report((i + f) / n, absl::StrCat(video_id, ": ", msg));
    };
    auto manifest = media::ExtractFramesFromObject(ctx.store, key, ctx.scratch_dir, prefix, opts,
                                                   ctx.cancel, progress);
    if (!manifest.ok()) {
      ctx.store->DeletePrefix(ctx.output_prefix()).IgnoreError();
      return Annotate(manifest.status(), absl::StrCat("video ", video_id));
    }
    const std::string manifest_key = absl::StrCat(prefix, "/manifest.json");
    result.outputs[absl::StrCat("manifest.", video_id)] = manifest_key;
    result.AddArtifact(absl::StrCat("ingest/", video_id, "/manifest.json"), manifest_key,
                       "application/json");
    ++i;
  }
  return result;
}

void RegisterIngestionStages(const IngestionStageOptions& options, StageRegistry* registry) {
  registry->Register("ingest", std::make_unique<FunctionStage>(
                                   [options](const StageContext& ctx) {
                                     return RunIngestStage(options, ctx);
                                   }));
  registry->Register("analyze", std::make_unique<FunctionStage>(
                                    [options](const StageContext& ctx) {
                                      return RunAnalyzeStage(options.analyze, ctx);
                                    }));
  registry->Register("curate", std::make_unique<FunctionStage>(
                                   [options](const StageContext& ctx) {
                                     return RunCurateStage(options.curate, ctx);
                                   }));
}

}  // namespace avatar
