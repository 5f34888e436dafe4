# The WPC labeler farm's logic (services/labeler is a thin main over it).

# The coordinator's durable job store (SQLite, WAL). SQLite stays private:
# the public header only forward-declares its handle.
heft_module(NAME labeler_store
  SOURCES job_store.cc
  PUBLIC_DEPS heft::common
  PRIVATE_DEPS SQLite::SQLite3)

# The coordinator (store + DDS) and the workers (Algorithm 1 via heft::wpc).
heft_module(NAME labeler
  SOURCES coordinator.cc farm_worker.cc farm_client.cc
  PUBLIC_DEPS heft::labeler_store heft::wpc heft::cluster_params heft::transport heft::proto)
