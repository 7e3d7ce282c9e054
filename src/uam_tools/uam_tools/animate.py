"""`uam animate`: a recorded flight as a 3D animation (GIF, or MP4 with ffmpeg).

From a bag (graph or batch: the same topics) it draws, at each frame, the vehicle as the
robot description has it (uam_core.urdf through the Pinocchio model built from it): the
UAV body and its four rotor arms and rotors, the two links and the end effector, at the
recorded base pose (/uam/odom) and joint angles (/uam/joint_states); the whole desired
end-effector path (/uam/ee_desired), the actual one (/uam/ee_pose) up to the frame's time,
and the sim time. Frames are taken every ``speed / fps`` seconds of sim time (the nearest
recorded tick at or before), so a 30 s run at 20 fps and speed 1 is 600 frames whatever
the control rate. The geometry comes from the parameters the bag recorded (its
``uam_run`` metadata), else from a config folder's uam.yaml.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from uam_core.kinematics import euler_zyx
from uam_core.model import UamModel
from uam_core.physical import PhysicalParams
from uam_core import urdf

from uam_runtime import cdr
from uam_runtime import topics

from . import bag

TOPICS = (topics.TOPIC_ODOM, topics.TOPIC_JOINTS, topics.TOPIC_EE_POSE, topics.TOPIC_EE_DESIRED)
FORMATS = ('.gif', '.mp4')


class AnimationError(Exception):
    """Bad input to an animation: one line naming the file or option."""


@dataclass
class Flight:
    """What an animation draws, one row per recorded tick common to the four topics."""

    t: np.ndarray  # N, s of sim time
    q: np.ndarray  # N x 8 generalized coordinates [x y z psi theta phi q1 q2]
    ee: np.ndarray  # N x 3 actual end-effector position, m (world)
    ee_desired: np.ndarray  # N x 3 desired end-effector position, m (world)
    phys: PhysicalParams
    label: str  # scenario / controller


@dataclass
class Rendered:
    """What :func:`render` wrote: the file, its frames and the sim time they span [s]."""

    path: Path
    frames: int
    sim_span: float  # s of sim time the frames cover


def _decode_odom(data: bytes):
    ns, pose, _ = cdr.read_odometry(data)
    phi, theta, psi = euler_zyx(topics.rotation_from_quat(*pose[3:7]))
    return ns, (pose[0], pose[1], pose[2], psi, theta, phi)


def _decode_joints(data: bytes):
    ns, names, position, _, _ = cdr.read_joint_state(data)
    if tuple(names) != tuple(topics.JOINTS) or len(position) != len(topics.JOINTS):
        raise ValueError(f'joints {list(names)} with {len(position)} positions, expected '
                         f'{topics.JOINTS}')
    return ns, tuple(position)


def _decode_pose(data: bytes):
    ns, pose = cdr.read_pose_stamped(data)
    return ns, tuple(pose[:3])


_DECODE = {topics.TOPIC_ODOM: _decode_odom, topics.TOPIC_JOINTS: _decode_joints,
           topics.TOPIC_EE_POSE: _decode_pose, topics.TOPIC_EE_DESIRED: _decode_pose}


def _messages(path: Path, summary: dict, warn):
    recover = not summary['summary_present']
    if recover and warn is not None:
        warn(f'{path}: {summary.get("error") or "incomplete file"}; animating what it holds')
    try:
        with bag.BagReader(path, recover=recover) as reader:
            return list(reader.chunk_messages(TOPICS))
    except bag.BagError as exc:
        if recover:
            raise
        if warn is not None:
            warn(f'{exc}; animating the messages that can be recovered')
        with bag.BagReader(path, recover=True) as reader:
            return list(reader.messages(TOPICS))


def read_flight(path, fallback_phys: Optional[Callable[[], PhysicalParams]] = None,
                warn: Optional[Callable[[str], None]] = None) -> Flight:
    """Return the flight a bag recorded.

    :param path: an MCAP file of a uam run.
    :param fallback_phys: called for the physical parameters when the bag does not record
        them.
    :param warn: called with one line for a damaged or cut-short file (what it still holds
        is used).
    :return: a :class:`Flight`.
    :raises AnimationError: one line naming the file, for a file that is not a readable bag,
        lacks one of the four topics, has a topic of another type or a malformed message, or
        whose parameters are missing with no fallback.
    """
    path = Path(path)
    try:
        summary = bag.info(path)
        messages = _messages(path, summary, warn)
    except bag.BagError as exc:
        raise AnimationError(str(exc)) from None
    series = {topic: {} for topic in TOPICS}
    for topic, msgtype, _, data in messages:
        if msgtype != topics.TOPICS[topic]:
            raise AnimationError(f'{path}: {topic} is {msgtype}, expected {topics.TOPICS[topic]}')
        try:
            ns, values = _DECODE[topic](data)
        except ValueError as exc:
            raise AnimationError(f'{path}: {topic}: malformed message: {exc}') from None
        series[topic][ns] = values
    missing = [topic for topic in TOPICS if not series[topic]]
    if missing:
        raise AnimationError(f'{path}: no messages on {", ".join(missing)} (not a uam run, '
                             f'or recorded without these topics)')
    stamps = sorted(set.intersection(*(set(s) for s in series.values())))
    if not stamps:
        raise AnimationError(f'{path}: the topics {", ".join(TOPICS)} share no time stamp')
    odom, joints = series[topics.TOPIC_ODOM], series[topics.TOPIC_JOINTS]
    q = np.array([odom[ns] + joints[ns] for ns in stamps])
    ee = np.array([series[topics.TOPIC_EE_POSE][ns] for ns in stamps])
    des = np.array([series[topics.TOPIC_EE_DESIRED][ns] for ns in stamps])
    if not (np.isfinite(q).all() and np.isfinite(ee).all() and np.isfinite(des).all()):
        raise AnimationError(f'{path}: non-finite pose or joint angle')
    meta = summary['metadata'].get('uam_run', {})
    return Flight(np.array(stamps, dtype=float) * 1e-9, q, ee, des,
                  _physical(path, meta, fallback_phys),
                  f'{meta.get("scenario", path.stem)} / {meta.get("controller", "?")}')


def flight_of_run(run) -> Flight:
    """Return the flight of a run in memory.

    Its state ``extra['q']`` and parameters ``extra['parameters']``, or else the bag it was
    read from (``extra['path']``).

    :param run: a uam_tools.runs.RunData of `uam batch` or `uam paper`.
    :return: a :class:`Flight`.
    :raises AnimationError: the run has neither (one line naming the run).
    """
    label = f'{run.scenario} / {run.controller}'
    q, p = run.extra.get('q'), run.extra.get('parameters')
    if q is not None and p is not None:
        return Flight(np.asarray(run.t, dtype=float), np.asarray(q, dtype=float),
                      np.asarray(run.ee_pos, dtype=float),
                      np.asarray(run.kappa_d, dtype=float)[:, :3],
                      PhysicalParams.from_params(p), label)
    if run.extra.get('path'):
        return read_flight(run.extra['path'])
    raise AnimationError(f'{label}: no state and no bag to animate it from')


def _physical(path: Path, meta: dict, fallback) -> PhysicalParams:
    try:
        return PhysicalParams.from_params(json.loads(meta['parameters']))
    except (KeyError, TypeError, ValueError):
        if fallback is None:
            raise AnimationError(f'{path}: the bag records no parameters (uam_run metadata); '
                                 f'give --config') from None
        return fallback()


def frame_indices(t: np.ndarray, fps: float, speed: float) -> np.ndarray:
    """Return the recorded tick shown in each frame.

    :param t: the ticks' sim times [s], increasing.
    :param fps: frames per second of video.
    :param speed: sim seconds per video second.
    :return: for frame k at sim time t[0] + k speed / fps (up to t[-1]), the index of the
        last tick at or before it.
    """
    span = float(t[-1] - t[0])
    n = int(math.floor(span * fps / speed + 1e-9)) + 1
    times = t[0] + np.arange(n) * (speed / fps)
    return np.clip(np.searchsorted(t, times + 1e-12, side='right') - 1, 0, len(t) - 1)


class _Skeleton:
    """World positions of the drawn parts at a configuration, from the URDF-built model."""

    def __init__(self, phys: PhysicalParams):
        import pinocchio as pin
        self._pin = pin
        self.model = UamModel(phys)
        self._data = self.model.data()
        m = self.model.pin
        self._ids = {name: m.getFrameId(name) for name in
                     (urdf.BASE_LINK, *urdf.ROTORS, *urdf.LINKS, urdf.END_EFFECTOR)}
        self.rotor_radius = 0.4 * phys.uav.rotor_arm_length
        s = np.linspace(0.0, 2.0 * math.pi, 25)
        self._circle = np.stack((np.cos(s), np.sin(s), np.zeros_like(s)))  # body frame

    def parts(self, q: np.ndarray) -> dict:
        """Return the segments to draw at the coordinates ``q``, in world coordinates.

        :param q: the generalized coordinates (8,) [m, rad].
        :return: {'arms': 4 x 2 x 3 segments, 'rotors': 4 x 3 x 25 circles, 'arm': 4 x 3
            polyline (joint 1, joint 2, end effector... from the base), 'ee': 3}.
        """
        self._pin.framesForwardKinematics(self.model.pin, self._data, q)
        oMf = self._data.oMf
        pos = {name: oMf[i].translation.copy() for name, i in self._ids.items()}
        base = oMf[self._ids[urdf.BASE_LINK]]
        centre = pos[urdf.BASE_LINK]
        rotors = [pos[r][:, None] + base.rotation @ (self._circle * self.rotor_radius)
                  for r in urdf.ROTORS]
        return {'arms': [np.stack((centre, pos[r])) for r in urdf.ROTORS], 'rotors': rotors,
                'arm': np.stack((centre, pos[urdf.LINKS[0]], pos[urdf.LINKS[1]],
                                 pos[urdf.END_EFFECTOR])),
                'ee': pos[urdf.END_EFFECTOR]}


def _limits(flight: Flight, reach: float):
    pts = np.vstack((flight.q[:, :3], flight.ee, flight.ee_desired))
    lo, hi = pts.min(axis=0) - reach, pts.max(axis=0) + reach
    return lo, hi


class _GifSink:
    """Frames to an animated GIF with Pillow, each reduced to a palette as it comes.

    Frames to an animated GIF with Pillow (matplotlib's own dependency), each frame
    reduced to a 256-colour palette as it comes (a 30 s GIF does not hold 600 RGBA images).
    """

    def __init__(self, out: Path, fps: float):
        self.out, self.fps, self.frames = out, fps, []

    def add(self, rgba: np.ndarray) -> None:
        from PIL import Image
        self.frames.append(Image.fromarray(rgba[:, :, :3]).quantize(colors=256))

    def close(self) -> None:
        first, *rest = self.frames
        first.save(self.out, save_all=True, append_images=rest, loop=0,
                   duration=max(1, round(1000.0 / self.fps)))


class _Mp4Sink:
    """Frames to H.264 in an MP4 through an ffmpeg process (raw RGBA on its stdin)."""

    def __init__(self, out: Path, fps: float, ffmpeg: str):
        self.out, self.fps, self.ffmpeg, self.proc = out, fps, ffmpeg, None

    def add(self, rgba: np.ndarray) -> None:
        import subprocess
        if self.proc is None:
            h, w = rgba.shape[:2]
            self.proc = subprocess.Popen(
                [self.ffmpeg, '-loglevel', 'error', '-y', '-f', 'rawvideo', '-pix_fmt', 'rgba',
                 '-s', f'{w}x{h}', '-r', repr(self.fps), '-i', '-', '-vf',
                 'pad=ceil(iw/2)*2:ceil(ih/2)*2', '-vcodec', 'libx264', '-pix_fmt', 'yuv420p',
                 str(self.out)], stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        self.proc.stdin.write(np.ascontiguousarray(rgba).tobytes())

    def close(self) -> None:
        if self.proc is None:
            return
        self.proc.stdin.close()
        err = self.proc.stderr.read().decode(errors='replace').strip()
        if self.proc.wait() != 0:
            last = err.splitlines()[-1] if err else '?'
            raise AnimationError(f'{self.out}: ffmpeg failed: {last}')


def ffmpeg_path() -> Optional[str]:
    """Return the ffmpeg executable that .mp4 needs, or None.

    The ffmpeg executable .mp4 needs (matplotlib's animation.ffmpeg_path setting, looked
    up on PATH), or None.
    """
    import shutil
    import matplotlib
    return shutil.which(matplotlib.rcParams['animation.ffmpeg_path'])


def _sink(out: Path, fps: float):
    suffix = out.suffix.lower()
    if suffix == '.gif':
        return _GifSink(out, fps)
    if suffix == '.mp4':
        ffmpeg = ffmpeg_path()
        if ffmpeg is None:
            raise AnimationError(f'{out}: no ffmpeg found for .mp4; write a .gif instead')
        return _Mp4Sink(out, fps, ffmpeg)
    raise AnimationError(f'{out}: unknown format {out.suffix or "(none)"}: use .gif or .mp4')


def render(flight: Flight, out, fps: float = 20.0, speed: float = 1.0,
           progress: Optional[Callable[[int, int], None]] = None, dpi: int = 80) -> Rendered:
    """Draw `flight` to `out` (.gif with Pillow, .mp4 with ffmpeg).

    The axes, the desired path and the labels are drawn once; each frame redraws only the
    moving parts over that background (matplotlib's blitting), a fraction of a full 3D
    redraw.

    :param flight: what to draw.
    :param out: the output path.
    :param fps: frames per second (> 0).
    :param speed: sim seconds per video second (> 0).
    :param progress: called (frame, frames) as frames are drawn.
    :param dpi: dots per inch of the 6.4 x 4.8 inch frames.
    :return: a :class:`Rendered` (path, frame count, sim time covered).
    :raises AnimationError: for an unknown format, mp4 without ffmpeg, a non-positive fps or
        speed, or an output that cannot be written.
    """
    out = Path(out)
    if not (fps > 0 and speed > 0 and math.isfinite(fps) and math.isfinite(speed)):
        raise AnimationError(f'fps {fps} and speed {speed} must be finite and > 0')
    sink = _sink(out, fps)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    skeleton = _Skeleton(flight.phys)
    idx = frame_indices(flight.t, fps, speed)
    fig = Figure(figsize=(6.4, 4.8), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection='3d')
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.03, top=0.93)
    lo, hi = _limits(flight, flight.phys.uav.rotor_arm_length * 1.5)
    for setter, a, b in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, hi):
        setter(a, b)
    ax.set_box_aspect(hi - lo)  # one metre is one metre on every axis
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    ax.set_title(flight.label, fontsize=10)
    ax.plot(*flight.ee_desired.T, color='tab:blue', lw=1.0, alpha=0.6, label='desired EE path')
    actual, = ax.plot([], [], [], color='tab:green', lw=1.5, label='actual EE path')
    arms = [ax.plot([], [], [], color='0.25', lw=2.0)[0] for _ in urdf.ROTORS]
    rotors = [ax.plot([], [], [], color='tab:red' if i == 0 else '0.2', lw=1.0)[0]
              for i in range(len(urdf.ROTORS))]
    arm, = ax.plot([], [], [], color='tab:orange', lw=2.5, marker='o', ms=3, label='arm')
    tool, = ax.plot([], [], [], color='tab:green', marker='o', ms=6, ls='')
    clock = ax.text2D(0.02, 0.95, '', transform=ax.transAxes, fontsize=10)
    ax.legend(loc='upper right', fontsize=7)
    moving = [actual, *arms, *rotors, arm, tool, clock]
    for artist in moving:
        artist.set_animated(True)  # left out of the full draw: the background
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        for k, i in enumerate(idx.tolist()):
            parts = skeleton.parts(flight.q[i])
            for line, seg in zip(arms, parts['arms']):
                line.set_data_3d(*seg.T)
            for line, ring in zip(rotors, parts['rotors']):
                line.set_data_3d(*ring)
            arm.set_data_3d(*parts['arm'].T)
            tool.set_data_3d(*parts['ee'][:, None])
            actual.set_data_3d(*flight.ee[:i + 1].T)
            clock.set_text(f't = {flight.t[i]:6.2f} s')
            canvas.restore_region(background)
            for artist in moving:
                ax.draw_artist(artist)
            sink.add(np.asarray(canvas.buffer_rgba()))
            if progress is not None:
                progress(k + 1, len(idx))
        sink.close()
    except OSError as exc:
        raise AnimationError(f'{out}: {exc.strerror or exc}') from None
    return Rendered(out, len(idx), float(flight.t[idx[-1]] - flight.t[idx[0]]))


def progress_bar(label: str) -> Callable[[int, int], None]:
    """Return a progress callback drawing `label [#####     ] k/n` on stderr (a terminal only).

    :param label: what is drawn before the bar.
    :return: the callback, called (k, n).
    """
    def show(k: int, n: int) -> None:
        if not sys.stderr.isatty():
            return
        width = 30
        done = int(width * k / max(n, 1))
        sys.stderr.write(f'\r{label} [{"#" * done}{" " * (width - done)}] {k}/{n}')
        if k >= n:
            sys.stderr.write('\n')
        sys.stderr.flush()
    return show


def animate_bag(path, out, fps: float = 20.0, speed: float = 1.0,
                fallback_phys: Optional[Callable[[], PhysicalParams]] = None,
                progress: bool = True) -> Rendered:
    """Read a bag and render it: `uam animate` (see :func:`read_flight`, :func:`render`).

    The output is checked before the bag is read.

    :param path: the bag; ``out`` the GIF or MP4 to write.
    :param fps: frames per second; ``speed`` sim seconds per video second.
    :param fallback_phys: as :func:`read_flight`'s.
    :param progress: a progress bar on a terminal.
    :return: a :class:`Rendered`.
    :raises AnimationError: one line, for anything either refuses.
    """
    out = Path(out)
    _sink(out, fps)  # an unknown format or a missing ffmpeg before any reading
    if out.exists() and out.resolve() == Path(path).resolve():
        raise AnimationError(f'{out}: the output is the bag itself')

    def warn(msg):
        print(f'uam animate: warning: {msg}', file=sys.stderr)
    flight = read_flight(path, fallback_phys, warn)
    return render(flight, out, fps, speed, progress_bar('uam animate') if progress else None)
