# heft's distributed actor-learner as containers (podman-compose 1.0.3 or
# docker compose). One image holds all service binaries; each service runs
# one of them with the same cluster config. Cyclone DDS runs with
# multicast off and the peers listed by service name
# (configs/dds/container.xml), which is how containers on a compose bridge
# network discover each other.
#
#   podman build -t localhost/heft:latest -f deploy/compose/Dockerfile <context with bin/ configs/ models/>
#   podman-compose -f deploy/compose/compose.yaml up -d
# (The deployment issue adds the image build script and verifies this file.)
#
# Scale the workers by editing `replicas` and re-running `up -d`
# (podman-compose ignores `up --scale`). Add each new worker's host name to
# the peer list in configs/dds/container.xml if you run more than it lists.
name: heft

x-service: &service
  image: localhost/heft:latest
  init: true
  environment:
    CYCLONEDDS_URI: file:///opt/heft/configs/dds/container.xml
  volumes:
    - heft-runs:/opt/heft/runs
  restart: on-failure

services:
  param_server:
    <<: *service
    hostname: param_server
    command: ["/opt/heft/bin/param_server", "--config", "/opt/heft/configs/cluster/g1_compose.textproto"]

  learner:
    <<: *service
    hostname: learner
    depends_on: [param_server]
    command: ["/opt/heft/bin/learner", "--config", "/opt/heft/configs/cluster/g1_compose.textproto"]

  rollout_worker:
    <<: *service
    depends_on: [param_server]
    deploy:
      replicas: 2
    # Each replica derives its seed from its index; compose gives no index,
    # so "auto" hashes the container's host name.
    command: ["/opt/heft/bin/rollout_worker", "--config", "/opt/heft/configs/cluster/g1_compose.textproto",
              "--index", "auto"]

volumes:
  heft-runs:
