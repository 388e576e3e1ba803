# swarm-sitl: one image for the ground station and every vehicle.
# Build from the repository root:
#   docker build -f docker/Dockerfile -t swarm-sitl .
# on a machine without Docker Hub, on a Debian base made by docker/debian-base.sh:
#   podman build -f docker/Dockerfile --build-arg BASE=localhost/swarm-sitl-base -t swarm-sitl .
# Run a whole swarm: docker compose -f docker/compose.yaml up (see there).
#
# BASE: any image with Python >= 3.11 as `python3`, its venv module and apt-get
# (Debian or Ubuntu): the official python image, or Debian bookworm's python3.
ARG BASE=docker.io/library/python:3.11-slim

# --- build: the project and its dependencies into a virtual environment -----
FROM ${BASE} AS build
# a C compiler for setup.py's mypyc step (the flight core compiled, about 2.5x
# faster); Python's headers too where the base has none (Debian's python3
# keeps them in python3-dev; the official image ships them)
RUN apt-get update \
    && apt-get install -y --no-install-recommends gcc libc6-dev \
       $(python3 -c 'import os, sysconfig; print("" if os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")) else "python3-dev")') \
    && rm -rf /var/lib/apt/lists/*
RUN python3 -m venv /opt/swarm-sitl
ENV PATH=/opt/swarm-sitl/bin:$PATH \
    PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /src
# the dependencies (and the build's own requirements) first, from
# pyproject.toml alone: a change to the sources rebuilds from the COPY below.
# The secret pip-ca (optional): a CA bundle for pip, for a network whose TLS
# goes through a proxy with its own CA (docker/fly.sh passes the host's bundle)
COPY pyproject.toml ./
RUN --mount=type=secret,id=pip-ca \
    if [ -s /run/secrets/pip-ca ]; then export PIP_CERT=/run/secrets/pip-ca; fi \
    && python -c 'import tomllib; p = tomllib.load(open("pyproject.toml", "rb")); print("\n".join(p["build-system"]["requires"] + p["project"]["dependencies"]))' >/tmp/requirements.txt \
    && pip install --no-cache-dir --upgrade pip \
    && pip install --no-cache-dir -r /tmp/requirements.txt
COPY . ./
# the flight core must come out compiled (setup.py would fall back to pure
# Python, and say so, without a compiler): the build stops unless the installed
# distribution holds compiled modules and they import. mypy (mypyc) was for the
# build only.
RUN pip install --no-cache-dir --no-build-isolation --no-deps . \
    && pip uninstall -y -q mypy && cd / \
    && python -c 'import importlib, importlib.metadata as md; so = [f for f in md.files("swarm-sitl") if f.name.endswith(".so")]; assert so, "the flight core was not compiled"; [importlib.import_module(".".join((*f.parent.parts, f.name.split(".")[0]))) for f in so]; print("compiled:", *sorted(str(f) for f in so))' \
    && pip check && swarm-sitl scenarios

# --- the image: the base and the virtual environment, nothing of the build --
FROM ${BASE}
COPY --from=build /opt/swarm-sitl /opt/swarm-sitl
ENV PATH=/opt/swarm-sitl/bin:$PATH \
    PYTHONUNBUFFERED=1
RUN useradd --create-home pilot \
    && mkdir /home/pilot/runs && chown pilot:pilot /home/pilot/runs
USER pilot
WORKDIR /home/pilot
# results: /home/pilot/runs, owned by pilot (compose.yaml mounts a named volume
# there, which takes that owner)

# MAVLink (UDP): the ground station on 14550, each vehicle's API link bound on
# 14580+I; zenoh router (TCP) 7447; web view (TCP) 8080 (protocol/ports.py)
EXPOSE 14550/udp 7447/tcp 8080/tcp
ENTRYPOINT ["swarm-sitl"]
CMD ["--help"]
