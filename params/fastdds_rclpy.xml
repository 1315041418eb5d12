<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS 2.14 (ROS 2 Jazzy, rmw_fastrtps_cpp) profile for the rclpy side of
  edge_servo: Python test/tool processes run from the venv made by
  scripts/setup-python.sh. scripts/ros-env.sh points FASTRTPS_DEFAULT_PROFILES_FILE
  here unless the caller already set it.

  What it does:
  * Replaces the builtin transports (UDPv4 + shared memory) with one UDPv4
    transport whose socket buffers are 4 MiB (4194304 bytes), so that a
    640x480 mono8 Image (307 KB, about 5 UDP fragments at 64 KB) in a burst
    does not overflow the kernel's default 208 KiB receive buffer.
  * Shared memory is deliberately OFF: the Rust side (ros2-client / RustDDS)
    only speaks UDP, so SHM would not be used towards it anyway, and with SHM
    off Python-to-Python traffic takes the same UDP path as Python-to-Rust
    (what the tests are meant to exercise). It also avoids stale
    /dev/shm/fastrtps_* segments left behind by killed test processes.

  Schema: <venv>/share/fastRTPS_profiles.xsd shipped by the ros-fastrtps 2.14.5
  wheel; this file validates against it (xmllint -schema). Note the names:
  the transport descriptor takes sendBufferSize / receiveBufferSize, the
  participant <rtps> takes sendSocketBufferSize / listenSocketBufferSize. The
  participant-level pair is only copied into the *builtin* transports that
  Fast DDS creates itself, so with useBuiltinTransports=false the descriptor
  values are the ones that count; both are set so the intent is explicit.

  The kernel caps SO_RCVBUF/SO_SNDBUF at net.core.rmem_max / wmem_max
  (4194304 on the dev/CI machine); raise those with sysctl on a host where
  they are lower, or the request is silently clamped.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
    <transport_descriptors>
        <transport_descriptor>
            <transport_id>edge_servo_udpv4_4mib</transport_id>
            <type>UDPv4</type>
            <sendBufferSize>4194304</sendBufferSize>
            <receiveBufferSize>4194304</receiveBufferSize>
        </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="edge_servo_rclpy_participant" is_default_profile="true">
        <rtps>
            <sendSocketBufferSize>4194304</sendSocketBufferSize>
            <listenSocketBufferSize>4194304</listenSocketBufferSize>
            <userTransports>
                <transport_id>edge_servo_udpv4_4mib</transport_id>
            </userTransports>
            <useBuiltinTransports>false</useBuiltinTransports>
        </rtps>
    </participant>
</profiles>
