# Motion worker stages: synth-dataset, refine, regress, solve (regressor, inverse-rendering
# and landmark solvers), export (METHOD.md §7–9).
avatar_library(avatar_motion
  SRCS motion_stages.cc motion_head.cc head_calibration.cc landmark_label_model.cc regress_data.cc refine_stage.cc
       regress_stage.cc
  DEPS avatar_regress avatar_torch_util avatar_texture avatar_stage avatar_motion_lib avatar_motion_metrics avatar_fit avatar_media avatar_gltf avatar_rig
       avatar_head avatar_render avatar_diffrender avatar_deepfake avatar_face
       nlohmann_json::nlohmann_json)

# The --fit_* flags of the two evaluation tools below.
avatar_library(avatar_motion_fit_flags SRCS fit_flags.cc DEPS avatar_fit absl::flags)

# Synthetic ground-truth evaluation of the motion solvers (issue #7).
add_executable(motion_eval motion_eval_main.cc)
target_link_libraries(motion_eval PRIVATE avatar_motion avatar_motion_fit_flags avatar_motion_metrics avatar_face
                      avatar_texture absl::flags absl::flags_parse)

avatar_test(motion_regress_data_test SRCS regress_data_test.cc DEPS avatar_motion TIMEOUT 60)
avatar_test(motion_head_calibration_test SRCS head_calibration_test.cc DEPS avatar_motion TIMEOUT 60)
avatar_test(motion_landmark_label_model_test SRCS landmark_label_model_test.cc DEPS avatar_motion TIMEOUT 300)

# The regressor solver's inference chain E, D_S, E, MLPs per frame (issue #7's >= 30 fps goal).
avatar_benchmark(regress_chain_bench SRCS regress_chain_bench.cc DEPS avatar_motion)

# Re-runs regress + solve of a finished regressor job with other regressor options.
add_executable(motion_rerun motion_rerun_main.cc)
target_link_libraries(motion_rerun PRIVATE avatar_motion avatar_motion_fit_flags avatar_training avatar_retrain_flags absl::flags
                      absl::flags_parse)
