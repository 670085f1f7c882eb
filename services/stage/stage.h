// A job stage as a worker runs it: a function from object-store inputs to object-store
// outputs, with progress and cooperative cancellation. No RPC code: worker_service.h adapts
// a StageRegistry to the gRPC worker services.
#ifndef AVATAR_SERVICES_STAGE_STAGE_H_
#define AVATAR_SERVICES_STAGE_STAGE_H_

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "avatar/v1/worker.pb.h"
#include "common/objstore/object_store.h"
#include "common/util/cancel.h"

namespace avatar {

struct StageContext {
  const v1::StageRequest* request = nullptr;
  ObjectStore* store = nullptr;
  // Private scratch directory for this run (removed afterwards).
  std::string scratch_dir;
  const CancelToken* cancel = nullptr;
  // fraction in [0, 1]; eta_s < 0 when unknown. Thread-safe.
  std::function<void(double fraction, const std::string& message, double eta_s)> progress;

  // Convenience accessors.
  const std::string& output_prefix() const { return request->output_prefix(); }
  void Report(double fraction, const std::string& message, double eta_s = -1) const {
    if (progress) progress(fraction, message, eta_s);
  }
  // Input value or NOT_FOUND naming the missing input.
  absl::StatusOr<std::string> Input(const std::string& name) const;
  // All inputs whose name starts with prefix, e.g. "video." -> {video id: key}.
  std::map<std::string, std::string> InputsWithPrefix(const std::string& prefix) const;
};

struct StageResult {
  std::map<std::string, std::string> outputs;
  std::vector<v1::ArtifactRef> artifacts;

  void AddArtifact(const std::string& name, const std::string& key, const std::string& media_type);
};

class Stage {
 public:
  virtual ~Stage() = default;
  virtual absl::StatusOr<StageResult> Run(const StageContext& context) = 0;
};

// Stage name -> implementation, for one worker type.
class StageRegistry {
 public:
  void Register(const std::string& name, std::unique_ptr<Stage> stage);
  // Null when the stage is not in this build.
  Stage* Find(const std::string& name) const;
  std::vector<std::string> Names() const;

 private:
  std::map<std::string, std::unique_ptr<Stage>> stages_;
};

// Adapts a plain function to Stage.
class FunctionStage : public Stage {
 public:
  using Fn = std::function<absl::StatusOr<StageResult>(const StageContext&)>;
  explicit FunctionStage(Fn fn) : fn_(std::move(fn)) {}
  absl::StatusOr<StageResult> Run(const StageContext& context) override { return fn_(context); }

 private:
  Fn fn_;
};

}  // namespace avatar

#endif  // AVATAR_SERVICES_STAGE_STAGE_H_
