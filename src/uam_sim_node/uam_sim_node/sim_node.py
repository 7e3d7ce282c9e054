"""Plant node and /clock master (use_sim_time false).

Thin wrapper over ``uam_core``: the plant is ``uam_core.schedule.build_plant(p)``, the
disturbance ``uam_core.disturbance.Disturbance(p)``, and each tick does what
``uam_core.schedule.Simulation.tick`` does, in the same order (docs/design.md section 6):

1. publish /clock and the state at t_k = k Tc (stamp k * round(1e9 / rates.control) ns):
   /uam/odom, /uam/joint_states (from ``encode_state``), /uam/ee_pose, /uam/rotor_speeds,
   /uam/disturbance;
2.-3. (CLIK and the controllers compute);
4. lockstep (default): spin (callbacks keep running) until /uam/cmd/wrench and
   /uam/cmd/arm_effort stamped t_k are both in, then ``plant.advance(wrench, effort,
   disturbance.sample(t_k), Tc)``: hold them and integrate n = Tc / h RK4 steps. A tick
   not answered within ``command_timeout`` wall seconds ends the run with a one-line error
   naming the node that did not answer.

Real-time mode (``lockstep: false``): ticks paced on the wall clock at ``real_time_factor``;
the latest valid commands are held; a command older than ``stale_command_age`` (sim
seconds) switches that channel to the failsafe (hover thrust of the UAV and links, not of
an unknown payload / zero arm effort). Command latency (state published -> command
received) and its jitter are in /uam/diagnostics.

A non-finite or malformed command is rejected (the last valid one is kept), counted and
reported in /uam/diagnostics; the plant never integrates NaN. The run stops after
scenario.duration; with ``trace_file`` set the trajectory is written to an .npz (the CLIK
node writes kappa_d to its own ``trace_file``). /uam/ee_pose, /uam/rotor_speeds,
/uam/disturbance and /uam/diagnostics are published only while someone subscribes. The
per-tick messages are published and taken as serialized bytes (uam_runtime.wire).
"""

from __future__ import annotations

import functools
import math
import sys
import time

import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from uam_core import params as uam_params
from uam_core.disturbance import Disturbance
from uam_core.kinematics import Kinematics
from uam_core.model import PhysicalParams, UamModel
from uam_core.plant import PlantDiverged
from uam_core.schedule import build_plant
from uam_core.signals import encode_state
from uam_runtime import wire
from uam_runtime.diagnostics import diagnostics_bytes
from uam_runtime.errors import NodeFailure
from uam_runtime.interfaces import ARM, CLIK, QOS, QOS_PUB, QOS_WATCH, QUAD, SIM
from uam_runtime.intruders import PublisherWatch
from uam_runtime.node import UamNode
from uam_runtime.parameters import NodeConfig
from uam_runtime.process import FIRST_PUBLISH_SETTLE, main as run_node
from uam_runtime.visual import TF_PERIOD, enabled as visual_enabled
from uam_runtime.ticks import period_ns, save_timing, tick_of_bytes
from uam_runtime.topics import (TOPIC_CLOCK, TOPIC_CMD_EFFORT, TOPIC_CMD_WRENCH,
                                TOPIC_DIAGNOSTICS, TOPIC_DISTURBANCE, TOPIC_EE_POSE,
                                TOPIC_JOINTS, TOPIC_ODOM, TOPIC_REF_ARM, TOPIC_REF_BASE,
                                TOPIC_ROTORS)

from .frames import PlantFrames, publish_description
from .report import latency_stats, write_trace
from .startup import wait_for_first_answer, wait_for_peers

_WAIT_STEP = 0.05  # s, longest single spin while waiting (deadlines are checked between)
# s between two looks at the executor while the commands come without it (nodes composed in
# this process answer inside the state's publish): parameter services, shutdown. A
# spin_once with nothing to do costs 75 us here, up to 1 ms inside a running graph (it
# gives up the GIL), a tick's work a few hundred: 0.02 s cost 4% of a composed run.
_SERVICE_PERIOD = 0.1


class _Command:
    """Latest command of one channel: the value in force and its bookkeeping."""

    def __init__(self, topic: str, node: str, initial: np.ndarray):
        self.topic, self.node = topic, node
        self.value = initial  # last valid
        self.k = -1  # tick of the last message (valid or rejected)
        self.k_valid = -1
        self.rejected = 0
        self.off_grid = 0
        self.received = 0  # new ticks answered (valid or rejected): one latency sample each
        self.last_error = ''


