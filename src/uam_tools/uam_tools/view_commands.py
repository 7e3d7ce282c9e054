"""`uam urdf` and `uam animate`: the robot description and a rendered flight.

Each command reports bad input as one line on stderr and exits 2 (the command line's
convention, see cli.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from uam_core import debug
from uam_core import params as params_mod

if TYPE_CHECKING:
    from uam_core.physical import PhysicalParams

from .argtypes import positive


def _error(command: str, msg: str) -> int:
    print(f'uam {command}: error: {msg}', file=sys.stderr)
    return 2


def physical_params(root: Path, extra_files=()) -> PhysicalParams:
    """Return the physical model of `root`/uam.yaml with `extra_files` applied last.

    Keys of the other sections in the extra files are ignored.

    :param root: the config folder.
    :param extra_files: parameter files read after uam.yaml.
    :return: the vehicle's parameters.
    :raises uam_core.params.ParamError: naming the file and key of a bad value (for a
        conflict across keys, the file that made it) or a missing file.
    """
    from uam_core.physical import PhysicalParams
    root = Path(root)
    files = [root / 'uam.yaml', *(Path(f) for f in extra_files or [])]
    for f in files:
        if not f.is_file():
            raise params_mod.ParamError(f'{f}: no such file')
    return PhysicalParams.from_params(params_mod.load(files, specs=params_mod.MODEL_SPECS))


def cmd_urdf(args: argparse.Namespace) -> int:
    """Run `uam urdf`: print the URDF of the configured vehicle.

    :param args: the parsed command line (``config``, ``params_file``).
    :return: 0, or 2 on bad parameters (one line).
    """
    from uam_core.urdf import robot_description
    try:
        text = robot_description(physical_params(args.config_dir(args), args.params_file))
    except (params_mod.ParamError, ValueError) as exc:
        debug.reraise(exc)
        return _error('urdf', str(exc))
    sys.stdout.write(text)
    return 0


def cmd_animate(args: argparse.Namespace) -> int:
    """Run `uam animate`: render a recorded bag to a GIF or an MP4.

    :param args: the parsed command line.
    :return: 0, or 2 on bad input (one line).
    """
    from .animate import AnimationError, animate_bag
    try:
        out = animate_bag(args.bag, args.out, fps=args.fps, speed=args.speed,
                          fallback_phys=lambda: physical_params(args.config_dir(args)),
                          progress=not args.no_progress)
    except (AnimationError, params_mod.ParamError) as exc:
        debug.reraise(exc)
        return _error('animate', str(exc))
    print(f'{out.path}: {out.frames} frames, {out.sim_span:.2f} s of sim time at '
          f'{args.speed:g}x, {args.fps:g} fps')
    return 0


def add_commands(sub, repo_config_dir) -> None:
    """Register `urdf` and `animate` on the `uam` subparsers `sub`.

    :param sub: the subparsers of `uam`.
    :param repo_config_dir: a function returning the checkout's config/, used when
        --config is not given.
    """
    def config_dir(args) -> Path:
        return Path(args.config) if args.config else repo_config_dir()
    u = sub.add_parser('urdf', help='print the robot description (URDF) of config/uam.yaml')
    u.add_argument('--config', help='config folder (default: config/ of the checkout)')
    u.add_argument('--params-file', action='append', metavar='YAML',
                   help='extra parameter file applied last (repeatable)')
    u.set_defaults(func=cmd_urdf, config_dir=config_dir)

    a = sub.add_parser('animate', help='render a recorded run to a GIF or MP4 (3D view)')
    a.add_argument('bag', help='MCAP file of a run (uam run, uam batch --record)')
    a.add_argument('-o', '--out', required=True, metavar='FILE.gif|FILE.mp4',
                   help='output file; .mp4 needs ffmpeg, .gif does not')
    a.add_argument('--fps', type=positive, default=20.0, help='frames per second (default 20)')
    a.add_argument('--speed', type=positive, default=1.0,
                   help='sim seconds per video second (default 1: real time)')
    a.add_argument('--config', help='config folder whose uam.yaml gives the geometry when '
                                    'the bag does not record its parameters')
    a.add_argument('--no-progress', action='store_true', help='no progress on stderr')
    a.set_defaults(func=cmd_animate, config_dir=config_dir)
