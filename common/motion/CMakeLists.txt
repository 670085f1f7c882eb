# Motion-capture outputs (Live Link CSV, performance JSON, animated avatar GLB, preview MP4)
# and the random-rig synthetic segmentation dataset (METHOD.md §6, §7).
avatar_library(avatar_motion_lib
  SRCS performance.cc random_rig_set.cc segset_dataset.cc preview_video.cc dataset_expansion.cc
  DEPS avatar_gltf avatar_rig avatar_head avatar_render avatar_objstore avatar_util
       ${OpenCV_LIBS} nlohmann_json::nlohmann_json Eigen3::Eigen absl::status absl::statusor
       absl::strings absl::str_format)

avatar_test(performance_test SRCS performance_test.cc
  DEPS avatar_motion_lib avatar_gltf_validator TIMEOUT 120)
avatar_test(random_rig_set_test SRCS random_rig_set_test.cc DEPS avatar_motion_lib TIMEOUT 120)
avatar_test(dataset_expansion_test SRCS dataset_expansion_test.cc DEPS avatar_motion_lib
            TIMEOUT 30)
avatar_test(preview_video_test SRCS preview_video_test.cc DEPS avatar_motion_lib TIMEOUT 120)
avatar_benchmark(motion_bench SRCS motion_bench.cc DEPS avatar_motion_lib)

# Capture evaluation (truth comparison, jitter, landmark reprojection) and zero-phase temporal
# smoothing of a Performance (issue #7). Torch- and gRPC-free.
avatar_library(avatar_motion_metrics
  SRCS motion_metrics.cc temporal_filter.cc
  DEPS avatar_motion_lib avatar_fit avatar_head avatar_rig avatar_render avatar_util
       Eigen3::Eigen absl::status absl::statusor absl::strings absl::str_format)
avatar_test(motion_metrics_test SRCS motion_metrics_test.cc DEPS avatar_motion_metrics TIMEOUT 120)
avatar_test(temporal_filter_test SRCS temporal_filter_test.cc DEPS avatar_motion_metrics
  TIMEOUT 60)
