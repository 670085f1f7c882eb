# Training worker stages: the deepfake train stage.
avatar_library(avatar_training SRCS training_stages.cc
  DEPS avatar_stage avatar_deepfake avatar_face avatar_render avatar_motion_lib ${OpenCV_LIBS}
       avatar_torch_util absl::cleanup nlohmann_json::nlohmann_json)
# --retrain_steps and friends for the evaluation tools.
avatar_library(avatar_retrain_flags SRCS retrain_flags.cc DEPS avatar_training absl::flags)
avatar_test(training_stages_test SRCS training_stages_test.cc DEPS avatar_training TIMEOUT 60)
