# Appearance worker stages: turntable (texture and export land with appearance capture).
avatar_library(avatar_appearance SRCS appearance_stages.cc
  DEPS avatar_stage avatar_render avatar_head)
