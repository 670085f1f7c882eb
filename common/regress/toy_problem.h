// A made-up but non-trivial regression problem for tests and benchmarks: parameters (pose,
// sparse ARKit weights) -> embeddings through a fixed random tanh map plus noise, and
// -> 68 landmarks through a fixed smooth function (a rotated, orthographically projected,
// weight-deformed 3D point set). Header-only, Eigen only, fixed seeds.
#ifndef AVATAR_COMMON_REGRESS_TOY_PROBLEM_H_
#define AVATAR_COMMON_REGRESS_TOY_PROBLEM_H_

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Dense>

#include "common/regress/regressor.h"

namespace avatar::regress::toy {

struct Sampling {
  double max_abs_pitch_deg = 20, max_abs_roll_deg = 15;
  double min_abs_yaw_deg = 0, max_abs_yaw_deg = 60;
  double weight_active_probability = 0.25;  // sparse expressions
};

class ToyProblem {
 public:
  explicit ToyProblem(int embedding_dim = 128, double noise = 0.02, uint64_t seed = 7)
      : dim_(embedding_dim), noise_(noise), rng_(seed) {
    std::normal_distribution<double> g(0, 1);
    constexpr int kIn = 3 + kNumControls;
    a_.resize(dim_, kIn);
    b_.resize(dim_);
    for (int i = 0; i < dim_; ++i) {
      b_[i] = 0.5 * g(rng_);
      for (int j = 0; j < kIn; ++j) a_(i, j) = (j < 3 ? 1.0 : 0.5) * g(rng_);
    }
    // Template: a face-like cap of points, depth curving back towards the sides.
    std::uniform_real_distribution<double> u(-1, 1);
    for (int k = 0; k < kNumLandmarks; ++k) {
      const double x = u(rng_), y = u(rng_);
      template_.col(k) << x, y, 0.6 * (1 - 0.5 * x * x - 0.3 * y * y);
    }
    for (int c = 0; c < kNumControls; ++c) {
      deform_[c].resize(3, kNumLandmarks);
      for (int k = 0; k < kNumLandmarks; ++k) {
        for (int r = 0; r < 3; ++r) deform_[c](r, k) = 0.08 * g(rng_);
      }
    }
  }

  int embedding_dim() const { return dim_; }

  // n samples; embeddings row i belongs to examples[i].
  void Draw(int n, const Sampling& s, Embeddings* embeddings,
            std::vector<SyntheticExample>* examples) {
    std::uniform_real_distribution<double> u01(0, 1);
    embeddings->resize(n, dim_);
    examples->resize(n);
    for (int i = 0; i < n; ++i) {
      SyntheticExample& ex = (*examples)[i];
      ex.pitch_deg = (2 * u01(rng_) - 1) * s.max_abs_pitch_deg;
      ex.roll_deg = (2 * u01(rng_) - 1) * s.max_abs_roll_deg;
      const double yaw_mag =
          s.min_abs_yaw_deg + u01(rng_) * (s.max_abs_yaw_deg - s.min_abs_yaw_deg);
      ex.yaw_deg = u01(rng_) < 0.5 ? -yaw_mag : yaw_mag;
      ex.weights = Eigen::VectorXf::Zero(kNumControls);
      for (int c = 0; c < kNumControls; ++c) {
        if (u01(rng_) < s.weight_active_probability) ex.weights[c] = u01(rng_);
      }
      ex.landmarks = Landmarks(ex);
      embeddings->row(i) = Embed(ex);
    }
  }

  Eigen::RowVectorXf Embed(const SyntheticExample& ex) {
    Eigen::VectorXd x(3 + kNumControls);
    x << ex.pitch_deg / 45, ex.yaw_deg / 60, ex.roll_deg / 45, ex.weights.cast<double>();
    std::normal_distribution<double> g(0, noise_);
    Eigen::VectorXd e = (a_ * x + b_).array().tanh();
    for (int i = 0; i < dim_; ++i) e[i] += g(rng_);
    return e.cast<float>().transpose();
  }

  NormalizedLandmarks Landmarks(const SyntheticExample& ex) const {
    Eigen::Matrix<double, 3, kNumLandmarks> pts = template_;
    for (int c = 0; c < kNumControls; ++c) pts += ex.weights[c] * deform_[c];
    const double d = M_PI / 180;
    const Eigen::Matrix3d r =
        (Eigen::AngleAxisd(ex.roll_deg * d, Eigen::Vector3d::UnitZ()) *
         Eigen::AngleAxisd(ex.yaw_deg * d, Eigen::Vector3d::UnitY()) *
         Eigen::AngleAxisd(ex.pitch_deg * d, Eigen::Vector3d::UnitX()))
            .toRotationMatrix();
    const Eigen::Matrix<double, 3, kNumLandmarks> rotated = r * pts;
    NormalizedLandmarks m;
    for (int k = 0; k < kNumLandmarks; ++k) {
      m(k, 0) = static_cast<float>(0.5 + 0.3 * rotated(0, k));
      m(k, 1) = static_cast<float>(0.5 + 0.3 * rotated(1, k));
    }
    return m;
  }

 private:
  int dim_;
  double noise_;
  std::mt19937_64 rng_;
  Eigen::MatrixXd a_;
  Eigen::VectorXd b_;
  Eigen::Matrix<double, 3, kNumLandmarks> template_;
  Eigen::MatrixXd deform_[kNumControls];
};

}  // namespace avatar::regress::toy

#endif  // AVATAR_COMMON_REGRESS_TOY_PROBLEM_H_
