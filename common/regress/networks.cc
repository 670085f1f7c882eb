#include "common/regress/networks.h"

#include <mutex>
#include <string>
#include <thread>

#include "absl/strings/str_cat.h"
#include "common/util/status_macros.h"

namespace avatar::regress {
namespace {

constexpr char kFormat[] = "avatar.regress.model.v1";

std::vector<int64_t> ToInt64(const std::vector<int>& v) { return {v.begin(), v.end()}; }

// Stored option fields, by archive key. Widths are int lists, the rest scalars.
struct WidthField {
  const char* key;
  std::vector<int> RegressorOptions::*field;
};
constexpr WidthField kWidthFields[] = {
    {"options/pose_hidden", &RegressorOptions::pose_hidden},
    {"options/jaw_hidden", &RegressorOptions::jaw_hidden},
    {"options/expression_hidden", &RegressorOptions::expression_hidden},
    {"options/landmark_hidden", &RegressorOptions::landmark_hidden}};
struct DoubleField {
  const char* key;
  double RegressorOptions::*field;
};
constexpr DoubleField kDoubleFields[] = {
    {"options/leaky_slope", &RegressorOptions::leaky_slope},
    {"options/pitch_range_deg", &RegressorOptions::pitch_range_deg},
    {"options/yaw_range_deg", &RegressorOptions::yaw_range_deg},
    {"options/roll_range_deg", &RegressorOptions::roll_range_deg},
    {"options/learning_rate", &RegressorOptions::learning_rate},
    {"options/stage3_learning_rate_scale", &RegressorOptions::stage3_learning_rate_scale},
    {"options/landmark_delta", &RegressorOptions::landmark_delta},
    {"options/real_landmark_weight", &RegressorOptions::real_landmark_weight}};
struct IntField {
  const char* key;
  int RegressorOptions::*field;
};
constexpr IntField kIntFields[] = {{"options/stage1_steps", &RegressorOptions::stage1_steps},
                                   {"options/stage2_steps", &RegressorOptions::stage2_steps},
                                   {"options/stage3_steps", &RegressorOptions::stage3_steps},
                                   {"options/batch_size", &RegressorOptions::batch_size},
                                   {"options/num_threads", &RegressorOptions::num_threads}};

absl::Status NotARegressor(absl::string_view why) {
  return absl::InvalidArgumentError(absl::StrCat("not a regressor model: ", why));
}

// Reads `<prefix>_mean` and `<prefix>_std` (dim values each) into *mean and *std as
// contiguous float vectors. false when neither is stored; an error names `what` when only
// one is, or either has the wrong size.
absl::StatusOr<bool> ReadStatistics(torch::serialize::InputArchive& archive,
                                    const std::string& prefix, int dim, absl::string_view what,
                                    torch::Tensor* mean, torch::Tensor* std) {
  torch::Tensor m, d;
  const bool has_mean = archive.try_read(prefix + "_mean", m, true);
  const bool has_std = archive.try_read(prefix + "_std", d, true);
  if (!has_mean && !has_std) return false;
  if (!has_mean || !has_std || m.numel() != dim || d.numel() != dim) {
    return NotARegressor(absl::StrCat("bad ", what));
  }
  *mean = m.to(torch::kFloat).reshape({dim}).contiguous();
  *std = d.to(torch::kFloat).reshape({dim}).contiguous();
  return true;
}

}  // namespace

const std::array<int, kExpressionDim>& ExpressionControls() {
  static const std::array<int, kExpressionDim> kIndices = [] {
    std::array<int, kExpressionDim> out{};
    int n = 0;
    for (int c = 0; c < kNumControls; ++c) {
      bool is_jaw = false;
      for (int j : JawControls()) is_jaw |= (j == c);
      if (!is_jaw) out[n++] = c;
    }
    return out;
  }();
  return kIndices;
}

MlpImpl::MlpImpl(int in, const std::vector<int>& hidden, int out, double leaky_slope,
                 double output_margin)
    : leaky_slope_(leaky_slope), output_margin_(output_margin) {
  int c_in = in;
  for (size_t i = 0; i <= hidden.size(); ++i) {
    const int c_out = i < hidden.size() ? hidden[i] : out;
    layers_.push_back(
        register_module(absl::StrCat("fc", i), torch::nn::Linear(c_in, c_out)));
    c_in = c_out;
  }
}

torch::Tensor MlpImpl::forward(const torch::Tensor& x) {
  torch::Tensor h = x;
  for (size_t i = 0; i + 1 < layers_.size(); ++i) {
    h = torch::leaky_relu(layers_[i]->forward(h), leaky_slope_);
  }
  const torch::Tensor y = torch::sigmoid(layers_.back()->forward(h));
  if (output_margin_ == 0) return y;
  return y * (1 + 2 * output_margin_) - output_margin_;
}

Networks::Networks(const RegressorOptions& o, int dim)
    : options(o),
      input_dim(dim),
      pose(dim, o.pose_hidden, kPoseDim, o.leaky_slope),
      jaw(dim + kPoseDim, o.jaw_hidden, kJawDim, o.leaky_slope, o.weight_output_margin),
      expression(dim + kPoseDim + kJawDim, o.expression_hidden, kExpressionDim, o.leaky_slope,
                 o.weight_output_margin),
      landmark(kPoseDim + kJawDim + kExpressionDim, o.landmark_hidden, kLandmarkDim,
               o.leaky_slope),
      embedding_mean(torch::zeros({dim})),
      embedding_std(torch::ones({dim})),
      real_embedding_mean(embedding_mean),
      real_embedding_std(embedding_std) {}

torch::Tensor Networks::Standardize(const torch::Tensor& e, bool real) const {
  return real ? (e - real_embedding_mean) / real_embedding_std
              : (e - embedding_mean) / embedding_std;
}

std::vector<torch::Tensor> Networks::PoseJawExpressionParameters() const {
  std::vector<torch::Tensor> p = pose->parameters();
  for (const auto& t : jaw->parameters()) p.push_back(t);
  for (const auto& t : expression->parameters()) p.push_back(t);
  return p;
}

void Networks::Save(torch::serialize::OutputArchive& archive) const {
  archive.write("format", c10::IValue(std::string(kFormat)));
  archive.write("embedding_dim", c10::IValue(static_cast<int64_t>(input_dim)));
  for (const WidthField& f : kWidthFields) {
    archive.write(f.key, c10::IValue(ToInt64(options.*f.field)));
  }
  for (const DoubleField& f : kDoubleFields) archive.write(f.key, c10::IValue(options.*f.field));
  for (const IntField& f : kIntFields) {
    archive.write(f.key, c10::IValue(static_cast<int64_t>(options.*f.field)));
  }
  archive.write("options/seed", c10::IValue(static_cast<int64_t>(options.seed)));
  archive.write("embedding_mean", embedding_mean, /*is_buffer=*/true);
  archive.write("embedding_std", embedding_std, /*is_buffer=*/true);
  archive.write("real_embedding_mean", real_embedding_mean, /*is_buffer=*/true);
  archive.write("real_embedding_std", real_embedding_std, /*is_buffer=*/true);
  archive.write("options/standardize_real_separately",
                c10::IValue(options.standardize_real_separately));
  archive.write("options/weight_output_margin", c10::IValue(options.weight_output_margin));
  archive.write("options/landmark_inputs", c10::IValue(options.landmark_inputs));
  const std::pair<const char*, const torch::nn::Module*> modules[] = {
      {"P", pose.get()}, {"J", jaw.get()}, {"W", expression.get()}, {"L", landmark.get()}};
  for (const auto& [key, module] : modules) {
    torch::serialize::OutputArchive sub;
    module->save(sub);
    archive.write(key, sub);
  }
}

absl::StatusOr<std::unique_ptr<Networks>> LoadNetworks(torch::serialize::InputArchive& archive) {
  c10::IValue v;
  if (!archive.try_read("format", v) || !v.isString() || v.toStringRef() != kFormat) {
    return NotARegressor(absl::StrCat("no '", kFormat, "' format tag"));
  }
  if (!archive.try_read("embedding_dim", v) || !v.isInt() || v.toInt() < 1) {
    return NotARegressor("missing or bad embedding_dim");
  }
  const int dim = static_cast<int>(v.toInt());
  RegressorOptions o;
  for (const WidthField& f : kWidthFields) {
    if (!archive.try_read(f.key, v) || !v.isIntList()) return NotARegressor(f.key);
    const std::vector<int64_t> widths = v.toIntVector();
    (o.*f.field).assign(widths.begin(), widths.end());
  }
  for (const DoubleField& f : kDoubleFields) {
    if (!archive.try_read(f.key, v) || !v.isDouble()) return NotARegressor(f.key);
    o.*f.field = v.toDouble();
  }
  for (const IntField& f : kIntFields) {
    if (!archive.try_read(f.key, v) || !v.isInt()) return NotARegressor(f.key);
    o.*f.field = static_cast<int>(v.toInt());
  }
  if (!archive.try_read("options/seed", v) || !v.isInt()) return NotARegressor("options/seed");
  o.seed = static_cast<uint64_t>(v.toInt());
  // Absent in models saved before the option existed (then off).
  if (archive.try_read("options/standardize_real_separately", v)) {
    if (!v.isBool()) return NotARegressor("options/standardize_real_separately");
    o.standardize_real_separately = v.toBool();
  }
  // Absent in models saved before the option existed (then the plain sigmoid).
  if (archive.try_read("options/weight_output_margin", v)) {
    if (!v.isDouble()) return NotARegressor("options/weight_output_margin");
    o.weight_output_margin = v.toDouble();
  }
  // Absent in models saved before the option existed (then the embedding alone).
  if (archive.try_read("options/landmark_inputs", v)) {
    if (!v.isBool()) return NotARegressor("options/landmark_inputs");
    o.landmark_inputs = v.toBool();
  }
  if (absl::Status s = o.Validate(); !s.ok()) {
    return NotARegressor(absl::StrCat("bad stored options: ", s.message()));
  }
  // Train allows an empty embedding with landmark_inputs (the landmarks alone).
  if (o.landmark_inputs && dim < kLandmarkDim) {
    return NotARegressor(absl::StrCat("embedding_dim ", dim, " is less than the ", kLandmarkDim,
                                      " landmark inputs"));
  }
  auto nets = std::make_unique<Networks>(o, dim);
  ASSIGN_OR_RETURN(const bool has_synthetic,
                   ReadStatistics(archive, "embedding", dim, "embedding statistics",
                                  &nets->embedding_mean, &nets->embedding_std));
  if (!has_synthetic) return NotARegressor("missing embedding statistics");
  // The real set's statistics: absent in older models (the synthetic ones then serve both).
  ASSIGN_OR_RETURN(const bool has_real,
                   ReadStatistics(archive, "real_embedding", dim, "real-set embedding statistics",
                                  &nets->real_embedding_mean, &nets->real_embedding_std));
  if (!has_real) {
    nets->real_embedding_mean = nets->embedding_mean;
    nets->real_embedding_std = nets->embedding_std;
  }
  const std::pair<const char*, torch::nn::Module*> modules[] = {{"P", nets->pose.get()},
                                                                {"J", nets->jaw.get()},
                                                                {"W", nets->expression.get()},
                                                                {"L", nets->landmark.get()}};
  for (const auto& [key, module] : modules) {
    torch::serialize::InputArchive sub;
    if (!archive.try_read(key, sub)) return NotARegressor(absl::StrCat("no network ", key));
    // Module::load copies tensors without checking shapes: check them here.
    std::vector<std::vector<int64_t>> shapes;
    for (const auto& p : module->parameters()) shapes.push_back(p.sizes().vec());
    module->load(sub);
    const std::vector<torch::Tensor> loaded = module->parameters();
    for (size_t i = 0; i < loaded.size(); ++i) {
      if (loaded[i].sizes().vec() != shapes[i]) {
        return NotARegressor(absl::StrCat("network ", key, " has weights of the wrong shape"));
      }
    }
  }
  nets->pose->eval();
  nets->jaw->eval();
  nets->expression->eval();
  nets->landmark->eval();
  return nets;
}

}  // namespace avatar::regress
