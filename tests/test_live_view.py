"""Tests of the live view (issue 10, item 3): `uam run --view` on a Foxglove server.

The live view (issue 10, item 3): `uam run --view` serves the run on a Foxglove
WebSocket server on 127.0.0.1; a client speaking the Foxglove protocol subscribes to /tf and
receives the vehicle's transforms while the run goes on. The composed graph's bag carries
/tf, /tf_static and /robot_description too (through the record stream).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import re
import signal
import struct
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

import uam_fork

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

ROOT = Path(__file__).resolve().parents[1]


async def _tf_messages(url: str, want: int) -> tuple[list[str], list[tuple[int, bytes]]]:
    import websockets
    async with websockets.connect(url, subprotocols=['foxglove.sdk.v1',
                                                     'foxglove.websocket.v1'],
                                  max_size=None, open_timeout=20) as ws:
        assert ws.subprotocol in ('foxglove.sdk.v1', 'foxglove.websocket.v1')
        topics, got = [], []
        while len(got) < want:
            m = await asyncio.wait_for(ws.recv(), 20)
            if isinstance(m, str):
                op = json.loads(m)
                if op.get('op') == 'advertise':
                    channels = {c['topic']: c for c in op['channels']}
                    topics += list(channels)
                    if '/tf' in channels:
                        tf = channels['/tf']
                        assert tf['encoding'] == 'cdr' and tf['schemaName'] == \
                            'tf2_msgs/msg/TFMessage'
                        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                            {'id': 7, 'channelId': tf['id']}]}))
            else:
                opcode, sub, log_time = struct.unpack_from('<BIQ', m)
                assert opcode == 1 and sub == 7
                got.append((log_time, bytes(m[13:])))
        return topics, got


@contextlib.contextmanager
def _serving(argv, domain, err: Path):
    """Run a uam command with --view in its own session and yield it with its ws:// URL.

    `argv` (a uam command with --view) in a session of its own; yields (process, the
    ws:// URL it printed on stderr); ends it with SIGINT (SIGKILL if it hangs).
    """
    with open(err, 'w') as stderr:
        proc = subprocess.Popen(argv, env=dict(os.environ, ROS_DOMAIN_ID=str(domain)),
                                stdout=subprocess.DEVNULL, stderr=stderr, text=True,
                                start_new_session=True)
    try:
        deadline, url = time.monotonic() + 60, None
        while url is None and time.monotonic() < deadline and proc.poll() is None:
            found = re.search(r'live view at (ws://[^ ]+)', err.read_text())
            url = found.group(1) if found else None
            time.sleep(0.1)
        assert url, err.read_text()
        yield proc, url
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


@pytest.fixture
def viewed_run(tmp_path, domain):
    bag = tmp_path / 'view.mcap'
    argv = [str(ROOT / '.venv' / 'bin' / 'uam'), 'run', '--view', '--view-port', '0',
            '--duration', '60', '--no-progress', '--record', str(bag),
            '--out', str(tmp_path / 'view.csv')]
    with _serving(argv, domain, tmp_path / 'stderr.txt') as (uam, url):
        yield url, bag, uam


def test_a_foxglove_client_gets_tf_while_the_run_goes_on(viewed_run):
    from uam_tools.bag import deserialize
    url, bag, uam = viewed_run
    assert url.startswith('ws://127.0.0.1:')  # loopback only, unless --view-host says
    topics, got = asyncio.run(_tf_messages(url, 50))
    assert uam.poll() is None  # received during the run
    assert {'/tf', '/tf_static', '/robot_description', '/uam/odom'} <= set(topics)
    stamps = [t for t, _ in got]
    assert stamps == sorted(stamps) and stamps[-1] > stamps[0]
    # the plant's (the CLIK sends world -> end_effector_desired in a message of its own)
    msgs = [deserialize('tf2_msgs/msg/TFMessage', data) for _, data in got]
    frames = [[(x.header.frame_id, x.child_frame_id) for x in m.transforms] for m in msgs]
    assert [('world', 'end_effector_desired')] in frames
    assert [f for f in frames if f[0] == ('world', 'base_link')][-1] == [
        ('world', 'base_link'), ('base_link', 'link1'), ('link1', 'link2')]


def test_a_composed_bag_holds_tf_that_follows_the_odometry(tmp_path, domain):
    from uam_tools import bag, graph
    path = tmp_path / 'tf.mcap'
    r = graph.run_graph(ROOT / 'config', 'nominal', 'stwca', duration=0.5, progress=False,
                        domain_id=domain, json_out=None, record=path)
    assert r['status'] == 'ok'
    by_t: dict[int, dict] = {}
    for topic, msgtype, t, data in bag.read_messages(path, ['/tf', '/uam/odom']):
        msg = bag.deserialize(msgtype, data)
        if topic == '/uam/odom' or msg.transforms[0].child_frame_id == 'base_link':
            by_t.setdefault(t, {})[topic] = msg  # (the plant's /tf, not the CLIK's)
    assert len(by_t) == 500
    with_tf = {t: m for t, m in by_t.items() if '/tf' in m}
    assert sorted(with_tf) == sorted(by_t)[::10]  # 100 Hz: every 10th tick
    for t, m in with_tf.items():
        base = m['/tf'].transforms[0]
        p, o = m['/uam/odom'].pose.pose.position, m['/uam/odom'].pose.pose.orientation
        assert base.header.stamp.sec * 10**9 + base.header.stamp.nanosec == t
        tr, rot = base.transform.translation, base.transform.rotation
        assert np.array_equal([tr.x, tr.y, tr.z, rot.x, rot.y, rot.z, rot.w],
                              [p.x, p.y, p.z, o.x, o.y, o.z, o.w])
    report = bag.check(path)
    assert report.messages['/tf_static'] == 1 and report.messages['/robot_description'] == 1


def test_view_needs_the_recorder(tmp_path):
    out = uam_fork.run(['run', '--view', '--no-record'], timeout=60)  # a child of its server
    assert out.returncode == 2 and 'drop --no-record' in out.stderr
    bad = uam_fork.run(['run', '--view', '--view-port', '70000'], timeout=60)
    assert bad.returncode == 2 and 'a port is 0 to 65535' in bad.stderr


def test_a_busy_view_port_is_refused_before_anything_starts(tmp_path):
    """A port another program listens on: one line, exit 2, no bag, no node started."""
    import socket
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen()
        port = busy.getsockname()[1]
        bag = tmp_path / 'vp.mcap'
        out = uam_fork.run(['run', '--view', '--view-port', str(port), '--duration', '1',
                            '--record', str(bag)], cwd=tmp_path, timeout=60)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1, out.stderr
    assert f'--view-port {port}: cannot listen on 127.0.0.1:{port}' in lines[0], lines[0]
    assert list(tmp_path.iterdir()) == []  # no bag, no time series


def test_replay_streams_a_graph_bag_to_the_view_tf_included(tmp_path, domain):
    """`uam replay --view` serves the bag's topics, /tf included, as they are replayed.

    `uam replay --view`: the bag's topics on a Foxglove server as they are replayed;
    /tf is streamed, and goes out on DDS only where tf2_msgs is installed.
    """
    from uam_tools import graph
    path = tmp_path / 'run.mcap'
    graph.run_graph(ROOT / 'config', 'nominal', 'stwca', duration=2.0, progress=False,
                    domain_id=domain, json_out=None, record=path)
    err = tmp_path / 'replay.txt'
    argv = [str(ROOT / '.venv' / 'bin' / 'uam'), 'replay', str(path), '--rate', '0.1',
            '--wait', '0', '--view', '--view-port', '0']
    with _serving(argv, domain, err) as (rep, url):
        topics, got = asyncio.run(_tf_messages(url, 20))
        assert rep.poll() is None and '/tf' in topics
        # where scripts/build_tf2_msgs.py built tf2_msgs (setup.sh), /tf goes out on DDS too
        from uam_runtime.visual import tf_message_class
        assert ('tf2_msgs/msg/TFMessage is not installed here: not published' in
                err.read_text()) == (tf_message_class() is None)
