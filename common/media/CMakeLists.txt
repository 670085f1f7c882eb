# avatar_media: the ingest stage algorithm (probe/validate a video, extract frames into the
# ObjectStore with a manifest). libav* is read directly for container facts; Debian's
# libopencv-dev already depends on these -dev packages.
find_package(PkgConfig REQUIRED)
pkg_check_modules(AVATAR_LIBAV REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil)

avatar_library(avatar_media
  SRCS container_probe.cc video_ingest.cc frame_extract.cc frame_manifest.cc
  DEPS avatar_objstore avatar_util absl::status absl::statusor absl::strings
       absl::str_format nlohmann_json::nlohmann_json ${OpenCV_LIBS} PkgConfig::AVATAR_LIBAV)

avatar_test(video_ingest_test SRCS video_ingest_test.cc
  DEPS avatar_media avatar_objstore avatar_util TIMEOUT 120)
avatar_benchmark(media_bench SRCS media_bench.cc DEPS avatar_media avatar_objstore)
