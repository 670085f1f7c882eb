// libtorch modules of the regressor (internal: includes <torch/torch.h>; the public header is
// regressor.h). Four MLPs, each Linear + leaky ReLU per hidden layer and a sigmoid output
// (J's and W's widened by RegressorOptions::weight_output_margin):
//   P: e_std (D)                      -> 3  (pitch, yaw, roll, each in [0, 1] of [-r, r] deg)
//   J: e_std ++ P (D + 3)             -> 4  (JawControls(), ARKit weights)
//   W: e_std ++ P ++ J (D + 7)        -> 48 (ExpressionControls(), ARKit weights)
//   L: P ++ J ++ W (55)               -> 136 (68 x (x, y), normalised to [0, 1])
// D: the embedding's columns, plus the 136 landmark columns with
// RegressorOptions::landmark_inputs.
// e_std = (e - mean) / std with the synthetic set's per-dimension statistics, stored with the
// weights so real frames are standardised exactly like the synthetic set they were fit on.
#ifndef AVATAR_COMMON_REGRESS_NETWORKS_H_
#define AVATAR_COMMON_REGRESS_NETWORKS_H_

#include <torch/torch.h>

#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/regress/regressor.h"
#include "common/util/torch_util.h"

namespace avatar::regress {

inline constexpr int kPoseDim = 3;
inline constexpr int kJawDim = 4;
inline constexpr int kExpressionDim = kNumControls - kJawDim;  // 48
inline constexpr int kLandmarkDim = 2 * kNumLandmarks;           // 136

// ARKit indices of W's 48 outputs, ascending (all controls but JawControls()).
const std::array<int, kExpressionDim>& ExpressionControls();

class MlpImpl : public torch::nn::Module {
 public:
  // output_margin m: the output is (1 + 2m) sigmoid(z) - m (plain sigmoid at 0), unclamped.
  MlpImpl(int in, const std::vector<int>& hidden, int out, double leaky_slope,
          double output_margin = 0);
  torch::Tensor forward(const torch::Tensor& x);

 private:
  std::vector<torch::nn::Linear> layers_;
  double leaky_slope_;
  double output_margin_;
};
TORCH_MODULE(Mlp);

struct Networks {
  // input_dim: D, the columns the MLPs read (the embedding's and any landmark columns).
  Networks(const RegressorOptions& options, int input_dim);

  // Inputs and outputs are normalised: pose in [0, 1] per angle, weights in [0, 1].
  // Synthetic statistics for synthetic rows; the real set's own for real rows (the same
  // tensors unless RegressorOptions::standardize_real_separately).
  torch::Tensor Standardize(const torch::Tensor& e, bool real = false) const;
  torch::Tensor Pose(const torch::Tensor& e_std) { return pose->forward(e_std); }
  torch::Tensor Jaw(const torch::Tensor& e_std, const torch::Tensor& p) {
    return jaw->forward(torch::cat({e_std, p}, 1));
  }
  torch::Tensor Expression(const torch::Tensor& e_std, const torch::Tensor& p,
                           const torch::Tensor& j) {
    return expression->forward(torch::cat({e_std, p, j}, 1));
  }
  torch::Tensor Landmarks(const torch::Tensor& p, const torch::Tensor& j, const torch::Tensor& w) {
    return landmark->forward(torch::cat({p, j, w}, 1));
  }
  // Parameters of P, J and W (trained in stages 1 and 3).
  std::vector<torch::Tensor> PoseJawExpressionParameters() const;

  // Writes format, options, statistics and weights.
  void Save(torch::serialize::OutputArchive& archive) const;

  RegressorOptions options;
  int input_dim;  // stored as "embedding_dim" (the same before landmark_inputs existed)
  int LandmarkColumns() const { return options.landmark_inputs ? kLandmarkDim : 0; }
  Mlp pose, jaw, expression, landmark;
  torch::Tensor embedding_mean, embedding_std;            // [D] float, synthetic set
  torch::Tensor real_embedding_mean, real_embedding_std;  // [D] float, real set
};

// Reads what Networks::Save wrote; INVALID_ARGUMENT for anything else. Throws only from torch.
absl::StatusOr<std::unique_ptr<Networks>> LoadNetworks(torch::serialize::InputArchive& archive);


}  // namespace avatar::regress

#endif  // AVATAR_COMMON_REGRESS_NETWORKS_H_
