"""A node's own /uam/diagnostics message from groups of values, as serialized bytes.

(A controller's come from uam_runtime.topics.diagnostics_msg, exactly as in batch mode.)
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus

from . import cdr


def _fmt(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v)  # round-trips exactly
    return str(v)


def diagnostics_bytes(ns: int, node: str, groups: dict[str, dict], level=DiagnosticStatus.OK,
                      message='') -> bytes:
    """Return a serialized DiagnosticArray: one status per group, named '<node>/<group>'.

    The values go as KeyValue strings.

    :param ns: the stamp [ns].
    :param node: the node name.
    :param groups: {group: {key: value}}.
    :param level: the DiagnosticStatus level of every status.
    :param message: their message.
    :return: the CDR bytes.
    """
    return cdr.diagnostic_array(ns, '', [
        (int(level[0]) if isinstance(level, bytes) else int(level), f'{node}/{name}', message,
         node, [(str(k), _fmt(v)) for k, v in values.items()])
        for name, values in groups.items()])
