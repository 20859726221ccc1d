# drdmp on a full ROS 2 Jazzy install (Ubuntu 24.04), with the distribution's own ROS packages
# instead of the PyPI wheels the repository's `make` set-up uses.
#
#   docker build -f docker/Dockerfile -t drdmp .        (from the repository root)
#   docker run --rm -it drdmp                            (the main job: drdmp demo)
#   docker run --rm -it drdmp ros2 launch drdmp_ros sim_learning.launch.py
#   docker run --rm -it drdmp ros2 run drdmp_ros learner --ros-args -p method:=cmu -p r:=4
#
# Not built on the project's development machines (no Docker there); see README, "Docker".
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive

# ROS packages from the distribution: rclpy, the message packages, Fast DDS, launch, ros2cli and
# rosbag2 with its MCAP storage; Pinocchio and example-robot-data; the Python libraries.
RUN apt-get update && apt-get install -y --no-install-recommends \
        ros-jazzy-rclpy ros-jazzy-std-msgs ros-jazzy-std-srvs ros-jazzy-sensor-msgs \
        ros-jazzy-trajectory-msgs ros-jazzy-rosgraph-msgs ros-jazzy-rmw-fastrtps-cpp \
        ros-jazzy-launch-ros ros-jazzy-ros2launch ros-jazzy-ros2run ros-jazzy-ros2bag \
        ros-jazzy-rosbag2-storage-mcap \
        ros-jazzy-pinocchio ros-jazzy-example-robot-data \
        python3-pip python3-numpy python3-scipy python3-yaml python3-opencv python3-matplotlib \
        python3-tqdm python3-pytest python3-colcon-common-extensions \
    && rm -rf /var/lib/apt/lists/*

# The MCAP Python library is not packaged by Ubuntu 24.04: from PyPI into the system Python.
RUN pip3 install --no-cache-dir --break-system-packages "mcap>=1.2" "mcap-ros2-support>=0.5"

WORKDIR /opt/drdmp
COPY . /opt/drdmp

# The colcon workspace (its packages are symlinks to the sources, which COPY keeps), and the
# `drdmp` command (no dependencies: they all came from apt above).
RUN source /opt/ros/jazzy/setup.bash \
    && cd ros2_ws && rm -rf build install log \
    && colcon build --event-handlers console_direct- \
    && cd .. && pip3 install --no-cache-dir --break-system-packages --no-deps -e .

RUN printf '%s\n' '#!/bin/bash' 'source /opt/ros/jazzy/setup.bash' \
        'source /opt/drdmp/ros2_ws/install/setup.bash' 'exec "$@"' > /entrypoint.sh \
    && chmod +x /entrypoint.sh
ENV RMW_IMPLEMENTATION=rmw_fastrtps_cpp ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
ENTRYPOINT ["/entrypoint.sh"]
CMD ["drdmp", "demo"]
