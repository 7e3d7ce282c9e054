"""What the two controller nodes share: state + references stamped t_k -> command t_k."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray

from uam_core.control.gains import STW_LAWS

from . import wire
from .interfaces import NO_JOINTS, QOS_PUB
from .node import UamNode
from .parameters import NodeConfig
from .ticks import period_ns, save_timing, save_trace
from .topics import TOPIC_DIAGNOSTICS


class ControllerNode(UamNode):
    """A controller node: its uam_core block once per tick, state + references -> command.

    It computes from the inputs stamped t_k (uam_runtime.interfaces.INPUTS) and publishes
    the command stamped t_k.

    A subclass's ``__init__`` names its inputs, command topic, their QoS and the tick
    callback (``tick=self._compute``, below) and provides ``make_core(p, tc)`` (the
    uam_core block, a ``uam_core.contracts.Controller`` of period ``tc`` [s]:
    ``step(meas, ref)``, ``set_params(p)``, ``diagnostics()``; tests/test_contracts.py
    checks each), ``encode_command(cmd, ns) -> bytes`` and ``loops()`` (its InnerLoop
    objects, for the K1, K2 trace). Every controller also publishes /uam/diagnostics.

    :param name: the node name (uam_runtime.interfaces.QUAD or ARM).
    :param inputs: ((input name, topic, message class), ...) of a tick (interfaces.INPUTS).
    :param input_qos: the inputs' QoS profile.
    :param command: (message class, topic) of the command.
    :param command_qos: the command publisher's QoS profile.
    :param tick: ``tick(k, msgs)`` computes tick k from its inputs {name: bytes}.
    """

    def __init__(self, name: str, *, inputs: tuple, input_qos, command: tuple, command_qos,
                 tick):
        super().__init__(name, use_sim_time=True)
        self.node_name_ = name  # (get_name() asks rcl each time)
        command_type, command_topic = command
        self.pub_cmd = self.create_publisher(command_type, command_topic, command_qos)
        self.wire = wire.Wire()
        self.last_cmd = b''
        self.cfg = NodeConfig(self, name, self._on_change)
        p = self.cfg.p
        rate = p['rates.control']
        self.tc = 1.0 / rate  # t_k = k * tc, as in the batch loop
        self.per_ns = period_ns(rate)
        self.core = self.make_core(p, self.tc)
        self.pub_diag = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, QOS_PUB)
        self.sync = self.subscribe_ticks(inputs, input_qos, self.per_ns, self.tc, tick,
                                         self._resend, bool(p['timing_file']))
        self.trace: list[tuple] | None = [] if p['trace_file'] else None
        self.last_k = -1
        self.bad_inputs = 0
        self._next_diag = 0.0

    def _on_change(self, p, keys) -> None:
        self.core.set_params(p)  # takes effect at the next tick

    def _compute(self, k: int, msgs: dict) -> None:
        t = k * self.tc
        try:
            _, odom = wire.odom_from_bytes(msgs['odom'])
            joints = wire.joints_from_bytes(msgs['joints'])[1] if 'joints' in msgs else NO_JOINTS
            ref = wire.refs_from_bytes(t, msgs.get('base'), msgs.get('arm'))
            meas = wire.measurement(t, odom, joints)
        except ValueError as exc:
            self.bad_inputs += 1
            self.get_logger().error(f'tick {k}: malformed input: {exc}')
            return
        cmd = self.core.step(meas, ref)
        ns = k * self.per_ns
        self.last_cmd = self.encode_command(cmd, ns)
        self.pub_cmd.publish(self.last_cmd)
        self.last_k = k
        if self.trace is not None:
            gains = []
            for loop in self.loops():
                gains += [loop.stw.k1, loop.stw.k2] if loop.law in STW_LAWS else [0.0, 0.0]
            self.trace.append((k, cmd, gains))  # (a new float array each tick)
        period = self.cfg.p['diagnostics_period']
        if t + 1e-12 >= self._next_diag and self.listened(self.pub_diag):
            self._next_diag = t + period
            diag = self.core.diagnostics()
            diag['inputs'] = self.sync.counts(self.bad_inputs)
            self.pub_diag.publish(wire.controller_diagnostics(ns, self.node_name_, diag))

    def _resend(self, k: int) -> None:
        if k == self.last_k:  # the plant re-sent a tick we answered: answer again
            self.pub_cmd.publish(self.last_cmd)

    def finish(self) -> None:
        """Write the timing and trace files the parameters ask for."""
        p = self.cfg.p
        if p['timing_file'] and self.sync.timing is not None:
            save_timing(p['timing_file'], self.sync.timing, ('k', 'ready', 'done'))
        if self.trace is not None:
            save_trace(p['trace_file'], self.trace, (('command', -1), ('gains', -1)),
                       self.sync.counts(self.bad_inputs))
