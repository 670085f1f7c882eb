# Template head: MediaPipe canonical face (read without generated protos) closed into a full
# head, with parts, segmentation regions (T_seg) and the 68 dlib landmarks.
avatar_library(avatar_head
  SRCS proto_wire.cc canonical_mesh.cc template_head.cc skull.cc segmentation.cc landmarks68.cc tongue.cc
       segmentation_atlas.cc
  DEPS avatar_util Eigen3::Eigen absl::status absl::statusor absl::strings)
# Lets LoadTemplateHead find third_party/assets of this source tree from any working dir.
target_compile_definitions(avatar_head PRIVATE AVATAR_HEAD_REPO_DIR="${PROJECT_SOURCE_DIR}")

avatar_test(head_test SRCS head_test.cc landmarks68_test.cc proto_wire_test.cc
  DEPS avatar_head TIMEOUT 120)

# Real-data check of the 68-point definition against dlib's predictor (Debian libdlib-data).
avatar_test(landmarks68_dlib_test SRCS landmarks68_dlib_test.cc
  DEPS avatar_head dlib::dlib ${OpenCV_LIBS} TIMEOUT 120)
