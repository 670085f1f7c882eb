// Dispatch and argument parsing of avatarctl's local commands (see local_commands.h).
#include "clients/avatarctl/local_commands.h"

#include <cmath>
#include <cstdio>
#include <map>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "clients/avatarctl/cli_args.h"
#include "common/face/analyze_file.h"
#include "common/face/head_face_template.h"
#include "common/gltf/gltf_export.h"
#include "common/head/template_head.h"
#include "common/render/camera.h"
#include "common/render/image_io.h"
#include "common/render/renderer.h"
#include "common/rig/arkit.h"
#include "common/rig/rig.h"
#include "common/util/status_macros.h"

namespace avatar {

namespace {

int Fail(const absl::Status& status) {
  cli::PrintError(status);
  return status.code() == absl::StatusCode::kUnimplemented ? cli::kExitUsage
                                                           : cli::kExitFailure;
}

// Bad command line: print and exit 2.
int Usage(const absl::Status& status) {
  cli::PrintError(status);
  return cli::kExitUsage;
}

// ---- analyze ----

struct AnalyzeCommandOptions {
  std::string file;
  bool json = false;
  bool details = true;
  int max_frames = 0;     // 0: all
  int frame_stride = 1;
  std::string model_path;  // empty: the library default
};

int RunAnalyze(const AnalyzeCommandOptions& options) {
  face::AnalyzeOptions analyze;
  analyze.max_frames = options.max_frames;
  analyze.frame_stride = options.frame_stride;
  analyze.json_details = options.details;
  if (!options.model_path.empty()) analyze.model_path = options.model_path;
  if (absl::Status st = analyze.Validate(); !st.ok()) return Usage(st);
  // The template head's markers, as the curate stage uses, so the angles agree.
  auto face_template = face::LoadHeadFaceTemplate();
  if (!face_template.ok()) return Fail(face_template.status());
  if (options.json) {
    auto json = face::AnalyzeToJson(options.file, analyze, &*face_template);
    if (!json.ok()) return Fail(json.status());
    std::fprintf(stdout, "%s\n", json->c_str());
    return cli::kExitOk;
  }
  auto frames = face::AnalyzeFile(options.file, analyze, nullptr, &*face_template);
  if (!frames.ok()) return Fail(frames.status());
  std::map<std::string, int> drops;
  int usable = 0;
  for (const auto& f : *frames) {
    if (f.dropped == face::DropReason::kNone) {
      ++usable;
    } else {
      ++drops[std::string(face::DropReasonName(f.dropped))];
    }
  }
  std::fprintf(stdout, "%s: %zu frames analysed, %d usable\n", options.file.c_str(),
               frames->size(), usable);
  for (const auto& [reason, count] : drops) {
    std::fprintf(stdout, "  dropped %-20s %d\n", reason.c_str(), count);
  }
  return cli::kExitOk;
}

// ---- render ----

struct RenderCommandOptions {
  double pitch_deg = 0;    // about X, positive = nose down
  double yaw_deg = 0;      // about Y, positive = nose toward +X
  std::string weights;     // "jawOpen=0.5,eyeBlinkLeft=1" (ARKit names; bare name = 1)
  int size_px = 512;       // square image edge
  std::string output;      // PNG path
};

// Camera framing the template head (head frame: metres, +Y up, +Z toward the viewer):
// the head spans about y in [-0.2, 0.14] m, so a 30-degree view from 0.8 m fits it.
constexpr double kRenderFovDeg = 30.0;
constexpr double kRenderDistanceM = 0.8;
constexpr double kRenderCentreYM = -0.03;

float LinearToSrgb(float c) {
  c = std::min(std::max(c, 0.0f), 1.0f);
  return c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.0f / 2.4f) - 0.055f;
}

absl::Status RenderTemplate(const RenderCommandOptions& options) {
  ASSIGN_OR_RETURN(Eigen::VectorXf weights, rig::ParseArkitWeights(options.weights));
  ASSIGN_OR_RETURN(head::HeadMesh head, head::LoadTemplateHead());
  ASSIGN_OR_RETURN(rig::Rig rig, rig::BuildArkitRig(head));
  render::RenderMesh mesh;
  RETURN_IF_ERROR(rig::EvaluatePosed(
      rig, weights,
      rig::HeadPoseFromEuler(static_cast<float>(options.pitch_deg),
                             static_cast<float>(options.yaw_deg), 0.0f),
      &mesh.positions));
  mesh.triangles = head.triangles;
  const Eigen::Vector3d target(0, kRenderCentreYM, 0);
  const render::Camera camera = render::Camera::FromFov(
      options.size_px, options.size_px, kRenderFovDeg,
      render::LookAt(target + Eigen::Vector3d(0, 0, kRenderDistanceM), target,
                     Eigen::Vector3d::UnitY()));
  render::RenderOptions render_options;
  render_options.background = Eigen::Vector3f(0.2f, 0.2f, 0.2f);
  render_options.output_segmentation = false;
  render_options.output_uv = false;
  render_options.output_depth = false;
  render_options.output_normals = false;
  render_options.output_triangle_ids = false;
  ASSIGN_OR_RETURN(render::RenderOutputs out,
                   render::Render(mesh, camera, nullptr, nullptr, render_options));
  // The renderer's colour is linear; PNG viewers expect sRGB.
  for (float& c : out.color.data) c = LinearToSrgb(c);
  ASSIGN_OR_RETURN(std::string png, render::EncodePng(out.color));
  return render::WriteFile(options.output, png);
}

int RunRender(const RenderCommandOptions& options) {
  if (options.size_px < 16 || options.size_px > 4096) {
    return Usage(absl::InvalidArgumentError("render: --size must be in [16, 4096]"));
  }
  absl::Status st = RenderTemplate(options);
  if (!st.ok()) {
    return st.code() == absl::StatusCode::kInvalidArgument ? Usage(st) : Fail(st);
  }
  std::fprintf(stdout, "%s\n", options.output.c_str());
  return cli::kExitOk;
}

// ---- export-template ----

int RunExportTemplate(const std::string& output, bool segmentation_texture) {
  absl::Status st = gltf::ExportTemplateGlb(output, segmentation_texture);
  if (!st.ok()) return Fail(st);
  std::fprintf(stdout, "%s\n", output.c_str());
  return cli::kExitOk;
}

}  // namespace

