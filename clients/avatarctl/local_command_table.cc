// The local commands' names, usage and flags (local_commands.h), without their libraries.
#include <vector>

#include "absl/strings/str_cat.h"
#include "clients/avatarctl/local_commands.h"

namespace avatar {
namespace {

const std::vector<LocalCommandInfo>& LocalCommandTable() {
  static const auto* table = new std::vector<LocalCommandInfo>{
      {"analyze", "analyze FILE [--json] [--max_frames N] [--frame_stride N] [--model PATH] "
                  "[--no_details]",
       "Face analysis of an image or video: landmarks, pose, lighting and the reason each\n"
       "dropped frame is dropped. --json prints one JSON document; otherwise a summary.\n"
       "--model: dlib 68-point shape predictor (default "
       "/usr/share/dlib/shape_predictor_68_face_landmarks.dat).",
       {{"max_frames", "frame_stride", "model"}, {"json", "no_details"}}},
      {"render", "render --pitch P --yaw Y [--weights name=v,...] [--size PX] -o out.png",
       "Renders the template head at pitch/yaw (degrees; pitch + = nose down, yaw + = nose\n"
       "to the viewer's right) with ARKit blendshape weights in [0, 1] (a bare name = 1),\n"
       "as a --size x --size PNG (default 512).",
       {{"pitch", "yaw", "weights", "size", "o"}, {}}},
      {"export-template", "export-template -o head.glb [--segmentation_texture]",
       "Writes the rigged template head (52 ARKit morph targets, head/jaw skin) as GLB;\n"
       "--segmentation_texture paints the face regions (T_seg) as its texture.",
       {{"o"}, {"segmentation_texture"}}},
  };
  return *table;
}

}  // namespace

const LocalCommandInfo* FindLocalCommand(const std::string& command) {
  for (const auto& c : LocalCommandTable()) {
    if (command == c.name) return &c;
  }
  return nullptr;
}

bool IsLocalCommand(const std::string& command) { return FindLocalCommand(command) != nullptr; }

std::string LocalCommandsHelp() {
  std::string text;
  for (const auto& c : LocalCommandTable()) absl::StrAppend(&text, "  ", c.usage, "\n");
  return text;
}

}  // namespace avatar
