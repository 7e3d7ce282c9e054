"""`uam animate`: a recorded run rendered to a GIF with the expected frames."""

import numpy as np
import pytest
from PIL import Image

from test_urdf import uam_command as _uam
from uam_tools import animate


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """A 1 s batch run of the nominal helix recorded to MCAP, and its simulation."""
    from uam_core import params
    from uam_core.schedule import Simulation
    from uam_tools.batch_bag import record_batch
    from conftest import CONFIG
    path = tmp_path_factory.mktemp('anim') / 'run.mcap'
    sim = Simulation(params.load(params.config_files(CONFIG, 'nominal', 'stwca')))
    rec = record_batch(sim, path)
    sim.run(1.0)
    rec.close()
    return path, sim


def test_frame_indices_take_the_tick_at_or_before_each_frame_time():
    t = np.arange(1000) * 1e-3  # 0 .. 0.999 s at 1 kHz
    np.testing.assert_array_equal(animate.frame_indices(t, 10.0, 1.0), np.arange(10) * 100)
    np.testing.assert_array_equal(animate.frame_indices(t, 10.0, 2.0), np.arange(5) * 200)
    assert len(animate.frame_indices(t, 25.0, 1.0)) == 25  # 0, 0.04, ..., 0.96
    # slower than the ticks: a tick shown twice, never one from the future
    idx = animate.frame_indices(t, 30.0, 0.01)
    assert len(idx) == 2998 and (np.diff(idx) >= 0).all()
    assert (t[idx] <= t[0] + np.arange(len(idx)) * (0.01 / 30.0) + 1e-12).all()


def test_flight_is_what_the_simulation_flew(recorded):
    path, sim = recorded
    flight = animate.read_flight(path)
    a = sim.trace.arrays()
    np.testing.assert_allclose(flight.t, a['t'], atol=1e-12)
    np.testing.assert_allclose(flight.q, a['q'], atol=1e-9)  # attitude through a quaternion
    np.testing.assert_allclose(flight.ee, a['ee_pos'], atol=1e-12)
    np.testing.assert_allclose(flight.ee_desired, a['kappa_d'][:, :3], atol=1e-12)
    assert flight.label == 'nominal / stwca'
    assert flight.phys.arm.link_length == sim.p['arm.link_length']
    # the drawn end effector (URDF model at the recorded q) is the recorded one
    skel = animate._Skeleton(flight.phys)
    for i in (0, 500, len(flight.t) - 1):
        np.testing.assert_allclose(skel.parts(flight.q[i])['ee'], flight.ee[i], atol=1e-9)


def _frames(path):
    im = Image.open(path)
    out = []
    for k in range(im.n_frames):
        im.seek(k)
        out.append(np.asarray(im.convert('RGB'), dtype=np.int16))
    return out


def test_gif_has_the_expected_frames_and_they_move(recorded, tmp_path):
    path, _ = recorded
    seen = []
    r = animate.render(animate.read_flight(path), tmp_path / 'f.gif', fps=8.0, speed=0.5,
                       progress=lambda k, n: seen.append((k, n)))
    # the tick at or before 15 * 0.5 / 8 s
    assert r.frames == 16 and r.sim_span == pytest.approx(0.937)
    assert seen[-1] == (16, 16) and len(seen) == 16
    frames = _frames(tmp_path / 'f.gif')
    assert len(frames) == 16 and frames[0].shape == (384, 512, 3)
    # every frame differs from the one before (Pillow would merge equal ones), and the
    # vehicle moved: more than the clock's digits changed between first and last
    for a, b in zip(frames, frames[1:]):
        assert np.abs(a - b).sum() > 0
    changed = (np.abs(frames[0] - frames[-1]).sum(axis=2) > 60).sum()
    assert changed > 200


def test_uam_animate_command_and_its_errors(recorded, tmp_path):
    path, _ = recorded
    out = tmp_path / 'sub' / 'flight.gif'
    r = _uam('animate', str(path), '-o', str(out), '--fps', '4', '--speed', '0.5')
    assert r.returncode == 0, r.stderr
    assert f'{out}: 8 frames' in r.stdout and Image.open(out).n_frames == 8
    mp4 = tmp_path / 'flight.mp4'
    r = _uam('animate', str(path), '-o', str(mp4), '--fps', '4')
    if animate.ffmpeg_path() is not None:
        assert r.returncode == 0 and mp4.stat().st_size > 0, r.stderr
    else:
        assert r.returncode == 2 and 'ffmpeg' in r.stderr and '.gif' in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and not mp4.exists()
    not_a_bag = tmp_path / 'x.mcap'
    not_a_bag.write_text('hello')
    for args, msg in (((str(path), '-o', str(tmp_path / 'f.avi')), 'use .gif or .mp4'),
                      ((str(tmp_path / 'none.mcap'), '-o', str(tmp_path / 'f.gif')), 'none.mcap'),
                      ((str(not_a_bag), '-o', str(tmp_path / 'f.gif')), 'x.mcap')):
        r = _uam('animate', *args)
        assert r.returncode == 2, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and msg in r.stderr, r.stderr
    r = _uam('animate', str(path), '-o', str(tmp_path / 'f.gif'), '--fps', '0')
    assert r.returncode == 2 and '--fps' in r.stderr


def test_a_bag_without_the_vehicle_topics_is_refused(tmp_path):
    from uam_tools.bag import BagWriter
    from uam_runtime.wire import Wire
    path = tmp_path / 'clock_only.mcap'
    with BagWriter(path) as w:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        w.write('/clock', Wire().clock(0), 0, 0)
    with pytest.raises(animate.AnimationError, match='no messages on /uam/odom'):
        animate.read_flight(path)
