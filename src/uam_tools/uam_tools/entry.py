"""The `uam` console script.

A signal that comes while the command line is still loading (numpy, Pinocchio, rclpy take a while,
and some imports swallow KeyboardInterrupt) is held until loading is done and then ends the command
with one line, like Ctrl-C later.
"""

import signal
import sys


def main(argv=None) -> int:
    """Run the `uam` console script.

    :param argv: the arguments (default: sys.argv[1:]).
    :return: the exit status.
    """
    held = []
    previous = {s: signal.signal(s, lambda signum, frame: held.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        from . import cli
        parser = cli.build_parser()  # imports what every command's options need
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if held:
        print('uam: interrupted', file=sys.stderr)
        return 130
    try:
        return cli.main(argv, parser)
    except KeyboardInterrupt:
        print('uam: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
