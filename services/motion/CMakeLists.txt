# Motion worker stages: synth-dataset, solve (landmark and inverse-rendering solvers), export
# (METHOD.md §7–9).
avatar_library(avatar_motion SRCS motion_stages.cc motion_head.cc
  DEPS avatar_stage avatar_motion_lib avatar_fit avatar_media avatar_gltf avatar_rig
       avatar_head avatar_render avatar_diffrender avatar_deepfake avatar_face
       nlohmann_json::nlohmann_json)

# Synthetic ground-truth evaluation of the motion solvers (issue #7).
add_executable(motion_eval motion_eval_main.cc)
target_link_libraries(motion_eval PRIVATE avatar_motion avatar_motion_metrics avatar_face avatar_texture absl::flags
                      absl::flags_parse)
