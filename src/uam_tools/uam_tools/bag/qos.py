"""QoS profiles and rosbag2's metadata YAML, as rosbag2 writes them (metadata version 9)."""

from __future__ import annotations

from typing import Any, Dict, Mapping, Optional

import yaml

from .errors import BagError


# rmw_time_t of RMW_DURATION_INFINITE.  `ros2 bag record` stores the QoS that the publishers
# offer as DDS reports it, and DDS reports an unset deadline/lifespan/lease as infinite; a
# default-QoS publisher's recording therefore carries exactly these numbers.
_INFINITE = {"sec": 9223372036, "nsec": 854775807}

_POLICY_VALUES = {
    # The names rmw_qos_*_policy_from_str() accepts; metadata version 9 stores these names
    # (versions <= 8 stored the enum integers).
    "history": ("keep_last", "keep_all", "system_default"),
    "reliability": ("reliable", "best_effort", "system_default", "best_available"),
    "durability": ("volatile", "transient_local", "system_default", "best_available"),
    "liveliness": ("automatic", "manual_by_topic", "system_default", "best_available"),
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")

#: QoS of a topic added without one: rclcpp/rclpy's default publisher profile (reliable,
#: volatile, keep last 10).  Keys of ``qos`` dicts; durations are ns ints or None (infinite).
DEFAULT_QOS: Dict[str, Any] = {
    "history": "keep_last",
    "depth": 10,
    "reliability": "reliable",
    "durability": "volatile",
    "deadline": None,
    "lifespan": None,
    "liveliness": "automatic",
    "liveliness_lease_duration": None,
    "avoid_ros_namespace_conventions": False,
}


def _qos_profile(qos: Optional[Mapping[str, Any]]) -> Dict[str, Any]:
    """A QoS dict (any subset of DEFAULT_QOS's keys) -> rosbag2's v9 profile mapping."""
    merged = dict(DEFAULT_QOS)
    if qos is not None:
        if not isinstance(qos, Mapping):
            raise BagError(f"qos must be a dict or None, not {type(qos).__name__}")
        unknown = set(qos) - set(DEFAULT_QOS)
        if unknown:
            raise BagError(f"unknown QoS key(s) {sorted(unknown)}; known: {list(DEFAULT_QOS)}")
        merged.update(qos)
    for key, allowed in _POLICY_VALUES.items():
        value = merged[key]
        if isinstance(value, str):
            value = value.lower()
        if value not in allowed:
            raise BagError(f"QoS {key} {merged[key]!r} is not one of {list(allowed)}")
        merged[key] = value
    depth = merged["depth"]
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise BagError(f"QoS depth must be an int >= 0, not {depth!r}")
    if not isinstance(merged["avoid_ros_namespace_conventions"], bool):
        raise BagError("QoS avoid_ros_namespace_conventions must be a bool")
    durations = {}
    for key in _DURATIONS:
        value = merged[key]
        if value is None:
            durations[key] = dict(_INFINITE)
        elif isinstance(value, int) and not isinstance(value, bool) and value >= 0:
            durations[key] = {"sec": value // 1_000_000_000, "nsec": value % 1_000_000_000}
        else:
            raise BagError(f"QoS {key} must be nanoseconds (int >= 0) or None, not {value!r}")
    # Key order as rosbag2's YAML::convert<Rosbag2QoS>::encode writes it.
    return {
        "history": merged["history"],
        "depth": depth,
        "reliability": merged["reliability"],
        "durability": merged["durability"],
        "deadline": durations["deadline"],
        "lifespan": durations["lifespan"],
        "liveliness": merged["liveliness"],
        "liveliness_lease_duration": durations["liveliness_lease_duration"],
        "avoid_ros_namespace_conventions": merged["avoid_ros_namespace_conventions"],
    }


class _Rosbag2Dumper(yaml.SafeDumper):
    """PyYAML dumper that writes block YAML shaped like yaml-cpp's ``YAML::Dump``.

    Only cosmetic: sequences inside mappings are indented and null is ``~``, as in the
    metadata rosbag2 writes; yaml-cpp would read PyYAML's defaults just as well.
    """

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


_Rosbag2Dumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar("tag:yaml.org,2002:null", "~")
)


def _dump_yaml(data: Any) -> str:
    text = yaml.dump(data, Dumper=_Rosbag2Dumper, default_flow_style=False, sort_keys=False,
                     allow_unicode=True, width=1 << 30)
    # YAML::Dump ends without a newline.
    return text.rstrip("\n")


def load_yaml(text: str) -> Any:
    """Parse YAML text read from a bag within the bounds of a parameter file.

    QoS profiles and rosbag2's metadata, parsed within uam_core.params' bounds (size,
    nesting, aliases expanded) so that a hostile file cannot exhaust the reader.

    :param text: the YAML text.
    :return: the document; None when the text is not YAML or past a bound.
    """
    from uam_core.params import MAX_FILE_BYTES, ParamError, parse_yaml

    if not isinstance(text, str) or len(text) > MAX_FILE_BYTES:
        return None
    try:
        return parse_yaml(text, "bag")
    except ParamError:
        return None
