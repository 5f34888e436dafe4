# The WPC labeler farm's logic (services/labeler is a thin main over it).

# The coordinator's durable job store (SQLite, WAL). SQLite stays private:
# the public header only forward-declares its handle.
heft_module(NAME labeler_store
  SOURCES job_store.cc
  PUBLIC_DEPS heft::common
  PRIVATE_DEPS SQLite::SQLite3)
