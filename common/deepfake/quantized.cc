#include "common/deepfake/quantized.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/deepfake/winograd.h"
#include "nlohmann/json.hpp"

namespace avatar::deepfake {

struct QuantizedNetworks::Net {
  std::vector<QuantPoint> points;                 // in the order the forward reaches them
  std::vector<const torch::nn::Conv2dImpl*> convs;  // in the order the forward calls them
  std::vector<c10::IValue> packed;  // oneDNN-packed int8 weights of convs (none: Winograd)
  // Per conv, its float Winograd form where it runs so (Int8Options::winograd_min_channels),
  // else null.
  std::vector<std::unique_ptr<WinogradConv3x3>> winograd;
};

namespace {

// quantized:: operators have no at:: functions; they are called through the dispatcher.
c10::IValue CallOp(const char* name, const char* overload, std::vector<c10::IValue> args) {
  const c10::OperatorHandle op = c10::Dispatcher::singleton().findSchemaOrThrow(name, overload);
  torch::jit::Stack stack(std::move(args));
  op.callBoxed(&stack);
  return std::move(stack.front());
}

// Images, k / 255: the encoder's input (exact at 256 levels of 1/255) and the decoders'
// output (which the chain rounds to 8 bits anyway).
QuantPoint ImagePoint() {
  QuantPoint p;
  p.lo = 0.0f;
  p.hi = 1.0f;
  p.seen = true;
  p.fixed = true;
  p.Finalize(256);
  return p;
}

// The float forward, recording every quantisation point's range and the convolutions'
// order. Calibration runs it once per batch and network; each run revisits the same points.
class ObserveOps {
 public:
  ObserveOps(QuantizedNetworks::Net& net, double percentile)
      : net_(net), percentile_(percentile) {}

  torch::Tensor ImageInput(const torch::Tensor& x) {
    Next() = ImagePoint();
    return x;
  }
  torch::Tensor Input(const torch::Tensor& x) {
    Next().Observe(x, percentile_);
    return x;
  }
  torch::Tensor Conv(torch::nn::Conv2d conv, const torch::Tensor& x) {
    Record(conv);
    torch::Tensor y = conv->forward(x);
    Next().Observe(y, percentile_);
    return y;
  }
  torch::Tensor Add(const torch::Tensor& a, const torch::Tensor& b) {
    torch::Tensor y = a + b;
    Next().Observe(y, percentile_);
    return y;
  }
  torch::Tensor Lrelu(const torch::Tensor& x, double slope) {
    torch::Tensor y = torch::leaky_relu(x, slope);
    Next().Observe(y, percentile_);
    return y;
  }
  torch::Tensor ConvLrelu(torch::nn::Conv2d conv, const torch::Tensor& x, double slope) {
    return Lrelu(Conv(conv, x), slope);
  }
  torch::Tensor Shuffle(const torch::Tensor& x) { return torch::pixel_shuffle(x, 2); }
  torch::Tensor Float(const torch::Tensor& x) { return x; }
  // The decoder's 1x1 output convolution; its int8 version writes the 8-bit image directly.
  torch::Tensor Output(torch::nn::Conv2d conv, const torch::Tensor& x) {
    Record(conv);
    Next() = ImagePoint();
    return conv->forward(x) + kDecoderOffset;
  }

 private:
  QuantPoint& Next() {
    if (point_ == net_.points.size()) net_.points.emplace_back();
    return net_.points[point_++];
  }
  void Record(const torch::nn::Conv2d& conv) {  // the order, on the first pass
    if (conv_ == net_.convs.size()) net_.convs.push_back(conv.get());
    ++conv_;
  }
  QuantizedNetworks::Net& net_;
  const double percentile_;
  size_t point_ = 0;
  size_t conv_ = 0;
};

// The int8 forward: uint8 activations in NHWC, requantised at the calibrated point after
// every op that changes the range (the pixel shuffle keeps its input's parameters). The
// convolutions with a Winograd form run in float, and so do the ops between two of them; a
// float tensor carries the index of the point that describes it and is quantised there
// when an int8 op takes it (with no Winograd layer, at once: the same as quantising each
// point eagerly).
class Int8Ops {
 public:
  explicit Int8Ops(const QuantizedNetworks::Net& net) : net_(net) {}

