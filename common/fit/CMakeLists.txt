# avatar_fit: personalisation of the template head from 68-point landmarks on many frames
# (METHOD.md §5.1 stage 1): perspective rigid pose per frame and a shared smooth shape.
avatar_library(avatar_fit
  SRCS rigid_fit.cc shape_fit.cc expression_fit.cc marker_calibration.cc
  DEPS avatar_util avatar_head avatar_render avatar_rig Eigen3::Eigen ${OpenCV_LIBS} absl::status
       absl::statusor absl::strings)

avatar_test(fit_test SRCS rigid_fit_test.cc shape_fit_test.cc expression_fit_test.cc
  marker_calibration_test.cc DEPS avatar_fit TIMEOUT 120)
# Real-video check: landmarks from common/face on a GRID clip.
avatar_test(fit_grid_test SRCS fit_grid_test.cc DEPS avatar_fit avatar_face avatar_rig ${OpenCV_LIBS}
  TIMEOUT 180)

avatar_benchmark(fit_bench SRCS fit_bench.cc DEPS avatar_fit)
