# swarm-sitl: one image for the ground station and every vehicle.
# Build from the repository root:  docker build -f docker/Dockerfile -t swarm-sitl .
# Run a whole swarm:               docker compose -f docker/compose.yaml up
FROM python:3.11-slim

WORKDIR /opt/swarm-sitl
COPY pyproject.toml setup.py README.md ./
COPY protocol ./protocol
COPY world ./world
COPY vehicle_sim ./vehicle_sim
COPY results ./results
COPY gcs ./gcs
COPY swarm_sitl ./swarm_sitl
# a C compiler for the install only: setup.py compiles the flight core with
# mypyc (about 2.5x faster); it is removed again in the same layer
RUN apt-get update \
    && apt-get install -y --no-install-recommends gcc libc6-dev \
    && pip install --no-cache-dir . \
    && apt-get purge -y gcc libc6-dev && apt-get autoremove -y \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --create-home pilot
USER pilot
WORKDIR /home/pilot

# MAVLink (UDP): the ground station on 14550, each vehicle's API link bound on
# 14580+I; zenoh router (TCP) 7447; web view (TCP) 8080 (protocol/ports.py)
EXPOSE 14550/udp 7447/tcp 8080/tcp
ENTRYPOINT ["swarm-sitl"]
CMD ["--help"]
