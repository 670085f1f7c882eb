# Job coordinator: uploads, job DAG runner, worker dispatch, public AvatarService handlers.
avatar_library(avatar_coordinator
  SRCS job_graph.cc worker_pool.cc uploads.cc coordinator.cc avatar_service_impl.cc
  DEPS avatar_proto avatar_rpc avatar_objstore avatar_jobstore avatar_media avatar_util
       absl::synchronization absl::time absl::flat_hash_map)
