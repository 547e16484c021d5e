# TLI on Ubuntu 24.04 with apt ROS 2 Jazzy (Python 3.12): the same packages, built with colcon.
#   docker build -f docker/Dockerfile -t tli .
#   docker run --rm tli make test
#   docker run -d --name tli-graph tli tli_graph --scenario feature_adaptation
#   docker inspect --format '{{.State.Health.Status}}' tli-graph     # healthy once ready
# (Not exercised on the development machines, which have no Docker engine.)
FROM ros:jazzy-ros-base

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-venv python3-pip python3-colcon-common-extensions build-essential cmake git \
    && rm -rf /var/lib/apt/lists/*

# An unprivileged user owns the project (the base image's 'ubuntu' keeps uid 1000).
RUN useradd --create-home --shell /bin/bash tli
WORKDIR /tli
# .dockerignore keeps the host's .venv, colcon outputs and run outputs out of the image
COPY --chown=tli:tli . /tli
USER tli
SHELL ["/bin/bash", "-c"]
# scripts/setup_env.sh sees the sourced Jazzy and makes a venv on top of it.
RUN source /opt/ros/jazzy/setup.bash && bash scripts/setup_env.sh
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# ros2 launch stops its nodes on SIGINT only (no SIGTERM handler: they would be orphaned);
# tli_graph and every node stop on either. `docker stop -t 30` leaves time for a snapshot.
STOPSIGNAL SIGINT
# Healthy when the graph's episode path has matched (sim, perception and memory answer their
# ~/ready handshake); a container running `make test` has no graph and reports unhealthy.
HEALTHCHECK --interval=30s --timeout=20s --start-period=60s --retries=3 \
    CMD ["/bin/bash", "-c", "source /opt/ros/jazzy/setup.bash && source scripts/env.sh && tli_health --timeout 15"]
ENTRYPOINT ["/bin/bash", "-c", "source /opt/ros/jazzy/setup.bash && source /tli/scripts/env.sh && exec \"$@\"", "--"]
CMD ["make", "test"]