  torch::Tensor ImageInput(const torch::Tensor& x) { return Input(x); }
  torch::Tensor Input(const torch::Tensor& x) {
    return Tagged(x.contiguous(torch::MemoryFormat::ChannelsLast), point_++);
  }
  torch::Tensor Conv(const torch::nn::Conv2d& /*float layer*/, const torch::Tensor& x) {
    const size_t k = conv_++, point = point_++;
    if (net_.winograd[k] != nullptr) {
      return Tagged(net_.winograd[k]->Forward(AsFloat(x)), point);
    }
    const QuantPoint& p = net_.points[point];
    return CallOp("quantized::conv2d", "new",
                  {Quantised(x), net_.packed[k], p.scale, p.zero_point})
        .toTensor();
  }
  // A convolution and the LeakyReLU after it: one pass for a Winograd layer.
  torch::Tensor ConvLrelu(const torch::nn::Conv2d& conv, const torch::Tensor& x, double slope) {
    if (net_.winograd[conv_] == nullptr) return Lrelu(Conv(conv, x), slope);
    const WinogradConv3x3& w = *net_.winograd[conv_++];
    point_++;  // the convolution's output, which no tensor holds here
    return Tagged(w.Forward(AsFloat(x), slope), point_++);
  }
  torch::Tensor Add(const torch::Tensor& a, const torch::Tensor& b) {
    const size_t point = point_++;
    if (!a.is_quantized() && !b.is_quantized()) return Tagged(a + b, point);
    const QuantPoint& p = net_.points[point];
    return CallOp("quantized::add", "", {Quantised(a), Quantised(b), p.scale, p.zero_point})
        .toTensor();
  }
  // LeakyReLU requantised to its own output's range: keeping the input's parameters would
  // spend about half the levels on the negative side it shrinks by the slope.
  torch::Tensor Lrelu(const torch::Tensor& x, double slope) {
    const size_t point = point_++;
    if (!x.is_quantized()) return Tagged(torch::leaky_relu(x, slope), point);
    const QuantPoint& p = net_.points[point];
    return CallOp("quantized::leaky_relu", "",
                  {x, c10::Scalar(slope), false, p.scale, p.zero_point})
        .toTensor();
  }
  // pixel_shuffle(x, 2) for an NHWC tensor in one copy (pixel_shuffle itself goes through
  // NCHW and a second copy back to NHWC: 4x slower on the decoder's 128² stage). Channel
  // c * 4 + dy * 2 + dx of pixel (h, w) goes to channel c of pixel (2h + dy, 2w + dx).
  // x is NHWC, as the quantised ops and the Winograd layers return it (otherwise the first
  // view throws).
  torch::Tensor Shuffle(const torch::Tensor& x) {
    const int64_t n = x.size(0), c = x.size(1) / 4, h = x.size(2), w = x.size(3);
    torch::Tensor y = x.permute({0, 2, 3, 1})   // [n, h, w, 4c], a view of the NHWC data
                          .view({n, h, w, c, 2, 2})
                          .permute({0, 1, 4, 2, 5, 3})  // [n, h, dy, w, dx, c]
                          .contiguous()
                          .view({n, 2 * h, 2 * w, c})
                          .permute({0, 3, 1, 2});  // logical NCHW over NHWC memory
    return x.is_quantized() ? y : Tagged(y, PointOf(x));
  }
  torch::Tensor Float(const torch::Tensor& x) { return AsFloat(x).contiguous(); }
  // The output convolution's bias carries kDecoderOffset and its output is quantised at the
  // image point (1/255, 0), so the int8 result is the 8-bit image, clamped to [0, 1].
  torch::Tensor Output(const torch::nn::Conv2d& conv, const torch::Tensor& x) {
    return Float(Conv(conv, x));
  }

