# TLI on Ubuntu 24.04 with apt ROS 2 Jazzy (Python 3.12): the same packages, built with colcon.
#   docker build -f docker/Dockerfile -t tli .
#   docker run --rm tli make test
# (Not exercised on the development machines, which have no Docker engine.)
FROM ros:jazzy-ros-base

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-venv python3-pip python3-colcon-common-extensions build-essential cmake git \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /tli
COPY . /tli
SHELL ["/bin/bash", "-c"]
# scripts/setup_env.sh sees the sourced Jazzy and makes a venv on top of it.
RUN source /opt/ros/jazzy/setup.bash && bash scripts/setup_env.sh
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
ENTRYPOINT ["/bin/bash", "-c", "source /opt/ros/jazzy/setup.bash && exec \"$@\"", "--"]
CMD ["make", "test"]
