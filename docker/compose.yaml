# The paper-dynamic swarm as separate containers: the ground station and four
# vehicles, as on five machines. zenoh runs over an explicit tcp/ endpoint (the
# router inside the ground station; Docker has no multicast) and MAVLink over
# UDP between the containers, on a network with fixed addresses (the CLI takes
# IPv4 addresses, not host names).
#
#   docker compose -f docker/compose.yaml up --build
#   open http://127.0.0.1:8080             the web view
#   MAVSDK on the Docker host:  udpin://0.0.0.0:14541 (vehicle 1; 14540+I for I)
#   MAVProxy on the Docker host: mavproxy.py --master=udpout:127.0.0.1:14581 (14580+I)
#
# Vehicle I binds its API link on 14580+I (published) and sends it to the
# Docker host at the network's gateway, port 14540+I, where MAVSDK listens;
# the ports are protocol/ports.py's plan with offset 0. tests/test_docker.py
# checks every command and port against the CLI and the port plan.
name: swarm-sitl

x-vehicle: &vehicle
  image: swarm-sitl:latest
  depends_on: [gcs]
  restart: "no"

services:
  gcs:
    image: swarm-sitl:latest
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["gcs", "paper-dynamic", "--host", "0.0.0.0", "--fleet", "docker",
              "--web-host", "0.0.0.0", "--out", "/home/pilot/runs/paper-dynamic", "--keep-open"]
    ports:
      - "127.0.0.1:8080:8080/tcp"
    volumes:
      - ./runs:/home/pilot/runs
    networks:
      swarm: {ipv4_address: 172.28.0.10}

  vehicle-1:
    <<: *vehicle
    command: ["vehicle", "--id", "1", "--start=0.0,1.0,0.0", "--fleet", "docker",
              "--host", "172.28.0.11", "--gcs-host", "172.28.0.10", "--api-host", "172.28.0.1"]
    ports: ["14581:14581/udp"]
    networks:
      swarm: {ipv4_address: 172.28.0.11}

  vehicle-2:
    <<: *vehicle
    command: ["vehicle", "--id", "2", "--start=1.0,1.0,0.0", "--fleet", "docker",
              "--host", "172.28.0.12", "--gcs-host", "172.28.0.10", "--api-host", "172.28.0.1"]
    ports: ["14582:14582/udp"]
    networks:
      swarm: {ipv4_address: 172.28.0.12}

  vehicle-3:
    <<: *vehicle
    command: ["vehicle", "--id", "3", "--start=1.0,0.0,0.0", "--fleet", "docker",
              "--host", "172.28.0.13", "--gcs-host", "172.28.0.10", "--api-host", "172.28.0.1"]
    ports: ["14583:14583/udp"]
    networks:
      swarm: {ipv4_address: 172.28.0.13}

  vehicle-4:
    <<: *vehicle
    command: ["vehicle", "--id", "4", "--start=0.0,0.0,0.0", "--fleet", "docker",
              "--host", "172.28.0.14", "--gcs-host", "172.28.0.10", "--api-host", "172.28.0.1"]
    ports: ["14584:14584/udp"]
    networks:
      swarm: {ipv4_address: 172.28.0.14}

networks:
  swarm:
    ipam:
      config:
        - subnet: 172.28.0.0/24
          gateway: 172.28.0.1
