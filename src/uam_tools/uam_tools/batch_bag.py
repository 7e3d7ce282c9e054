"""Record a batch run to MCAP with the graph's topics and types (`uam batch --record`).

The messages are the bytes the nodes publish (uam_runtime.wire, equal to rosbags'
serialization of the topics.py field descriptions: tests/test_cdr.py), so analysis reads a
batch bag and a graph bag alike. Log times are sim time, as in the graph recorder.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from uam_runtime import topics as T
from uam_runtime.wire import Wire, diagnostics_bytes

from .bag import BagWriter


def git_revision(root: Path | None = None) -> str:
    """The checkout's revision (of the sources, wherever the command is run from)."""
    try:
        out = subprocess.run(['git', 'rev-parse', 'HEAD'], capture_output=True, text=True,
                             cwd=root or Path(__file__).resolve().parent, timeout=5)
        return out.stdout.strip() or 'unknown'
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


def run_metadata(p: dict, source: str) -> dict:
    """What a bag stores about its run: scenario, controller, parameters, git revision."""
    return {'scenario': p['scenario.name'], 'controller': p['control.law'],
            'plant': p['scenario.plant'], 'source': source, 'git_revision': git_revision(),
            'parameters': json.dumps(p, sort_keys=True)}


class BatchRecorder:
    """A Simulation listener writing every topic at every tick."""

    def __init__(self, path, p: dict, overwrite: bool = False):
        self.writer = BagWriter(path, overwrite=overwrite,
                                metadata={'uam_run': run_metadata(p, 'batch')})
        for topic, msgtype in T.TOPICS.items():
            self.writer.add_topic(topic, msgtype)
        self.period_ns = int(round(1e9 / p['rates.control']))
        self.k = 0
        self.wire = Wire()

    def __call__(self, sim, t, odom, joints, ref, wrench, effort) -> None:
        ns = self.k * self.period_ns
        self.k += 1
        pl = sim.plant
        p_ee, R_ee = sim.trace.last('ee_pos'), sim.trace.last('ee_rot')  # this tick's
        m, write = self.wire, self.writer.write
        base, arm = m.refs(ref, ns)
        for topic, data in (('/clock', m.clock(ns)), ('/uam/odom', m.odom(odom, ns)),
                            ('/uam/joint_states', m.joints(joints, ns)),
                            ('/uam/ee_pose', m.pose_matrix(p_ee, R_ee, ns)),
                            ('/uam/rotor_speeds', m.rotor_speeds(pl.speeds, ns)),
                            ('/uam/disturbance', m.world_force(pl.force_world, ns)),
                            ('/uam/ee_desired', m.pose_euler(ref.kappa_d, ns)),
                            ('/uam/reference/base', base), ('/uam/reference/arm', arm),
                            ('/uam/cmd/wrench', m.wrench_cmd(wrench, ns)),
                            ('/uam/cmd/arm_effort', m.effort_cmd(effort, ns))):
            write(topic, data, ns, ns)
        for node, block in (('quad_controller', sim.quad), ('arm_controller', sim.arm)):
            write('/uam/diagnostics', diagnostics_bytes(
                T.diagnostics_msg(ns, node, block.diagnostics())), ns, ns)

    def close(self) -> None:
        self.writer.close()


def record_batch(sim, path, overwrite: bool = False) -> BatchRecorder:
    rec = BatchRecorder(path, sim.p, overwrite)
    sim.listeners.append(rec)
    return rec
