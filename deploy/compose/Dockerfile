# One image for every heft service: the binaries built on the host
# (scripts/build), the configs and models, and the Debian runtime libraries.
# A first version: the deployment issue verifies the package list and adds
# the build script (local Debian 12 base image, PLATFORM.md).
FROM localhost/debian:12
RUN apt-get update && apt-get install -y --no-install-recommends \
      libmujoco2.2.2 libtorch2.0 libopenblas0-pthread libcycloneddsidl0 libddsc0 liblcm1 libprotobuf32 \
      libspdlog1.10 libfmt9 libzstd1 libzip4 libsqlite3-0 ca-certificates \
    && rm -rf /var/lib/apt/lists/*
COPY bin/ /opt/heft/bin/
COPY configs/ /opt/heft/configs/
COPY models/ /opt/heft/models/
ENV HEFT_SOURCE_DIR=/opt/heft
WORKDIR /opt/heft
