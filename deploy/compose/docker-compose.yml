# heft's distributed actor-learner and WPC labeler farm as containers, for
# `docker compose` and (verified on the project's machines) podman-compose
# 1.0.3. Plain compose specification: every podman-only setting lives in
# deploy/compose/containers.conf and the scripts next to this file.
#
#   deploy/compose/build-images                      # localhost/heft-core, localhost/heft
#   docker compose -f deploy/compose/docker-compose.yml up -d
#   docker compose -f deploy/compose/docker-compose.yml up -d --scale rollout_worker=4
#   HEFT_WORKERS=4 podman-compose -f deploy/compose/docker-compose.yml up -d   # podman-compose ignores --scale
#   docker compose -f deploy/compose/docker-compose.yml exec learner heft cluster status \
#       --config configs/cluster/g1_compose.textproto
#
# DDS: multicast off, unicast peers by service name (configs/dds/
# container.xml lists param-server and learner, labeler_container.xml
# labeler-coordinator; configs/dds/README.md says why). The services that
# are DDS peers have names without '_' (Cyclone 0.10.2 does not resolve
# such names, and podman-compose 1.0.3 has no network aliases); the
# replicas, which nobody resolves, keep the binaries' names. Replicas are never listed:
# they contact the hubs, which answer them, so scaling needs no config edit.
# The network is internal: containers reach each other and nothing else.
#
# Paths: every volume is mounted at the same absolute path in every
# container that uses it (the labeler roles pass library, checkpoint and
# caps paths to each other). README.md lists them.
name: heft

x-heft: &heft
  image: ${HEFT_IMAGE:-localhost/heft:latest}
  init: true
  networks: [heft]
  volumes: &train-volumes
    - ../../configs:/opt/heft/configs:ro
    - heft-runs:/opt/heft/runs
    - heft-checkpoints:/opt/heft/runs/g1_compose/params
    - heft-tensorboard:/opt/heft/runs/g1_compose/tensorboard
    - heft-caps:/data/caps
    - heft-motions:/data/motions
  environment: &train-env
    CYCLONEDDS_URI: file:///opt/heft/configs/dds/container.xml
    HEFT_HEALTH_FILE: /tmp/heft-health
    HEFT_WAIT_FOR: param-server learner
  # Heartbeats touch HEFT_HEALTH_FILE once a second; a service whose
  # heartbeat loop stalls for 30 s is unhealthy. (The string form is
  # CMD-SHELL; podman-compose 1.0.3 consumes a list form in place, which
  # breaks the second replica sharing it.)
  healthcheck: &health
    test: "test $$(( $$(date +%s) - $$(stat -c %Y /tmp/heft-health 2>/dev/null || echo 0) )) -lt 30"
    interval: 10s
    timeout: 5s
    retries: 3
    start_period: 60s

services:
  # Versioned parameters (atomic, CRC-checked writes): restarts at any time
  # and serves its latest version again.
  param-server:
    <<: *heft
    image: ${HEFT_CORE_IMAGE:-localhost/heft-core:latest}
    hostname: param-server
    environment:
      <<: *train-env
      HEFT_WAIT_FOR: param-server
    volumes:
      - ../../configs:/opt/heft/configs:ro
      - heft-runs:/opt/heft/runs
      - heft-checkpoints:/opt/heft/runs/g1_compose/params
    command: ["param_server", "--config", "${HEFT_CLUSTER_CONFIG:-configs/cluster/g1_compose.textproto}"]
    restart: unless-stopped

  # Resumes from the param_server's latest version after a crash; exits 0
  # when its budget is done, and then stays down.
  learner:
    <<: *heft
    hostname: learner
    depends_on: [param-server]
    command: ["learner", "--config", "${HEFT_CLUSTER_CONFIG:-configs/cluster/g1_compose.textproto}"]
    restart: on-failure
    healthcheck:
      <<: *health
      # A PPO update blocks the heartbeat loop: allow for a long one.
      test: "test $$(( $$(date +%s) - $$(stat -c %Y /tmp/heft-health 2>/dev/null || echo 0) )) -lt 120"

  # Stateless: any replica may die or be added at any time (seed from the
  # container's host name, `--index auto`).
  rollout_worker:
    <<: *heft
    depends_on: [param-server, learner]
    deploy:
      replicas: ${HEFT_WORKERS:-2}
    command: ["rollout_worker", "--config", "${HEFT_CLUSTER_CONFIG:-configs/cluster/g1_compose.textproto}",
              "--index", "auto"]
    restart: unless-stopped

  # The labeler farm's SQLite (WAL) job store: a restarted coordinator
  # reopens it and carries on. Also where `labeler submit|status|results`
  # run (docker compose exec labeler-coordinator labeler ...).
  labeler-coordinator:
    <<: *heft
    hostname: labeler-coordinator
    environment: &labeler-env
      CYCLONEDDS_URI: file:///opt/heft/configs/dds/labeler_container.xml
      HEFT_HEALTH_FILE: /tmp/heft-health
      HEFT_WAIT_FOR: labeler-coordinator
    volumes: &labeler-volumes
      - ../../configs:/opt/heft/configs:ro
      - heft-jobs:/data/jobs
      - heft-caps:/data/caps
      - heft-motions:/data/motions
      - heft-checkpoints:/opt/heft/runs/g1_compose/params:ro
    command: ["labeler", "coordinator", "--db", "/data/jobs/labeler.db"]
    restart: unless-stopped

  # Leases expire and go back to the queue: workers may die or be added.
  labeler_worker:
    <<: *heft
    depends_on: [labeler-coordinator]
    environment: *labeler-env
    volumes: *labeler-volumes
    deploy:
      replicas: ${HEFT_LABELER_WORKERS:-1}
    # Exits 75 after 60 s without a coordinator (Cyclone resolves its name
    # once; a recreated coordinator may have another address): the restart
    # policy starts a worker that resolves it anew. Rollout workers do the
    # same (worker.hub_lost_exit_s in the cluster configs).
    command: ["labeler", "worker", "--hub-lost-exit-s", "60"]
    restart: unless-stopped

networks:
  heft:
    internal: true

volumes:
  heft-runs:
  heft-checkpoints:
  heft-tensorboard:
  heft-caps:
  heft-jobs:
  heft-motions:
