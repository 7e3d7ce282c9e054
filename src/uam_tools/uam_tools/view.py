"""The live view: a Foxglove WebSocket server streaming a run's messages as they are written.

``uam run --view`` starts it in the recorder (which already holds every message of the run,
as CDR bytes) and ``uam replay --view`` in the replaying process: each topic is a channel with
its ros2msg schema (the text the bag stores) and ``cdr`` encoding, and each message is handed
over as the bytes it came in, with no second conversion. Open the printed URL in Foxglove
(app or web) and a 3D panel shows /tf and the robot description, plots any field.

It listens on 127.0.0.1 unless ``--view-host`` says otherwise.
"""

from __future__ import annotations

DEFAULT_PORT = 8765
DEFAULT_HOST = '127.0.0.1'


class ViewError(RuntimeError):
    """The view could not start (foxglove-sdk missing, the port taken)."""


class LiveView:
    """A Foxglove WebSocket server with one channel per topic.

    :param topics: {topic: message type}, e.g. 'nav_msgs/msg/Odometry'.
    :param host: the interface to listen on.
    :param port: the TCP port (0: any free one).
    :raises ViewError: the SDK is not installed or the server cannot listen.
    """

    def __init__(self, topics: dict[str, str], host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT, name: str = 'uam'):
        try:
            import foxglove
        except ImportError as exc:
            raise ViewError(f'live view: foxglove-sdk is not installed ({exc}): run '
                            f'scripts/setup.sh') from None
        from .bag import msgdef

        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(name=name, host=host, port=int(port),
                                                 context=self._context)
        except Exception as exc:  # noqa: BLE001 - the SDK's own error, as one line
            raise ViewError(f'live view: cannot listen on {host}:{port}: {exc}') from None
        self.host, self.port = host, self._server.port
        self._channels = {}
        for topic, msgtype in topics.items():
            schema = foxglove.Schema(name=msgtype, encoding='ros2msg',
                                     data=msgdef(msgtype).encode())
            self._channels[topic] = foxglove.Channel(topic, schema=schema,
                                                     message_encoding='cdr',
                                                     context=self._context)

    @property
    def url(self) -> str:
        """The WebSocket address, as Foxglove's "Open connection" asks for it."""
        return f'ws://{self.host}:{self.port}'

    @property
    def app_url(self) -> str:
        """A link that opens Foxglove on this server."""
        return f'https://app.foxglove.dev/~/view?ds=foxglove-websocket&ds.url={self.url}'

    def log(self, topic: str, data, log_time_ns: int) -> None:
        """Stream one message of ``topic``.

        :param topic: the topic.
        :param data: the message, CDR bytes.
        :param log_time_ns: its stamp [ns].
        """
        channel = self._channels.get(topic)
        if channel is not None:
            channel.log(bytes(data), log_time=int(log_time_ns))

    def close(self) -> None:
        """Stop the server."""
        self._server.stop()
