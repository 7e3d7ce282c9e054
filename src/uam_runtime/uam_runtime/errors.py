"""The two ways a node ends a run with one line instead of a traceback (no rclpy)."""


class StartupError(Exception):
    """The node cannot start; the message is one line naming node, key and value."""


class NodeFailure(Exception):
    """The node ends the run with an error; the message is one line naming the node."""


def one_line(exc: BaseException) -> str:
    """An exception's message on one line.

    :param exc: the exception.
    :return: its message with each newline and the whitespace around it made one space.
    """
    return ' '.join(str(exc).split())
