// Test-only (header-only): a tiny deepfake trained for one step on flat-colour images, for
// tests that need a real DeepfakeModel to run its passes but not a meaningful output
// (64² images, 16-wide latent).
#ifndef AVATAR_COMMON_DEEPFAKE_TINY_MODEL_TESTING_H_
#define AVATAR_COMMON_DEEPFAKE_TINY_MODEL_TESTING_H_

#include <memory>
#include <utility>

#include <opencv2/core.hpp>

#include "absl/status/statusor.h"
#include "common/deepfake/model.h"
#include "common/deepfake/trainer.h"

namespace avatar::deepfake::testing {

inline absl::StatusOr<std::unique_ptr<DeepfakeModel>> TrainTinyModel(int num_threads = 0) {
  TrainOptions t;
  t.model.resolution = 64;
  t.model.latent_dim = 16;
  t.model.encoder_width = 8;
  t.model.decoder_width = 8;
  t.model.max_channels = 16;
  t.model.image_disc_width = 4;
  t.model.latent_disc_hidden = 16;
  t.batch_size = 2;
  t.max_steps = 1;
  t.checkpoint_every = 0;
  t.preview_every = 0;
  TrainingData data;
  for (int i = 0; i < 2; ++i) {
    data.a.push_back(cv::Mat(64, 64, CV_8UC3, cv::Scalar(40 * i, 120, 200)));
    data.b.push_back(cv::Mat(64, 64, CV_8UC3, cv::Scalar(200, 40 * i, 120)));
  }
  auto trainer = Trainer::Create(t, data);
  if (!trainer.ok()) return trainer.status();
  auto run = (*trainer)->Run(nullptr);
  if (!run.ok()) return run.status();
  auto bytes = (*trainer)->ExportModel();
  if (!bytes.ok()) return bytes.status();
  return DeepfakeModel::FromBytes(*bytes, num_threads);
}

}  // namespace avatar::deepfake::testing

#endif  // AVATAR_COMMON_DEEPFAKE_TINY_MODEL_TESTING_H_
