"""`uam urdf`: the robot description.

Each command reports bad input as one line on stderr and exits 2 (the command line's
convention, see cli.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from uam_core import params as params_mod

if TYPE_CHECKING:
    from uam_core.model import PhysicalParams


def _error(command: str, msg: str) -> int:
    print(f'uam {command}: error: {msg}', file=sys.stderr)
    return 2


def physical_params(root: Path, extra_files=()) -> PhysicalParams:
    """The physical model of `root`/uam.yaml with `extra_files` applied last (keys of the
    other sections in them are ignored).

    Raises params.ParamError naming the file and key of a bad value or a missing file.
    """
    from uam_core.model import PhysicalParams
    root = Path(root)
    files = [root / 'uam.yaml', *(Path(f) for f in extra_files or [])]
    for f in files:
        if not f.is_file():
            raise params_mod.ParamError(f'{f}: no such file')
    return PhysicalParams.from_params(params_mod.load(files, specs=params_mod.MODEL_SPECS))


def cmd_urdf(args: argparse.Namespace) -> int:
    """Print the URDF of the configured vehicle. Exit 0, or 2 on bad parameters."""
    from uam_core.urdf import robot_description
    try:
        text = robot_description(physical_params(args.config_dir(args), args.params_file))
    except (params_mod.ParamError, ValueError) as exc:
        return _error('urdf', str(exc))
    sys.stdout.write(text)
    return 0


def add_commands(sub, repo_config_dir) -> None:
    """Register `urdf` on the `uam` subparsers `sub`; `repo_config_dir()`
    finds the checkout's config/ when --config is not given."""
    def config_dir(args) -> Path:
        return Path(args.config) if args.config else repo_config_dir()
    u = sub.add_parser('urdf', help='print the robot description (URDF) of config/uam.yaml')
    u.add_argument('--config', help='config folder (default: config/ of the checkout)')
    u.add_argument('--params-file', action='append', metavar='YAML',
                   help='extra parameter file applied last (repeatable)')
    u.set_defaults(func=cmd_urdf, config_dir=config_dir)

