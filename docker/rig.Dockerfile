# arm64 rig image for the Raspberry Pi 4B: ROS 2 Jazzy from the official image (rclpy and the
# message packages come from ROS itself: the PyPI ROS wheels are x86_64 only), the project's
# pins where they apply, and torch 2.11.0 (see README "Rig"): the Pi 4's Cortex-A72 hit
# "Illegal instruction" in torch 2.0, 2.4.0, 2.6.0 (torch.jit.script) and 2.10.0 (import);
# 2.11 is fixed, and the balance node only needs torch.jit.load.
#   docker buildx build --platform linux/arm64 -f docker/rig.Dockerfile -t doggo-rig .
#   docker run --rm --privileged --network host \
#     --device /dev/i2c-1 -v /dev:/dev -v /run/udev:/run/udev:ro doggo-rig
FROM ros:jazzy-ros-base
ENV DEBIAN_FRONTEND=noninteractive PYTHONUNBUFFERED=1 PIP_BREAK_SYSTEM_PACKAGES=1
RUN apt-get update && apt-get install -y --no-install-recommends \
      python3-venv python3-pip libusb-1.0-0 libusb-1.0-0-dev i2c-tools \
      python3-colcon-common-extensions \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /doggo
RUN python3 -m venv --system-site-packages /opt/doggo-venv
# Pins shared with requirements.lock (tests/test_docker_pins.py keeps them in step).
RUN /opt/doggo-venv/bin/pip install --no-cache-dir \
      torch==2.11.0 \
      numpy==2.4.6 \
      pyyaml==6.0.3 \
      smbus2==0.6.1 \
      pyserial==3.5 \
      imufusion==1.3.3 \
      odrive==0.5.4 \
      rosbags==0.11.9
COPY ros2_ws/src /doggo/ros2_ws/src
RUN . /opt/ros/jazzy/setup.sh && . /opt/doggo-venv/bin/activate \
    && cd /doggo/ros2_ws && colcon build --symlink-install \
         --packages-select doggo_policy doggo_hw bench_driver
COPY docker/rig_entrypoint.sh /rig_entrypoint.sh
ENTRYPOINT ["/rig_entrypoint.sh"]
CMD ["rig"]
