# Texture from views (METHOD.md §5 steps 5-6): photons, per-chart k-d tree gathering,
# confidence merge, pull-push fill, and masked PSNR/SSIM.
avatar_library(avatar_texture
  SRCS photon_map.cc gather.cc charts.cc pull_push.cc image_metrics.cc texture_image.cc
  DEPS avatar_util avatar_head avatar_render absl::status absl::statusor absl::strings Eigen3::Eigen
       ${OpenCV_LIBS} Threads::Threads)
# The gathering and fill loops gain from -O3.
target_compile_options(avatar_texture PRIVATE -O3 -fno-math-errno)

avatar_test(texture_test SRCS texture_test.cc DEPS avatar_texture TIMEOUT 120)

# Test/benchmark support: procedural texture and synthetic head views (uses the renderer).
avatar_library(avatar_texture_testing
  SRCS texture_testing.cc
  DEPS avatar_texture avatar_render avatar_head ${OpenCV_LIBS})
avatar_test(texture_render_test SRCS texture_render_test.cc DEPS avatar_texture_testing TIMEOUT 180)
avatar_benchmark(texture_bench SRCS texture_bench.cc DEPS avatar_texture_testing)