int RunLocalCommand(const std::string& command, const std::vector<std::string>& args) {
  const LocalCommandInfo* def = FindLocalCommand(command);
  if (def == nullptr) {
    return Usage(absl::InvalidArgumentError(absl::StrCat("unknown command '", command, "'")));
  }
  auto parsed = cli::Parse(args, def->spec, command);
  if (!parsed.ok()) return Usage(parsed.status());
  if (parsed->help) {
    std::fprintf(stdout, "usage: avatarctl %s\n\n%s\n(local: runs without a server)\n",
                 def->usage, def->help);
    return cli::kExitOk;
  }
  if (command == "analyze") {
    if (auto st = cli::ExpectPositional(*parsed, command, 1, 1, def->usage); !st.ok()) {
      return Usage(st);
    }
    AnalyzeCommandOptions options;
    options.file = parsed->positional[0];
    options.json = parsed->Bool("json");
    options.details = !parsed->Bool("no_details");
    options.model_path = parsed->Get("model");
    auto max_frames = parsed->GetInt("max_frames", 0);
    if (!max_frames.ok()) return Usage(max_frames.status());
    auto stride = parsed->GetInt("frame_stride", 1);
    if (!stride.ok()) return Usage(stride.status());
    options.max_frames = static_cast<int>(*max_frames);
    options.frame_stride = static_cast<int>(*stride);
    return RunAnalyze(options);
  }
  if (command == "render") {
    if (auto st = cli::ExpectPositional(*parsed, command, 0, 0, def->usage); !st.ok()) {
      return Usage(st);
    }
    RenderCommandOptions options;
    auto pitch = parsed->GetDouble("pitch", 0);
    if (!pitch.ok()) return Usage(pitch.status());
    auto yaw = parsed->GetDouble("yaw", 0);
    if (!yaw.ok()) return Usage(yaw.status());
    auto size = parsed->GetInt("size", 512);
    if (!size.ok()) return Usage(size.status());
    options.pitch_deg = *pitch;
    options.yaw_deg = *yaw;
    options.size_px = static_cast<int>(*size);
    options.weights = parsed->Get("weights");
    options.output = parsed->Get("o");
    if (options.output.empty()) {
      return Usage(absl::InvalidArgumentError("render: -o out.png is required"));
    }
    return RunRender(options);
  }
  // export-template
  if (auto st = cli::ExpectPositional(*parsed, command, 0, 0, def->usage); !st.ok()) {
    return Usage(st);
  }
  const std::string output = parsed->Get("o");
  if (output.empty()) {
    return Usage(absl::InvalidArgumentError("export-template: -o head.glb is required"));
  }
  return RunExportTemplate(output, parsed->Bool("segmentation_texture"));
}

}  // namespace avatar
