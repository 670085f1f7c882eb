# Appearance worker: geometry, turntable, texture and export stages (METHOD.md §5). The
# algorithms (texture_capture, evaluation) hold no RPC code.
avatar_library(avatar_appearance
  SRCS appearance_stages.cc geometry_stage.cc texture_stage.cc export_stage.cc avatar_head.cc
       texture_capture.cc evaluation.cc
  DEPS avatar_stage avatar_render avatar_head avatar_rig avatar_gltf avatar_fit avatar_texture
       avatar_face avatar_deepfake avatar_torch_util ${OpenCV_LIBS}
       nlohmann_json::nlohmann_json)

avatar_test(texture_capture_test SRCS texture_capture_test.cc
  DEPS avatar_appearance avatar_texture_testing TIMEOUT 180)

# Re-runs texture + export of a finished job with other texture options (evaluation tool).
add_executable(appearance_eval appearance_eval_main.cc)
target_link_libraries(appearance_eval PRIVATE avatar_appearance avatar_training avatar_retrain_flags avatar_objstore absl::flags
                      absl::flags_parse)
