# avatar_face: face detection, 68 landmarks, tracking, aligned crops and the METHOD.md §1
# features (pose, lighting, expression). dlib stays inside the .cc files.
avatar_library(avatar_face
  SRCS face_template.cc pose_fit.cc features.cc aligned_crop.cc face_model.cc
       face_analyzer.cc analyze_file.cc head_face_template.cc
  DEPS avatar_util avatar_head absl::status absl::statusor absl::strings Eigen3::Eigen ${OpenCV_LIBS}
       dlib::dlib nlohmann_json::nlohmann_json)

avatar_test(face_pose_test SRCS pose_fit_test.cc DEPS avatar_face TIMEOUT 120)
avatar_test(face_analyzer_test SRCS face_analyzer_test.cc DEPS avatar_face TIMEOUT 300)

avatar_benchmark(face_bench SRCS face_bench.cc DEPS avatar_face)

# dlib's shape predictor and HOG scanner are header templates instantiated here: -O3 lets
# GCC vectorise the regression-forest accumulation (measured in face_bench).
set_source_files_properties(face_model.cc PROPERTIES COMPILE_OPTIONS "-O3")

# The head model's own markers through FaceTemplateFromHeadMarkers.
avatar_test(face_head_template_test SRCS face_head_template_test.cc DEPS avatar_face avatar_head
  TIMEOUT 120)
