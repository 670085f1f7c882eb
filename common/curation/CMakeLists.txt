# avatar_curation: the hierarchical clustering k-d tree of METHOD.md §2 (k-means levels,
# flat last level), its versioned storage format, and turntable matching. Eigen only.
avatar_library(avatar_curation
  SRCS kmeans.cc hierarchical_tree.cc tree_io.cc turntable_match.cc
  DEPS avatar_util absl::status absl::statusor absl::strings Eigen3::Eigen)

avatar_test(curation_test SRCS curation_test.cc DEPS avatar_curation avatar_objstore TIMEOUT 120)

avatar_benchmark(curation_bench SRCS curation_bench.cc DEPS avatar_curation)

# Real frames from avatar_face through the tree (the library itself stays Eigen-only).
avatar_test(curation_face_test SRCS curation_face_test.cc DEPS avatar_curation avatar_face TIMEOUT 120)
