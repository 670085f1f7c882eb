# Learned regressor of METHOD.md §9: MLPs P, J, W, L on deepfake embeddings, three-stage
# training, batched inference. Only networks.cc, train.cc and regressor.cc include
# <torch/torch.h>; the public header regressor.h is torch-free.
avatar_library(avatar_regress
  SRCS options.cc networks.cc train.cc regressor.cc
  DEPS avatar_util avatar_torch avatar_torch_util Eigen3::Eigen absl::status absl::statusor absl::strings
       absl::str_format)

avatar_test(regress_regressor_test SRCS regressor_test.cc DEPS avatar_regress TIMEOUT 240)

# Speed: Predict latency at batch 1 / 64 and training step time (README.md "Numbers").
avatar_benchmark(regress_bench SRCS regress_bench.cc DEPS avatar_regress)
