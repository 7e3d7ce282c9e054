r"""``uam_container``: any set of the graph's nodes in one process, on one executor.

The ROS 2 component-container pattern for rclpy (which has neither a component container nor
intra-process communication): the nodes are ordinary rclpy Nodes added to one executor, and
:func:`uam_runtime.composition.compose` passes the messages between them by direct call.
Node packages register their nodes in the ament index (resource type ``uam_nodes``: one line
``<node name> <module>:<class>`` per node), so this package depends on none of them::

    uam_container [--nodes sim_node,clik_node,quad_controller,arm_controller] \\
        --ros-args --params-file config/uam.yaml --params-file ...

As with one process per node, every node reads its parameters from the same
``--params-file`` list (a section named after a node applies to that node only; note that
``-p`` applies to every node of the process). Exit codes as ``sim_node``'s.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from uam_core import debug

from .errors import StartupError, one_line
from .interfaces import NODES
from .process import check_params_files, run_nodes

RESOURCE_TYPE = 'uam_nodes'


def registered_nodes() -> dict[str, str]:
    """{node name: 'module:Class'} of every node registered in the ament index.

    :return: {node name: 'module:Class'}.
    :raises StartupError: when the ament index has no ``uam_nodes`` resources (the workspace
        is not sourced: AMENT_PREFIX_PATH) or a line is malformed.
    """
    from ament_index_python.packages import get_resource, get_resources

    found: dict[str, str] = {}
    for package in sorted(get_resources(RESOURCE_TYPE)):
        content, _ = get_resource(RESOURCE_TYPE, package)
        for line in content.splitlines():
            if not line.strip() or line.lstrip().startswith('#'):
                continue
            parts = line.split()
            if len(parts) != 2 or ':' not in parts[1]:
                raise StartupError(f'uam_container: package {package}: bad {RESOURCE_TYPE} '
                                   f'line {line!r} (expected "<node> <module>:<class>")')
            found[parts[0]] = parts[1]
    if not found:
        raise StartupError(f'uam_container: no nodes registered in the ament index '
                           f'({RESOURCE_TYPE}): is the workspace sourced (AMENT_PREFIX_PATH)?')
    return found


def load_node_class(target: str):
    """The class that 'module:Class' names.

    :param target: 'module:Class'.
    :return: the class.
    """
    module, _, cls = target.partition(':')
    return getattr(importlib.import_module(module), cls)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='uam_container', description='Host graph nodes in one process, on one executor.')
    parser.add_argument('--nodes', default=None,
                        help=f'comma-separated node names (default: all four: '
                             f'{",".join(NODES)}); once')
    return parser


def main(argv=None) -> int:
    """Entry point of ``uam_container`` (``ros2 run uam_runtime uam_container``).

    :param argv: the command line (None: sys.argv).
    :return: the exit code (0 done, 1 a node failed, 2 it could not start).
    """
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv if argv is None else argv)
    bad = check_params_files(argv)  # (rcl's parser would raise its own, longer error)
    if bad:
        print(bad, file=sys.stderr)
        return 2
    try:
        plain = remove_ros_args(argv)
    except Exception as exc:  # noqa: BLE001 - bad --ros-args: one line
        debug.reraise(exc)
        print(f'uam_container: {one_line(exc)}', file=sys.stderr)
        return 2
    args = _parser().parse_args(plain[1:])
    if sum(1 for a in plain if a == '--nodes' or a.startswith('--nodes=')) > 1:
        print('uam_container: --nodes given more than once (name them all in one)',
              file=sys.stderr)
        return 2
    names = [n.strip() for n in (args.nodes if args.nodes is not None
                                 else ','.join(NODES)).split(',') if n.strip()]
    try:
        if not names:
            raise StartupError('uam_container: --nodes: no node named')
        if len(set(names)) != len(names):
            raise StartupError(f'uam_container: --nodes: a node named twice ({args.nodes})')
        registry = registered_nodes()
        unknown = [n for n in names if n not in registry]
        if unknown:
            raise StartupError(f'uam_container: --nodes: unknown node {", ".join(unknown)} '
                               f'(registered: {", ".join(sorted(registry))})')
        factories = [load_node_class(registry[n]) for n in names]
    except StartupError as exc:
        debug.reraise(exc)
        print(str(exc), file=sys.stderr)
        return 2
    return run_nodes(factories, argv, label='uam_container')


if __name__ == '__main__':
    sys.exit(main())
