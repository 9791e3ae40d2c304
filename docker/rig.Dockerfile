# arm64 rig image for the Raspberry Pi 4B: ROS 2 Jazzy from the official image (rclpy and the
# message packages come from ROS itself: the PyPI ROS wheels are x86_64 only), the project's
# pins where they apply, and torch 2.11.0 (see docs/hardware.md): the Pi 4's Cortex-A72 hit
# "Illegal instruction" in torch 2.0, 2.4.0, 2.6.0 (torch.jit.script) and 2.10.0 (import);
# 2.11 is fixed, and the balance node only needs torch.jit.load.
#   docker buildx build --platform linux/arm64 -f docker/rig.Dockerfile -t doggo-rig .
#   docker run --rm --privileged --network host \
#     --device /dev/i2c-1 -v /dev:/dev -v /run/udev:/run/udev:ro doggo-rig
# The one-time tools run in the same image (any command after the image name), e.g.
#   docker run --rm -it --privileged -v /dev:/dev -v "$PWD":/data doggo-rig \
#     ros2 run doggo_hw calibrate_imu --bus 1 --output /data/imu_calibration.yaml
# (likewise level_imu and odrive_setup; --help lists each one's flags).
FROM ros:jazzy-ros-base
ENV DEBIAN_FRONTEND=noninteractive PYTHONUNBUFFERED=1
# Debian packages are not version-pinned (hadolint DL3008): the base image follows Ubuntu
# 24.04's updates and the archive drops superseded versions, so a pin would break the build.
# hadolint ignore=DL3008
RUN apt-get update && apt-get install -y --no-install-recommends \
      python3-venv python3-pip libusb-1.0-0 libusb-1.0-0-dev i2c-tools \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /doggo
# The nodes run in this venv. --system-site-packages keeps ROS's Python packages (rclpy, the
# messages, launch) visible; everything else they import is installed into it.
# torch comes from PyTorch's CPU-only index: from PyPI, torch 2.11.0 on Linux aarch64 is the
# CUDA 13 build and pulls the nvidia-* CUDA wheels (gigabytes the Pi cannot use). PyTorch's
# install selector (pytorch.org/get-started/locally: Linux, Pip, CPU) gives
# `pip3 install torch --index-url https://download.pytorch.org/whl/cpu`. That index holds only
# CPU builds, for aarch64 as torch-X+cpu-cp3NN-cp3NN-manylinux_2_28_aarch64.whl (`==2.11.0`
# matches the +cpu local version), and mirrors torch's dependencies. A layer of its own, so
# that changing another pin does not download torch again.
RUN python3 -m venv --system-site-packages /opt/doggo-venv \
    && /opt/doggo-venv/bin/pip install --no-cache-dir \
      --index-url https://download.pytorch.org/whl/cpu \
      torch==2.11.0
# Pins shared with requirements.lock (tests/test_docker_pins.py keeps them in step). colcon is
# installed into the venv (not Debian's, which runs under /usr/bin/python3): the build below
# runs the venv's colcon, so the entry points start the venv's interpreter
# (tests/test_docker_images.py). setuptools < 80 for colcon --symlink-install. Not merged
# with the RUN above (hadolint DL3059): torch keeps its own layer.
# hadolint ignore=DL3059
RUN /opt/doggo-venv/bin/pip install --no-cache-dir \
      numpy==2.4.6 \
      pyyaml==6.0.3 \
      smbus2==0.6.1 \
      pyserial==3.5 \
      imufusion==1.3.3 \
      odrive==0.5.4 \
      rosbags==0.11.9 \
      setuptools==79.0.1 \
      colcon-core==0.21.3 \
      colcon-ros==0.5.0 \
      colcon-python-setup-py==0.2.9 \
      colcon-common-extensions==0.3.0
COPY docker/build_workspace.sh /doggo/docker/build_workspace.sh
COPY ros2_ws/src /doggo/ros2_ws/src
RUN . /opt/ros/jazzy/setup.sh \
    && /doggo/docker/build_workspace.sh /opt/doggo-venv /doggo/ros2_ws
COPY docker/rig_entrypoint.sh /rig_entrypoint.sh
ENTRYPOINT ["/rig_entrypoint.sh"]
CMD ["rig"]
