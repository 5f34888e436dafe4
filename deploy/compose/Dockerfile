# heft's service images, built from the repository root:
#   podman build -f deploy/compose/Dockerfile --target heft -t localhost/heft:latest .
# (deploy/compose/build-images does this with the host's ccache mounted.)
#
# Stages:
#   build  the Debian packages scripts/setup installs, then heft's service
#          binaries (Ninja, ccache in /ccache: mount a cache there, e.g.
#          `podman build -v $HOME/.cache/ccache:/ccache`, to reuse a host's).
#   core   Debian 12 with the runtime libraries of param_server only (Cyclone
#          DDS, protobuf, spdlog): no libtorch, no MuJoCo.
#   heft   core + libtorch, MuJoCo, OpenBLAS, SQLite: the learner, rollout
#          workers, the labeler roles and the heft CLI.
# Every stage starts FROM a local Debian 12 image (deploy/compose/
# make-base-image); with Docker and a registry, BASE_IMAGE=debian:12 works
# the same.
ARG BASE_IMAGE=localhost/debian:12

FROM ${BASE_IMAGE} AS build
ENV DEBIAN_FRONTEND=noninteractive
COPY scripts/setup /src/scripts/setup
# The packages only tests and tools use (the viewer's browser test, lcm-spy's
# Java types) are not needed to build the services.
RUN HEFT_SETUP_EXCLUDE="chromium libjs-three liblcm-java python3-onnx python3-numpy" /src/scripts/setup && rm -rf /var/lib/apt/lists/*
COPY . /src
WORKDIR /src
# RelWithDebInfo (-O2 -g1) is heft's usual build (scripts/build), so a
# mounted host ccache hits; the binaries are stripped below. Release
# (-O3, no debug info) compiles from scratch:
# --build-arg HEFT_BUILD_TYPE=Release.
ARG HEFT_BUILD_TYPE=RelWithDebInfo
ARG HEFT_BUILD_JOBS=2
ENV CCACHE_DIR=/ccache CCACHE_BASEDIR=/src CCACHE_NOHASHDIR=1 CCACHE_MAXSIZE=5G
RUN cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=${HEFT_BUILD_TYPE} \
    && cmake --build build -j ${HEFT_BUILD_JOBS} \
         --target param_server learner rollout_worker labeler heft \
    && ccache -s | sed -n '1,8p' \
    && mkdir -p /out/bin \
    && for b in param_server learner rollout_worker labeler heft; do \
         strip --strip-debug -o /out/bin/$b build/bin/$b; done

FROM ${BASE_IMAGE} AS core
ENV DEBIAN_FRONTEND=noninteractive
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
         libddsc0debian libprotobuf32 libspdlog1.10 libfmt9 libxml2 libyaml-cpp0.7 \
    && rm -rf /var/lib/apt/lists/* /var/cache/apt/*
COPY deploy/compose/entrypoint /opt/heft/bin/heft-entrypoint
COPY --from=build /out/bin/param_server /opt/heft/bin/
COPY configs/ /opt/heft/configs/
COPY models/ /opt/heft/models/
ENV HEFT_SOURCE_DIR=/opt/heft PATH=/opt/heft/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
WORKDIR /opt/heft
ENTRYPOINT ["/opt/heft/bin/heft-entrypoint"]

FROM core AS heft
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
         libtorch1.13 libopenblas0-pthread libmujoco2.2.2 liblcm1 \
         libsqlite3-0 libzip4 libzstd1 zlib1g \
    && rm -rf /var/lib/apt/lists/* /var/cache/apt/*
COPY --from=build /out/bin/learner /out/bin/rollout_worker /out/bin/labeler /out/bin/heft /opt/heft/bin/
