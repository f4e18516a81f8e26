"""The DDS set-up every participant of the loop uses: Fast DDS over UDP on loopback."""
from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

#: Fast DDS participant profile: UDP on 127.0.0.1 only, discovery by unicast to the local
#: ports (what rmw_fastrtps's LOCALHOST range sets up, without its shared-memory transport).
LOOPBACK_UDP_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>rotpend_loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="rotpend_loopback_udp" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>rotpend_loopback_udp</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""


def _loopback_profile_file() -> Path:
    """LOOPBACK_UDP_PROFILE as a file (written once per content, atomically)."""
    digest = hashlib.sha256(LOOPBACK_UDP_PROFILE.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f'rotpend_ros_fastdds_loopback_udp_{digest}.xml'
    if not path.exists():
        partial = path.with_suffix(f'.{os.getpid()}.tmp')
        partial.write_text(LOOPBACK_UDP_PROFILE, encoding='utf-8')
        os.replace(partial, path)
    return path


def default_to_udp() -> None:
    """Fast DDS over UDP on loopback unless the user chose (``FASTDDS_BUILTIN_TRANSPORTS``).

    rclpy calls rcl_publish holding the GIL, and Fast DDS's shared-memory transport blocks a
    publish for its 1 s port health check when a peer process has died or hangs: driver_node's
    I/O thread sat 1.0 s in joint_states' publish (a stack dump on a 0.3 s stall) in 3 of 40
    controller SIGKILL/SIGSTOP injections, and in CI controller_node's motor_command stopped
    for exactly 1.000 s after the excite processes exited.  Every node of the loop therefore
    talks UDP (all peers still reach it); the bench's bare-rclpy baseline does the same, so
    its ratios compare like with like.

    ``FASTDDS_BUILTIN_TRANSPORTS`` alone is not enough with ``ROS_AUTOMATIC_DISCOVERY_RANGE=
    LOCALHOST`` (what the tools and tests use): rmw_fastrtps then replaces the built-in
    transports with its own shared memory + UDP.  So that range becomes the same localhost-only
    set-up from :data:`LOOPBACK_UDP_PROFILE` (range SYSTEM_DEFAULT, so rmw takes the profile
    as it is), unless the user gave a profile file or static peers.  Measured: the same 40
    injections, 0 late, the longest I/O stall 19 ms.  Call before ``rclpy.init``.
    """
    os.environ.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
    env = os.environ
    if (env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'
            and env.get('FASTDDS_BUILTIN_TRANSPORTS') == 'UDPv4'
            and env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') == 'rmw_fastrtps_cpp'
            and not env.get('FASTRTPS_DEFAULT_PROFILES_FILE')
            and not env.get('FASTDDS_DEFAULT_PROFILES_FILE')
            and not env.get('ROS_STATIC_PEERS')):
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(_loopback_profile_file())
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
