# Motion worker stages.
avatar_library(avatar_motion SRCS motion_stages.cc DEPS avatar_stage)
