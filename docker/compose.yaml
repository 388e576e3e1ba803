# The paper-dynamic swarm as separate containers: the ground station and four
# vehicles, as on five machines. zenoh runs over an explicit tcp/ endpoint (the
# router inside the ground station; a container network has no multicast) and
# MAVLink over UDP between the containers, on a bridge network with fixed
# addresses (the CLI takes IPv4 addresses, not host names).
#
#   docker compose -f docker/compose.yaml up --build --abort-on-container-exit
#   open http://127.0.0.1:8080             the web view, while the mission flies
#   MAVSDK on the Docker host:  udpin://0.0.0.0:14541 (vehicle 1; 14540+I for I)
#   MAVProxy on the Docker host: mavproxy.py --master=udpout:127.0.0.1:14581 (14580+I)
#   docker compose -f docker/compose.yaml cp gcs:/home/pilot/runs ./runs   the results
#   docker compose -f docker/compose.yaml down --volumes
#
# The ground station flies the mission, writes its results to the volume `runs`
# (metrics.json, trajectory.npz, tlogs/, plots, report.md in runs/mission) and
# exits; --abort-on-container-exit then stops the vehicles (without it they hold,
# then land, when the station has gone, and keep running). podman: the same
# with podman-compose 1.1 or later (README, Docker section); docker/fly.sh flies
# this file and checks the results.
#
# Vehicle I binds its API link on 14580+I (published) and sends it to the
# Docker host at the network's gateway, port 14540+I, where MAVSDK listens;
# the ports are protocol/ports.py's plan with offset 0. tests/process/test_docker.py
# checks every command and port against the CLI and the port plan.
#
# Settings (environment variables; the defaults are what the lines below show):
#   SWARM_SCENARIO    the station's scenario: a built-in name, or a TOML file in
#                     docker/scenarios/ as /home/pilot/scenarios/NAME.toml (four
#                     vehicles, these start positions)
#   SWARM_NET         the first three numbers of the network's /24 (172.28.0)
#   SWARM_PUBLISH_IP  the host address the published ports listen on (127.0.0.1)
#   SWARM_IMAGE       the image (swarm-sitl:latest); SWARM_BASE its base when built
name: swarm-sitl

x-vehicle: &vehicle
  image: ${SWARM_IMAGE:-swarm-sitl:latest}
  depends_on: [gcs]
  restart: "no"

services:
  gcs:
    image: ${SWARM_IMAGE:-swarm-sitl:latest}
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        BASE: ${SWARM_BASE:-docker.io/library/python:3.11-slim}
    command: ["gcs", "${SWARM_SCENARIO:-paper-dynamic}", "--host", "0.0.0.0", "--fleet", "docker",
              "--web-host", "0.0.0.0", "--out", "/home/pilot/runs/mission"]
    ports:
      - "${SWARM_PUBLISH_IP:-127.0.0.1}:8080:8080/tcp"
    volumes:
      - runs:/home/pilot/runs
      - ./scenarios:/home/pilot/scenarios:ro,z
    networks:
      swarm: {ipv4_address: "${SWARM_NET:-172.28.0}.10"}

  vehicle-1:
    <<: *vehicle
    command: ["vehicle", "--id", "1", "--start=0.0,1.0,0.0", "--fleet", "docker",
              "--host", "${SWARM_NET:-172.28.0}.11", "--gcs-host", "${SWARM_NET:-172.28.0}.10",
              "--api-host", "${SWARM_NET:-172.28.0}.1"]
    ports: ["${SWARM_PUBLISH_IP:-127.0.0.1}:14581:14581/udp"]
    networks:
      swarm: {ipv4_address: "${SWARM_NET:-172.28.0}.11"}

  vehicle-2:
    <<: *vehicle
    command: ["vehicle", "--id", "2", "--start=1.0,1.0,0.0", "--fleet", "docker",
              "--host", "${SWARM_NET:-172.28.0}.12", "--gcs-host", "${SWARM_NET:-172.28.0}.10",
              "--api-host", "${SWARM_NET:-172.28.0}.1"]
    ports: ["${SWARM_PUBLISH_IP:-127.0.0.1}:14582:14582/udp"]
    networks:
      swarm: {ipv4_address: "${SWARM_NET:-172.28.0}.12"}

  vehicle-3:
    <<: *vehicle
    command: ["vehicle", "--id", "3", "--start=1.0,0.0,0.0", "--fleet", "docker",
              "--host", "${SWARM_NET:-172.28.0}.13", "--gcs-host", "${SWARM_NET:-172.28.0}.10",
              "--api-host", "${SWARM_NET:-172.28.0}.1"]
    ports: ["${SWARM_PUBLISH_IP:-127.0.0.1}:14583:14583/udp"]
    networks:
      swarm: {ipv4_address: "${SWARM_NET:-172.28.0}.13"}

  vehicle-4:
    <<: *vehicle
    command: ["vehicle", "--id", "4", "--start=0.0,0.0,0.0", "--fleet", "docker",
              "--host", "${SWARM_NET:-172.28.0}.14", "--gcs-host", "${SWARM_NET:-172.28.0}.10",
              "--api-host", "${SWARM_NET:-172.28.0}.1"]
    ports: ["${SWARM_PUBLISH_IP:-127.0.0.1}:14584:14584/udp"]
    networks:
      swarm: {ipv4_address: "${SWARM_NET:-172.28.0}.14"}

networks:
  swarm:
    ipam:
      config:
        - subnet: ${SWARM_NET:-172.28.0}.0/24
          gateway: ${SWARM_NET:-172.28.0}.1

volumes:
  runs:
