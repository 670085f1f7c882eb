# Differentiable soft rasteriser of T_seg renders and the per-frame inverse-rendering solver
# (METHOD.md §8): gradients w.r.t. head pose and the 52 ARKit weights, no torch.
avatar_library(avatar_diffrender
  SRCS soft_raster.cc seg_objective.cc inverse_render.cc
  DEPS avatar_util avatar_head avatar_rig avatar_render Eigen3::Eigen ${OpenCV_LIBS}
       absl::status absl::statusor absl::strings)
# The per-pixel pair loops dominate; sqrt/exp need no errno.
target_compile_options(avatar_diffrender PRIVATE -O3 -fno-math-errno)

avatar_test(diffrender_test SRCS soft_raster_test.cc seg_objective_test.cc inverse_render_test.cc
  test_scene.cc DEPS avatar_diffrender TIMEOUT 180)
avatar_benchmark(diffrender_bench SRCS diffrender_bench.cc test_scene.cc DEPS avatar_diffrender)
