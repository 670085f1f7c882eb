# Software renderer (CPU rasteriser for colour, T_seg, U(I), depth, ids, landmarks) and the
# turntable synthetic dataset built on it.
avatar_library(avatar_render
  SRCS camera.cc render_mesh.cc primitives.cc thread_pool.cc raster.cc resolve.cc renderer.cc
       image_io.cc turntable.cc turntable_dataset.cc dataset_json.cc
  DEPS avatar_util avatar_head avatar_objstore absl::status absl::statusor absl::strings
       absl::str_format absl::span Eigen3::Eigen OpenImageIO::OpenImageIO
       nlohmann_json::nlohmann_json Threads::Threads)

avatar_test(render_test SRCS render_test.cc DEPS avatar_render TIMEOUT 120)
avatar_test(turntable_test SRCS turntable_test.cc DEPS avatar_render TIMEOUT 120)
avatar_benchmark(render_bench SRCS render_bench.cc DEPS avatar_render)

# The inner loops (rasterisation, resolve) gain from -O3; sqrt needs no errno.
target_compile_options(avatar_render PRIVATE -O3 -fno-math-errno)