 private:
  static torch::Tensor AsFloat(const torch::Tensor& x) {
    return x.is_quantized() ? x.dequantize() : x;
  }
  // Tags are kept by address without holding the tensors (which would keep every float
  // activation of the forward alive); the newest tag of an address is the live tensor's.
  torch::Tensor Tagged(torch::Tensor x, size_t point) {
    tags_.emplace_back(x.unsafeGetTensorImpl(), point);
    return x;
  }
  size_t PointOf(const torch::Tensor& x) const {
    for (auto it = tags_.rbegin(); it != tags_.rend(); ++it) {
      if (it->first == x.unsafeGetTensorImpl()) return it->second;
    }
    TORCH_CHECK(false, "int8 forward: a float tensor that no op produced");
  }
  // x at its point, once per tensor (a residual block's input feeds its first convolution
  // and its sum). Quantised as the NHWC array it is in memory: on a channels-last view
  // libtorch 1.13 falls back to a scalar loop.
  torch::Tensor Quantised(const torch::Tensor& x) {
    if (x.is_quantized()) return x;
    for (const auto& [f, q] : quantised_) {
      if (f.is_same(x)) return q;
    }
    const QuantPoint& p = net_.points[PointOf(x)];
    const torch::Tensor nhwc =
        x.contiguous(torch::MemoryFormat::ChannelsLast).permute({0, 2, 3, 1}).contiguous();
    torch::Tensor q =
        torch::quantize_per_tensor(nhwc, p.scale, p.zero_point, torch::kQUInt8)
            .permute({0, 3, 1, 2});
    quantised_.emplace_back(x, q);
    return q;
  }

