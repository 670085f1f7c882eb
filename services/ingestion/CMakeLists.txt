# Ingestion worker: ingest, analyze and curate stages.
avatar_library(avatar_ingestion SRCS ingestion_stages.cc analyze_stage.cc curate_stage.cc
  DEPS avatar_stage avatar_media avatar_face avatar_curation avatar_head avatar_render ${OpenCV_LIBS}
       nlohmann_json::nlohmann_json)