class SimNode(UamNode):
    """The plant and /clock master: publishes the state of t_k, integrates on the commands.

    Its topics, QoS and callbacks are named in ``__init__``; it runs the ticks itself
    (:meth:`drive`), on the process's executor.
    """

    node_name = SIM

    def __init__(self):
        super().__init__(SIM, use_sim_time=False)
        self.cfg = NodeConfig(self, SIM, self._on_change)
        p = self.cfg.p
        rate = p['rates.control']
        self.tc = 1.0 / rate  # t_k = k * tc, exactly as Simulation.tick
        self.per_ns = period_ns(rate)
        self.substeps = uam_params.substeps(p['rates.physics'], rate)
        self.plant = build_plant(p)
        self.disturbance = Disturbance(p)
        self.kin = Kinematics(UamModel(PhysicalParams.from_params(p)))
        self.duration = p['scenario.duration']
        self.ticks = int(round(self.duration / self.tc))  # as Simulation.run
        self.lockstep = p['lockstep']

        self.pub_clock = self.create_publisher(Clock, TOPIC_CLOCK, QOS_PUB)
        self.pub_odom = self.create_publisher(Odometry, TOPIC_ODOM, QOS_PUB)
        self.pub_joints = self.create_publisher(JointState, TOPIC_JOINTS, QOS_PUB)
        self.pub_ee = self.create_publisher(PoseStamped, TOPIC_EE_POSE, QOS_PUB)
        self.pub_rotors = self.create_publisher(JointState, TOPIC_ROTORS, QOS_PUB)
        self.pub_dist = self.create_publisher(WrenchStamped, TOPIC_DISTURBANCE, QOS_PUB)
        self.pub_diag = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, QOS_PUB)
        self.wire = wire.Wire()
        self.pub_description = publish_description(self, PhysicalParams.from_params(p))
        self.visual = visual_enabled()  # /tf to the record stream and DDS (UAM_VISUAL)
        self.tf_every = max(1, int(round(TF_PERIOD * rate)))  # ticks between two /tf

        self.wrench = _Command(TOPIC_CMD_WRENCH, QUAD, self.plant.nominal_hover_wrench())
        self.effort = _Command(TOPIC_CMD_EFFORT, ARM, np.zeros(2))
        # the commands stamped t_k: read by _run_lockstep (both in: step) and _run_realtime
        self.sub_wrench = self.create_raw_input(WrenchStamped, TOPIC_CMD_WRENCH, self._on_wrench,
                                                QOS)
        self.sub_effort = self.create_raw_input(JointState, TOPIC_CMD_EFFORT, self._on_effort,
                                                QOS)
        # the newest tick of each reference the CLIK published: it answered a tick when both
        # are in (it may be stopped between its two publishes)
        self._last_ref = {TOPIC_REF_BASE: -1, TOPIC_REF_ARM: -1}
        self.sub_refs = [
            self.create_raw_input(MultiDOFJointTrajectory, TOPIC_REF_BASE,
                                  functools.partial(self._on_reference, TOPIC_REF_BASE),
                                  QOS_WATCH),
            self.create_raw_input(JointTrajectory, TOPIC_REF_ARM,
                                  functools.partial(self._on_reference, TOPIC_REF_ARM), QOS_WATCH)]
        for sub in self.sub_refs:
            # Read only when a tick times out (_last_reference): from another process each
            # would be two executor events a tick, for a question asked once if ever (a
            # CLIK in this process still hands them over by direct call, for nothing).
            self.feed_in_process(sub)
        self.executor_ = None  # the process's, given to drive()

        self.k = 0
        self.pub_wall: dict[int, float] = {}  # tick -> wall time its state went out
        self.latency: list[float] = []  # s, state published -> command in (both channels)
        self.failsafe_ticks = 0  # ticks with either channel on its failsafe
        self.failsafe_by_channel = {'wrench': 0, 'effort': 0}
        self.missed_ticks = 0  # real-time mode: ticks stepped on an older command
        self._failsafe = {'wrench': False, 'effort': False}
        self.trace = {n: [] for n in ('t', 'x', 'wrench_cmd', 'wrench', 'effort',
                                      'rotor_speeds', 'force')}
        self.timing: list[tuple] = []  # k, state published, commands in, stepped
        self.wall_time = 0.0
        self.startup_time = 0.0
        self._next_diag = 0.0
        self._next_progress = 0.0
        self.status = 'running'
        self._ok_checked = 0.0
        self._serviced = 0.0
        self.watch: PublisherWatch | None = None  # foreign publishers, from tick 0 on
        self.frames = PlantFrames(self.cfg, self)  # /tf to the record stream and DDS
        self.resends = 0

    # -- parameters ---------------------------------------------------------------------
    def _on_change(self, p, keys) -> None:
        if keys & {'scenario.uav_force', 'scenario.uav_force_start'}:
            self.disturbance = Disturbance(p)  # sampled from the next tick on

    # -- command callbacks ----------------------------------------------------------------
    def _take(self, cmd: _Command, data: bytes, decode) -> None:
        try:
            k = tick_of_bytes(data, self.per_ns)
        except ValueError as exc:  # no readable stamp: rejected, as a malformed command is
            cmd.rejected += 1
            cmd.last_error = str(exc)
            self.get_logger().warning(f'rejected {cmd.topic} from {cmd.node}: {exc}')
            return
        if k is None:
            cmd.off_grid += 1
            return
        if k <= cmd.k:
            return  # a repeat (answer to a re-sent state) or out of order
        if self.lockstep and k > self.k:
            cmd.off_grid += 1  # a tick not published yet: not an answer to anything
            return
        try:
            value = decode(data)
        except ValueError as exc:
            cmd.rejected += 1
            cmd.last_error = str(exc)
            self.get_logger().warning(f'rejected {cmd.topic} stamped t={k * self.tc:.4f} s '
                                      f'from {cmd.node}: {exc}; keeping the last valid command')
        else:
            cmd.value = value
            cmd.k_valid = k
        cmd.k = max(cmd.k, k)
        cmd.received += 1
        sent = self.pub_wall.get(k)
        if sent is not None:
            self.latency.append(time.monotonic() - sent)

    def _on_wrench(self, data: bytes) -> None:
        self._take(self.wrench, data, wire.wrench_cmd_from_bytes)

    def _on_effort(self, data: bytes) -> None:
        self._take(self.effort, data, wire.effort_cmd_from_bytes)

    def _on_reference(self, topic: str, data: bytes) -> None:
        try:
            k = tick_of_bytes(data, self.per_ns)
        except ValueError:
            return
        if k is not None and k > self._last_ref[topic]:
            self._last_ref[topic] = k

    @property
    def last_reference(self) -> int:
        """The newest tick the CLIK answered with both references, -1 if none."""
        return min(self._last_ref.values())

    # -- publishing -------------------------------------------------------------------------
    def _publish_state(self, k: int, resend: bool = False) -> None:
        """Publish the state of tick k: /clock, odometry, joints, then the listened extras.

        :param k: the tick.
        :param resend: a re-send of a tick not answered yet: only what the graph's nodes
            wait on (/clock, odometry, joints), not the pose, rotor, disturbance and TF
            messages a recorder already has.
        """
        ns = k * self.per_ns
        pl = self.plant
        odom, joints = encode_state(pl.q_full(), pl.v_full(), pl.effort)
        w = self.wire
        # (before publishing: nodes composed in this process answer inside the publish)
        self.pub_wall[k] = time.monotonic()
        self.pub_clock.publish(w.clock(ns))
        self.pub_odom.publish(w.odom(odom, ns))
        self.pub_joints.publish(w.joints(joints, ns))
        if resend:
            return
        # The other state topics only when someone listens (a message nobody takes still
        # costs its serialisation, on the tick's critical path).
        if self.listened(self.pub_ee):
            p_ee, R_ee = self.kin.ee_pose(pl.q_full())
            self.pub_ee.publish(w.pose_matrix(p_ee, R_ee, ns))
        if self.listened(self.pub_rotors):
            self.pub_rotors.publish(w.rotor_speeds(pl.speeds, ns))
        if self.listened(self.pub_dist):
            self.pub_dist.publish(w.world_force(self.disturbance.sample(k * self.tc), ns))
        if self.visual and k % self.tf_every == 0:  # (built only if someone takes it)
            self.frames.tick(self.record_stream, odom, joints, ns)

    def _diagnostics(self, k: int, force: bool = False) -> None:
        t = k * self.tc
        if not force and t + 1e-12 < self._next_diag:
            return
        self._next_diag = t + self.cfg.p['diagnostics_period']
        if not self.listened(self.pub_diag):
            return
        groups = {'commands': {
            'lockstep': self.lockstep,
            'rejected_wrench': self.wrench.rejected, 'rejected_effort': self.effort.rejected,
            'last_rejection': self.wrench.last_error or self.effort.last_error,
            'failsafe_wrench': self._failsafe['wrench'],
            'failsafe_effort': self._failsafe['effort'],
            'failsafe_ticks': self.failsafe_ticks}}
        groups['timing'] = {**latency_stats(self.latency), 'real_time_factor': self.rtf()}
        bad = self.wrench.rejected or self.effort.rejected or any(self._failsafe.values())
        level = DiagnosticStatus.WARN if bad else DiagnosticStatus.OK
        self.pub_diag.publish(diagnostics_bytes(k * self.per_ns, SIM, groups, level))

    def rtf(self) -> float:
        """Return the real-time factor so far (sim time / wall time)."""
        return self.k * self.tc / self.wall_time if self.wall_time > 0 else 0.0

    def _progress(self, wall: float, final: bool = False) -> None:
        period = self.cfg.p['progress_period']
        if period <= 0.0 or (not final and wall < self._next_progress):
            return
        self._next_progress = wall + period
        print(f'@progress {self.k * self.tc:.6f} {self.duration:.6f} {wall:.6f}', flush=True)

    # -- stepping ---------------------------------------------------------------------------
    def _step(self, k: int, wrench: np.ndarray, effort: np.ndarray) -> None:
        t = k * self.tc
        force = self.disturbance.sample(t)
        pl = self.plant
        x = pl.x.copy()

        def held() -> None:  # the commands are held: what the period applies
            tr = self.trace
            tr['t'].append(t)
            tr['x'].append(x)
            tr['wrench_cmd'].append(wrench)
            tr['wrench'].append(pl.wrench.copy())
            tr['effort'].append(pl.effort.copy())
            tr['rotor_speeds'].append(pl.speeds.copy())
            tr['force'].append(np.array(force, dtype=float))

        pl.carry(self.disturbance.payload_at(t))  # a payload picked up at t (as batch)
        try:
            pl.advance(wrench, effort, force, self.tc, held)
        except PlantDiverged as exc:
            raise NodeFailure(f'{SIM}: t={t:.4f} s: {exc}') from None

    def _spin(self, timeout: float) -> None:
        self.executor_.spin_once(timeout_sec=max(0.0, timeout))
        if self.watch is not None:
            self.watch.poll()
        self._serviced = now = time.monotonic()
        if now - self._ok_checked > 0.05:  # context.ok() costs ~15 us: not every event
            self._ok_checked = now
            if not self.context.ok():
                raise KeyboardInterrupt

    def _service(self) -> None:
        """Spin the executor now and then (parameter services, shutdown).

        Between ticks whose commands came without the executor (in-process).
        """
        if time.monotonic() - self._serviced > _SERVICE_PERIOD:
            self._spin(0.0)

    def drive(self, executor) -> None:
        """Run the whole simulation on `executor`: wait for the peers, then every tick.

        :param executor: the process's executor (it hosts this node and maybe others).

        :raises NodeFailure: a lockstep timeout (naming the silent node), a start-up
            timeout, a diverged plant, or a failing node composed in this process.
        :raises KeyboardInterrupt: on shutdown (SIGINT/SIGTERM).
        """
        self.executor_ = executor
        t0 = time.monotonic()
        wait_for_peers(self)
        self.watch = PublisherWatch(self)
        self.watch.start()
        self.startup_time = time.monotonic() - t0
        self.get_logger().info(
            f'{"lockstep" if self.lockstep else "real-time"} run: {self.ticks} ticks of '
            f'{self.tc * 1e3:g} ms, {self.substeps} physics steps each')
        if self.lockstep:
            self._run_lockstep()
        else:
            self._run_realtime()
        self.status = 'done'
        self._diagnostics(self.k, force=True)
        self._progress(self.wall_time, final=True)

    def _run_lockstep(self) -> None:
        start = time.monotonic()
        p = self.cfg.p  # read each tick: live changes apply
        w, e = self.wrench, self.effort
        for k in range(self.ticks):
            self.k = k
            self._publish_state(k)
            sent = last_send = self.pub_wall[k]
            # (tick 0: the nodes' first publishes may each wait for discovery first)
            limit = p['command_timeout'] + (2 * FIRST_PUBLISH_SETTLE if k == 0 else 0.0)
            while w.k < k or e.k < k:
                now = time.monotonic()
                if now - sent > limit:
                    self.wall_time = now - start
                    raise NodeFailure(self._timeout_message(k))
                if now - last_send > p['resend_period']:
                    self._publish_state(k, resend=True)  # lost at discovery? answered
                    # ticks are re-sent too (uam_runtime.ticks)
                    self.pub_wall[k] = sent
                    last_send = now
                    self.resends += 1
                self._spin(_WAIT_STEP)
            got = time.monotonic()
            if k == 0:
                self.get_logger().info(f'tick 0 answered after {got - sent:.3f} s')
            self._service()
            self._step(k, w.value, e.value)
            self.timing.append((k, sent, got, time.monotonic()))
            self.pub_wall.pop(k - 2, None)
            self.k = k + 1
            self.wall_time = time.monotonic() - start
            self._diagnostics(k)
            self._progress(self.wall_time)
            if self.record_stream is not None:  # a full batch goes out between two ticks
                self.record_stream.tick_end()

    def _timeout_message(self, k: int) -> str:
        t = k * self.tc
        limit = self.cfg.p['command_timeout']
        alive = set(self.get_node_names())

        def who(node, topic):
            gone = '' if node in alive else ', not running'
            return f'{node} ({topic}{gone})'
        if CLIK in self.cfg.p['expected_nodes'] and self._last_reference() < k:
            culprits = [who(CLIK, TOPIC_REF_BASE)]
        else:
            culprits = [who(c.node, c.topic) for c in (self.wrench, self.effort) if c.k < k]
        return (f'{SIM}: lockstep timeout at t={t:.4f} s: no answer within {limit:g} s '
                f'from {" and ".join(culprits)}')

    def _last_reference(self) -> int:
        """Return the tick of the newest base reference the CLIK published.

        After a last look (0.2 s) at what is still on its way. Only asked after a timeout.
        """
        deadline = time.monotonic() + 0.2
        while True:
            for sub in self.sub_refs:  # what the depth-1 readers hold: the newest of each
                while True:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, sub.raw)
                    if got is None:
                        break
                    self._on_reference(sub.topic_name, got[0])
            if self.last_reference >= self.k or time.monotonic() > deadline:
                return self.last_reference
            self.executor_.spin_once(timeout_sec=0.05)

    def _run_realtime(self) -> None:
        wait_for_first_answer(self, FIRST_PUBLISH_SETTLE, _WAIT_STEP)
        start = time.monotonic()
        w, e = self.wrench, self.effort
        hover, zero = self.plant.nominal_hover_wrench(), np.zeros(2)
        for k in range(self.ticks):
            self.k = k
            deadline = start + k * self.tc / self.cfg.p['real_time_factor']
            while True:
                left = deadline - time.monotonic()
                if left <= 0.0:
                    break
                self._spin(min(left, _WAIT_STEP))
            if k > 0:  # (tick 0 went out, and was answered, before the clock started)
                self._publish_state(k)
            age = self.cfg.p['stale_command_age']
            wrench = self._fresh('wrench', w, k, age, hover)
            effort = self._fresh('effort', e, k, age, zero)
            if self._failsafe['wrench'] or self._failsafe['effort']:
                self.failsafe_ticks += 1
            for name, on in self._failsafe.items():
                self.failsafe_by_channel[name] += on
            if w.k_valid < k or e.k_valid < k:  # stepped without this tick's own commands
                self.missed_ticks += 1
            self._step(k, wrench, effort)
            self.timing.append((k, self.pub_wall[k], math.nan, time.monotonic()))
            self.pub_wall.pop(k - 1000, None)
            self.k = k + 1
            self.wall_time = time.monotonic() - start
            self._diagnostics(k)
            self._progress(self.wall_time)
            if self.record_stream is not None:  # a full batch goes out between two ticks
                self.record_stream.tick_end()

    def _fresh(self, name: str, cmd: _Command, k: int, age: float, failsafe):
        stale = cmd.k_valid < 0 or (k - cmd.k_valid) * self.tc > age
        if stale != self._failsafe[name]:
            self._failsafe[name] = stale
            if cmd.k_valid >= 0:
                log = self.get_logger()
                if stale:
                    what = 'hover thrust' if name == 'wrench' else 'zero effort'
                    log.warning(f'{cmd.topic} from {cmd.node} is stale (last valid at '
                                f't={cmd.k_valid * self.tc:.4f} s, now {k * self.tc:.4f} s): '
                                f'failsafe {what}')
                else:
                    log.info(f'{cmd.topic} from {cmd.node} fresh again: failsafe off')
        return failsafe if stale else cmd.value

    # -- output files -------------------------------------------------------------------------
    def finish(self) -> None:
        """Write the trace and timing files the parameters ask for."""
        p = self.cfg.p
        if p['trace_file']:
            write_trace(self, p['trace_file'])
        if p['timing_file']:
            save_timing(p['timing_file'], self.timing,
                        ('k', 'published', 'commands', 'stepped'))


def main(args=None) -> int:
    """Entry point of ``sim_node`` (``ros2 run uam_sim_node sim_node``).

    :param args: command-line arguments (None: sys.argv).
    :return: the exit code (uam_runtime.process.main).
    """
    return run_node(SimNode, args)


if __name__ == '__main__':
    sys.exit(main())
