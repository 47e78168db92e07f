"""
``live``: the Foxglove WebSocket server carries the simulator's topics.

A simulator runs on its own domain with ``live``; a minimal WebSocket client (the standard
library's sockets, speaking the Foxglove WebSocket protocol as Foxglove does) connects, reads
the advertised channels (``/tf`` among them, with its tf2_msgs schema), subscribes to
``/joint_states`` and ``/robot_description`` and receives their messages: CDR bytes that decode
to a JointState with the model's joints, and the latched URDF although it went out before the
client connected. Without foxglove-sdk,
``live`` says how to install it in one line and exits 2.
"""

import base64
import json
import os
import pathlib
import re
import socket
import struct
import subprocess
import sys
import time

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import nodes_support as ns  # noqa: E402,I100

LIVE_DOMAIN = 94


class FoxgloveClient:
    """Just enough of a WebSocket client for the Foxglove protocol (text and binary frames)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(('127.0.0.1', port), timeout=20)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((
            f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
            f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n'
            'Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n').encode())
        head = b''
        while b'\r\n\r\n' not in head:
            head += self.sock.recv(1)
        assert head.startswith(b'HTTP/1.1 101'), head

    def _read(self, n: int) -> bytes:
        data = b''
        while len(data) < n:
            chunk = self.sock.recv(n - len(data))
            assert chunk, 'the server closed the connection'
            data += chunk
        return data

    def receive(self) -> tuple[int, bytes]:
        """Return (opcode, payload) of the next data frame (1 text, 2 binary)."""
        payload, opcode = b'', None
        while True:
            b0, b1 = self._read(2)
            length = b1 & 0x7f
            if length == 126:
                length = struct.unpack('>H', self._read(2))[0]
            elif length == 127:
                length = struct.unpack('>Q', self._read(8))[0]
            data = self._read(length)
            if b0 & 0x0f in (9, 10):            # ping, pong
                continue
            opcode = opcode or b0 & 0x0f
            payload += data
            if b0 & 0x80:
                return opcode, payload

    def send_json(self, value) -> None:
        data = json.dumps(value).encode()
        mask = os.urandom(4)
        header = bytes([0x81])
        if len(data) < 126:
            header += bytes([0x80 | len(data)])
        else:
            header += bytes([0x80 | 126]) + struct.pack('>H', len(data))
        self.sock.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def close(self) -> None:
        self.sock.close()


@pytest.mark.dds
@pytest.mark.slow
def test_live_advertises_the_sims_topics_as_ros2msg_and_forwards_them(tmp_path):
    pytest.importorskip('foxglove')
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    env = ns.ros_env(LIVE_DOMAIN)
    sim_log = open(tmp_path / 'sim.log', 'w')
    sim = subprocess.Popen(ns.executable('quad_bg_sim', 'sim') + ns.params(model='quad'),
                           env=env, stdout=sim_log, stderr=subprocess.STDOUT)
    live = subprocess.Popen(ns.executable('quad_msgs_tools', 'live') + [
        '--port', '0', '--discovery-period', '0.2'], env=env, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    client = None
    try:
        line = live.stdout.readline()
        port = int(re.search(r'ws://127\.0\.0\.1:(\d+)', line).group(1))
        client = FoxgloveClient(port)
        channels: dict[str, dict] = {}
        end = time.monotonic() + 90
        info = None
        while not {'/joint_states', '/odom', '/robot_description', '/tf'} <= set(channels):
            assert time.monotonic() < end, sorted(channels)
            opcode, payload = client.receive()
            if opcode != 1:
                continue
            message = json.loads(payload)
            if message['op'] == 'serverInfo':
                info = message
            elif message['op'] == 'advertise':
                channels.update({c['topic']: c for c in message['channels']})
        assert info is not None
        for topic, type_name in (('/joint_states', 'sensor_msgs/msg/JointState'),
                                 ('/odom', 'nav_msgs/msg/Odometry'),
                                 ('/tf', 'tf2_msgs/msg/TFMessage')):
            channel = channels[topic]
            assert (channel['encoding'], channel['schemaName'], channel['schemaEncoding']) == (
                'cdr', type_name, 'ros2msg')
        assert re.search(r'^std_msgs/Header header', channels['/joint_states']['schema'], re.M)
        assert 'float64[] position' in channels['/joint_states']['schema']
        wanted = {channels['/joint_states']['id']: ('/joint_states', JointState),
                  channels['/robot_description']['id']: ('/robot_description', String)}
        client.send_json({'op': 'subscribe', 'subscriptions': [
            {'id': k, 'channelId': cid} for k, cid in enumerate(wanted)]})
        received: dict[str, object] = {}
        while len(received) < 2:
            assert time.monotonic() < end, sorted(received)
            opcode, payload = client.receive()
            if opcode != 2 or payload[0] != 1:         # 1: message data
                continue
            subscription, _log_time = struct.unpack('<IQ', payload[1:13])
            topic, cls = wanted[list(wanted)[subscription]]
            received[topic] = deserialize_message(payload[13:], cls)
        joints = received['/joint_states']
        assert len(joints.name) == 8 and joints.name[0] == 'front_left_link1'
        assert '<robot' in received['/robot_description'].data
    finally:
        if client is not None:
            client.close()
        for proc in (live, sim):
            if proc.poll() is None:
                proc.send_signal(2)
        out, err = live.communicate(timeout=30)
        sim.wait(30)
        sim_log.close()
    assert live.returncode == 0, err
    assert 'Traceback' not in err


def test_without_foxglove_sdk_live_says_how_to_install_it(tmp_path):
    # A foxglove module that fails to import stands in for the missing package.
    (tmp_path / 'foxglove.py').write_text("raise ImportError('no foxglove here')\n")
    env = ns.ros_env(LIVE_DOMAIN)
    env['PYTHONPATH'] = os.pathsep.join([str(tmp_path), env['PYTHONPATH']])
    result = subprocess.run(ns.executable('quad_msgs_tools', 'live'), env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr == ('live: error: the Foxglove server needs the foxglove-sdk package: '
                             'pip install foxglove-sdk==0.30.3\n')


def test_a_bad_port_is_one_line():
    result = subprocess.run(ns.executable('quad_msgs_tools', 'live') + ['--port', '70000'],
                            env=ns.ros_env(LIVE_DOMAIN), capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2 and result.stderr.count('\n') == 1
    assert '--port must be 0 to 65535' in result.stderr
