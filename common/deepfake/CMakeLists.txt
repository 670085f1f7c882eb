# Deepfake network of METHOD.md §3: libtorch models, trainer, inference, latent analysis.
# Only networks.cc, ops.cc, trainer.cc, model.cc, quantized.cc, winograd.cc (and their tests)
# include <torch/torch.h>;
# the public headers (options.h, trainer.h, model.h, latent_analysis.h) are torch-free.
avatar_library(avatar_deepfake
  SRCS options.cc networks.cc ops.cc storage_io.cc trainer.cc model.cc quantized.cc
       winograd.cc latent_analysis.cc
  DEPS avatar_util avatar_torch avatar_torch_util ${OpenCV_LIBS} Eigen3::Eigen absl::status absl::statusor
       absl::strings absl::str_format absl::time nlohmann_json::nlohmann_json)

# The Winograd transforms are loops over channels for the vectoriser (with an AVX2 clone).
set_source_files_properties(winograd.cc PROPERTIES COMPILE_OPTIONS "-O3")

avatar_test(deepfake_ops_test SRCS ops_test.cc DEPS avatar_deepfake TIMEOUT 120)
avatar_test(deepfake_trainer_test SRCS trainer_test.cc DEPS avatar_deepfake TIMEOUT 180)
avatar_test(deepfake_latent_analysis_test SRCS latent_analysis_test.cc DEPS avatar_deepfake
            TIMEOUT 60)
avatar_test(deepfake_quantized_test SRCS quantized_test.cc DEPS avatar_deepfake TIMEOUT 300)
avatar_test(deepfake_winograd_test SRCS winograd_test.cc DEPS avatar_deepfake TIMEOUT 60)
avatar_test(deepfake_quality_test SRCS quality_test.cc DEPS avatar_deepfake TIMEOUT 300)

# Speed: training it/s, matmul peak / MFU, inference latency (see bench_compare.sh for the
# side-by-side run against bench_train.py).
avatar_benchmark(deepfake_bench SRCS deepfake_bench.cc DEPS avatar_deepfake)
avatar_benchmark(winograd_bench SRCS winograd_bench.cc DEPS avatar_deepfake)