  const QuantizedNetworks::Net& net_;
  size_t point_ = 0;
  size_t conv_ = 0;
  std::vector<std::pair<const c10::TensorImpl*, size_t>> tags_;  // float tensors' points
  // Float tensors (held, so that no other takes their address) and their int8 copies.
  std::vector<std::pair<torch::Tensor, torch::Tensor>> quantised_;
};

// The float forward for inference, with the first encoder convolution on NHWC input:
// oneDNN runs that 3-channel 5x5 convolution ~5x faster so (26 -> 5 ms per 32 crops at 128²).
class FloatOps {
 public:
  torch::Tensor ImageInput(const torch::Tensor& x) {
    return x.contiguous(torch::MemoryFormat::ChannelsLast);
  }
  torch::Tensor Conv(torch::nn::Conv2d conv, const torch::Tensor& x) {
    return conv->forward(x).contiguous();
  }
  torch::Tensor Lrelu(const torch::Tensor& x, double slope) {
    return torch::leaky_relu(x, slope);
  }
  torch::Tensor ConvLrelu(torch::nn::Conv2d conv, const torch::Tensor& x, double slope) {
    return Lrelu(Conv(conv, x), slope);
  }
  torch::Tensor Float(const torch::Tensor& x) { return x; }
};

// EncoderImpl::forward and DecoderImpl::forward, layer for layer, over an Ops policy.
// deepfake_quantized_test checks the int8 outputs against the modules' own forward.
template <typename Ops>
torch::Tensor EncoderForward(const EncoderImpl& e, Ops& ops, torch::Tensor x) {
  x = ops.ImageInput(x);
  for (const torch::nn::Conv2d& conv : e.convs()) {
    x = ops.ConvLrelu(conv, x, kEncoderSlope);
  }
  return e.fc()->forward(ops.Float(x).flatten(1));
}

template <typename Ops>
torch::Tensor DecoderForward(const DecoderImpl& d, Ops& ops, const torch::Tensor& z) {
  torch::Tensor x = ops.Input(d.fc()->forward(z).view({-1, d.c0(), d.side0(), d.side0()}));
  for (size_t j = 0; j < d.ups().size(); ++j) {
    x = ops.Shuffle(ops.ConvLrelu(d.ups()[j], x, kUpscaleSlope));
    if (!d.res().empty()) {
      const ResBlockImpl& r = *d.res()[j];
      torch::Tensor y = ops.Conv(r.c2(), ops.ConvLrelu(r.c1(), x, kResBlockSlope));
      x = ops.Lrelu(ops.Add(x, y), kResBlockSlope);
    }
  }
  return ops.Output(d.out(), x);
}

std::vector<int64_t> Vec(const torch::ExpandingArray<2>& a) { return {(*a)[0], (*a)[1]}; }

// Per-output-channel symmetric int8 weights in [-qmax, qmax], packed for oneDNN.
c10::IValue PackConv(const torch::nn::Conv2dImpl& conv, int qmax, double bias_offset) {
  const torch::Tensor w = conv.weight.detach().contiguous();
  const torch::Tensor scales =
      w.abs().amax({1, 2, 3}).clamp_min(1e-12).div(qmax).to(torch::kDouble);
  const torch::Tensor zero_points = torch::zeros({w.size(0)}, torch::kLong);
  const torch::Tensor qw = torch::quantize_per_channel(w, scales, zero_points, 0, torch::kQInt8);
  const auto& o = conv.options;
  const auto* padding = c10::get_if<torch::ExpandingArray<2>>(&o.padding());
  TORCH_CHECK(padding != nullptr, "int8 convolutions need explicit padding");
  c10::IValue bias;
  if (conv.bias.defined()) bias = conv.bias.detach() + bias_offset;
  return CallOp("quantized::conv2d_prepack", "",
                {qw, bias, Vec(o.stride()), Vec(*padding), Vec(o.dilation()), o.groups()});
}

// The decoded image as the next encoder pass sees it: 8-bit, clamped.
torch::Tensor As8Bit(const torch::Tensor& x) {
  return x.clamp(0, 1).mul(255).round_().div_(255);
}

}  // namespace

void QuantPoint::Observe(const torch::Tensor& x, double percentile) {
  float a, b;
  if (percentile >= 100) {
    const auto [mn, mx] = torch::aminmax(x);
    a = mn.item<float>();
    b = mx.item<float>();
  } else {
    // Quantiles of an evenly strided sample of at most 2^20 values.
    torch::Tensor flat = x.flatten();
    const int64_t step = std::max<int64_t>(1, flat.numel() >> 20);
    flat = flat.slice(0, 0, flat.numel(), step).to(torch::kFloat);
    const torch::Tensor q = torch::quantile(
        flat, torch::tensor({1 - percentile / 100, percentile / 100}, torch::kFloat));
    a = q[0].item<float>();
    b = q[1].item<float>();
  }
  lo = seen ? std::min(lo, a) : a;
  hi = seen ? std::max(hi, b) : b;
  seen = true;
}

void QuantPoint::Finalize(int levels) {
  const double a = std::min(0.0f, lo), b = std::max(0.0f, hi);
  scale = b > a ? (b - a) / (levels - 1) : 1.0;
  zero_point = std::clamp<int64_t>(std::llround(-a / scale), 0, levels - 1);
}

QuantizedNetworks::QuantizedNetworks(const Networks& nets, Int8Options options)
    : nets_(nets),
      options_(options),
      encoder_(std::make_unique<Net>()),
      decoder_a_(std::make_unique<Net>()),
      decoder_b_(std::make_unique<Net>()) {}

QuantizedNetworks::~QuantizedNetworks() = default;

namespace {

absl::Status UseOneDnn() {
  const std::vector<at::QEngine>& engines = at::globalContext().supportedQEngines();
  if (std::find(engines.begin(), engines.end(), at::QEngine::ONEDNN) == engines.end()) {
    return absl::FailedPreconditionError(
        "this libtorch has no oneDNN quantised engine; int8 inference is unavailable");
  }
  at::globalContext().setQEngine(at::QEngine::ONEDNN);
  return absl::OkStatus();
}

constexpr const char* kCalibrationFormat = "avatar-deepfake-int8-calibration";
constexpr int kCalibrationVersion = 1;

}  // namespace

std::vector<std::pair<const char*, QuantizedNetworks::Net*>> QuantizedNetworks::Quantised()
    const {
  std::vector<std::pair<const char*, Net*>> out;
  if (options_.quantize_encoder) out.emplace_back("encoder", encoder_.get());
  out.emplace_back("decoder_a", decoder_a_.get());
  out.emplace_back("decoder_b", decoder_b_.get());
  return out;
}

void QuantizedNetworks::ObserveBatch(const torch::Tensor& x) {
  ObserveOps enc(*encoder_, options_.range_percentile);
  const torch::Tensor z = EncoderForward(*nets_.encoder, enc, x);
  for (const bool to_a : {true, false}) {
    ObserveOps dec(to_a ? *decoder_a_ : *decoder_b_, options_.range_percentile);
    const torch::Tensor y = DecoderForward(*(to_a ? nets_.decoder_a : nets_.decoder_b), dec, z);
    if (options_.quantize_encoder) {
      ObserveOps again(*encoder_, options_.range_percentile);
      EncoderForward(*nets_.encoder, again, As8Bit(y));
    }
  }
}

absl::Status QuantizedNetworks::Pack() {
  const int levels = options_.reduce_range ? 128 : 256;
  for (const auto& [name, net] : Quantised()) {
    for (QuantPoint& p : net->points) {
      if (!p.fixed) p.Finalize(levels);
    }
    net->packed.clear();
    net->winograd.clear();
    for (size_t k = 0; k < net->convs.size(); ++k) {
      const torch::nn::Conv2dImpl& conv = *net->convs[k];
      const bool encoder = net == encoder_.get();
      // The decoders' last convolution is the output (ObserveOps::Output), which writes the
      // 8-bit image in int8.
      const bool output = !encoder && k + 1 == net->convs.size();
      const bool winograd = !output && options_.winograd_min_channels > 0 &&
                            WinogradConv3x3::Applies(conv) &&
                            conv.options.in_channels() >= options_.winograd_min_channels;
      net->winograd.push_back(winograd ? std::make_unique<WinogradConv3x3>(conv) : nullptr);
      if (winograd) {  // no int8 weights to pack
        net->packed.emplace_back();
        continue;
      }
      // Under the exact 8-bit image input, 7-bit weights keep the pair sums in 16 bits.
      const int qmax = options_.reduce_range && encoder && k == 0 ? 63 : 127;
      try {
        net->packed.push_back(PackConv(conv, qmax, output ? kDecoderOffset : 0.0));
      } catch (const std::exception& e) {
        return absl::InternalError(absl::StrCat("packing int8 weights: ", e.what()));
      }
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<QuantizedNetworks>> QuantizedNetworks::Calibrate(
    const Networks& nets, const torch::Tensor& images, const Int8Options& options,
    int batch_size) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const int r = nets.options.resolution;
  if (images.dim() != 4 || images.size(0) == 0 || images.size(1) != 3 || images.size(2) != r ||
      images.size(3) != r) {
    return absl::InvalidArgumentError(
        absl::StrCat("int8 calibration needs a non-empty [N, 3, ", r, ", ", r,
                     "] image batch, got [", absl::StrJoin(images.sizes(), ", "), "]"));
  }
  if (batch_size < 1) return absl::InvalidArgumentError("batch_size must be >= 1");
  if (absl::Status s = UseOneDnn(); !s.ok()) return s;

  // Evenly spaced calibration images.
  const int64_t n = images.size(0);
  const int64_t m = std::min<int64_t>(n, options.max_calibration_images);
  const torch::Tensor index =
      torch::linspace(0, static_cast<double>(n - 1), m).round().to(torch::kLong);
  const torch::Tensor set = images.index_select(0, index).to(torch::kFloat);

  std::unique_ptr<QuantizedNetworks> q(new QuantizedNetworks(nets, options));
  q->calibration_images_ = m;
  torch::NoGradGuard no_grad;
  for (int64_t i = 0; i < m; i += batch_size) {
    q->ObserveBatch(set.narrow(0, i, std::min<int64_t>(batch_size, m - i)));
  }
  if (absl::Status s = q->Pack(); !s.ok()) return s;
  return q;
}

std::string QuantizedNetworks::Calibration() const {
  nlohmann::json nets = nlohmann::json::object();
  for (const auto& [name, net] : Quantised()) {
    nlohmann::json ranges = nlohmann::json::array();
    for (const QuantPoint& p : net->points) ranges.push_back({p.lo, p.hi});
    nets[name] = ranges;
  }
  return nlohmann::json{{"format", kCalibrationFormat},
                        {"version", kCalibrationVersion},
                        {"reduce_range", options_.reduce_range},
                        {"quantize_encoder", options_.quantize_encoder},
                        {"winograd_min_channels", options_.winograd_min_channels},
                        {"range_percentile", options_.range_percentile},
                        {"calibration_images", calibration_images_},
                        {"nets", nets}}
      .dump();
}

absl::StatusOr<std::unique_ptr<QuantizedNetworks>> QuantizedNetworks::FromCalibration(
    const Networks& nets, const std::string& calibration) {
  try {
    return ParseCalibration(nets, calibration);
  } catch (const nlohmann::json::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("int8 calibration: ", e.what()));
  }
}

absl::StatusOr<std::unique_ptr<QuantizedNetworks>> QuantizedNetworks::ParseCalibration(
    const Networks& nets, const std::string& calibration) {
  const nlohmann::json j = nlohmann::json::parse(calibration, nullptr, /*allow_exceptions=*/false);
  auto invalid = [](const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat("int8 calibration: ", why));
  };
  if (!j.is_object() || j.value("format", "") != kCalibrationFormat) {
    return invalid(absl::StrCat("not a ", kCalibrationFormat, " document"));
  }
  if (j.value("version", 0) != kCalibrationVersion) {
    return invalid(absl::StrCat("version ", j.value("version", 0), ", this build reads ",
                                kCalibrationVersion));
  }
  Int8Options options;
  options.reduce_range = j.value("reduce_range", true);
  options.quantize_encoder = j.value("quantize_encoder", false);
  // Documents from before the Winograd layers ran every convolution in int8.
  options.winograd_min_channels = j.value("winograd_min_channels", 0);
  options.range_percentile = j.value("range_percentile", 100.0);
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (absl::Status s = UseOneDnn(); !s.ok()) return s;
  std::unique_ptr<QuantizedNetworks> q(new QuantizedNetworks(nets, options));
  q->calibration_images_ = j.value("calibration_images", int64_t{0});
  // One pass over a blank image lays out the points and convolutions; the ranges then come
  // from the document.
  const int r = nets.options.resolution;
  {
    torch::NoGradGuard no_grad;
    q->ObserveBatch(torch::zeros({1, 3, r, r}));
  }
  const nlohmann::json& named = j.contains("nets") ? j["nets"] : nlohmann::json();
  for (const auto& [name, net] : q->Quantised()) {
    if (!named.is_object() || !named.contains(name) || !named[name].is_array()) {
      return invalid(absl::StrCat("no ranges for ", name));
    }
    const nlohmann::json& ranges = named[name];
    if (ranges.size() != net->points.size()) {
      return invalid(absl::StrCat(name, " has ", ranges.size(), " ranges; this model's ", name,
                                  " has ", net->points.size(), " quantisation points"));
    }
    for (size_t k = 0; k < ranges.size(); ++k) {
      const nlohmann::json& range = ranges[k];
      if (!range.is_array() || range.size() != 2 || !range[0].is_number() ||
          !range[1].is_number() || range[0].get<double>() > range[1].get<double>()) {
        return invalid(absl::StrCat(name, " range ", k, " is not [lo, hi]"));
      }
      QuantPoint& p = net->points[k];
      if (p.fixed) continue;
      p.lo = range[0].get<float>();
      p.hi = range[1].get<float>();
      p.seen = true;
    }
  }
  if (absl::Status s = q->Pack(); !s.ok()) return s;
  return q;
}

torch::Tensor EncodeForInference(const EncoderImpl& encoder, const torch::Tensor& images) {
  FloatOps ops;
  return EncoderForward(encoder, ops, images.to(torch::kFloat));
}

torch::Tensor QuantizedNetworks::Encode(const torch::Tensor& images) const {
  if (!options_.quantize_encoder) return EncodeForInference(*nets_.encoder, images);
  Int8Ops ops(*encoder_);
  return EncoderForward(*nets_.encoder, ops, images.to(torch::kFloat));
}

torch::Tensor QuantizedNetworks::Decode(bool to_a, const torch::Tensor& z) const {
  Int8Ops ops(to_a ? *decoder_a_ : *decoder_b_);
  return DecoderForward(*(to_a ? nets_.decoder_a : nets_.decoder_b), ops, z);
}

}  // namespace avatar::deepfake
