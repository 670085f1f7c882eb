# ARKit-52 face rig on the template head: procedural blendshapes, jaw skinning, batch
# evaluation of S(w) (METHOD.md §6).
avatar_library(avatar_rig
  SRCS arkit.cc rig.cc author.cc
  DEPS avatar_head Eigen3::Eigen absl::status absl::statusor absl::strings)

avatar_test(rig_test SRCS rig_test.cc DEPS avatar_rig TIMEOUT 120)
avatar_benchmark(rig_bench SRCS rig_bench.cc DEPS avatar_rig)
