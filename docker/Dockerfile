# RL-SCT on the official ROS 2 Jazzy image: ros2 launch, ros2 bag and RViz come with it.
FROM ros:jazzy

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-venv libosmesa6 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /rl_sct
COPY requirements.txt constraints.txt ./
# The image brings rclpy and the ROS build tools itself; install only the non-ROS pins, into a
# venv that sees the system packages (rclpy, message packages).
RUN python3 -m venv --system-site-packages /opt/rl_sct_venv \
    && grep -v -E '^(ros-jazzy-|lark-parser|catkin_pkg|colcon-common-extensions)' requirements.txt > /tmp/req.txt \
    && /opt/rl_sct_venv/bin/pip install --no-cache-dir -r /tmp/req.txt
ENV PATH=/opt/rl_sct_venv/bin:$PATH

COPY ros2_ws/src ros2_ws/src
RUN . /opt/ros/jazzy/setup.sh && cd ros2_ws && colcon build --symlink-install

ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
RUN echo 'source /opt/ros/jazzy/setup.bash && source /rl_sct/ros2_ws/install/setup.bash' >> /root/.bashrc
CMD ["bash"]
