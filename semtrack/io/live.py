"""The live view: a Foxglove WebSocket server (``foxglove-sdk``) as a pipeline sink.

``LiveSink`` starts the SDK's server when a run opens it and streams every step as it is
computed: the estimate, particles, belief, the plan, the predicted rays, the frame tree, the
ground truth and the camera image, the same SDK messages (``io.sinks.step_messages``) as the
replay output MCAP. Open the Foxglove app, "Open connection", ``ws://localhost:8765``::

    semtrack replay walk.mcap -o out.mcap --live            # port 8765
    semtrack record --seed 3 -o walk.mcap --live 9000 --live-wait 30

=================  ============================  =========================================
topic              schema (foxglove-sdk)         content
=================  ============================  =========================================
``/estimate``      ``foxglove.PoseInFrame``      the tracker's pose (map)
``/particles``     ``foxglove.PosesInFrame``     particles (thinned to ``max_particles``)
``/belief``        ``foxglove.Grid``             position belief, every ``belief_every``
``/floorplan``     ``foxglove.SceneUpdate``      the plan (first frame, then every 20)
``/scene``         ``foxglove.SceneUpdate``      the observed rays, drawn from the estimate
``/tf``            ``foxglove.FrameTransform``   map -> odom -> camera / base_link
``/ground_truth``  ``foxglove.PoseInFrame``      when the frame has one
``/camera/image``  ``foxglove.CompressedImage``  the frame's image (JPEG), when it has one
=================  ============================  =========================================

Channels are advertised when the server starts, so a client can subscribe before the first
frame; ``wait_s`` holds the run until a client has subscribed (or that many seconds passed), so
that a fast replay is not over before the app connects. A port in use, or the SDK missing, is
one ``SemtrackError`` naming it.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import TYPE_CHECKING

from foxglove.websocket import ServerListener

from ..config import coerce
from ..errors import SemtrackError
from ..pipeline.base import RunContext, Step
from .foxglove_sdk import SDK_ENCODING, require_sdk
from .sinks import OutputConf, step_messages

if TYPE_CHECKING:
    from foxglove import Channel, Context
    from foxglove.websocket import ChannelView, Client, WebSocketServer

logger = logging.getLogger(__name__)

DEFAULT_PORT = 8765
#: topic -> SDK message class name of every channel the live view advertises.
LIVE_TOPICS = {
    "/estimate": "PoseInFrame",
    "/particles": "PosesInFrame",
    "/belief": "Grid",
    "/floorplan": "SceneUpdate",
    "/scene": "SceneUpdate",
    "/tf": "FrameTransform",
    "/ground_truth": "PoseInFrame",
    "/camera/image": "CompressedImage",
}


class LiveError(SemtrackError):
    """The live view cannot start (port in use, SDK missing)."""


class _Subscriptions(ServerListener):
    """A ``foxglove.websocket.ServerListener`` that notes subscriptions."""

    def __init__(self) -> None:
        self.subscribed = threading.Event()
        self.topics: set[str] = set()

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.topics.add(channel.topic)
        self.subscribed.set()

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        return None


class LiveSink:
    """Streams a run to the Foxglove app over WebSocket (topics in the module docstring).

    :param port: TCP port (0: any free port; ``port`` holds the one bound after ``open``).
    :param host: interface to bind (``127.0.0.1``: this machine only; ``0.0.0.0``: every one).
    :param conf: ``OutputConf`` (particles per frame, belief every N frames).
    :param child_frame: the tracked body's frame in ``/tf``.
    :param wait_s: at ``open``, wait up to this many seconds for a client to subscribe.
    :param floorplan_every: republish ``/floorplan`` every N frames, for clients that join late.
    """

    def __init__(
        self,
        port: int = DEFAULT_PORT,
        host: str = "127.0.0.1",
        conf: OutputConf | None = None,
        *,
        child_frame: str = "camera",
        wait_s: float = 0.0,
        floorplan_every: int = 20,
        name: str = "semtrack",
    ) -> None:
        self.port = int(port)
        self.host = host
        self.conf = coerce(OutputConf, conf, "output")
        self.child_frame = child_frame
        self.wait_s = float(wait_s)
        self.floorplan_every = int(floorplan_every)
        self.name = name
        self.listener = _Subscriptions()
        self.messages = 0
        self._server: WebSocketServer | None = None
        self._context: Context | None = None
        self._run: RunContext | None = None
        self._channels: dict[str, Channel] = {}

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def open(self, context: RunContext) -> None:
        require_sdk()
        import foxglove
        from foxglove import messages

        self._run = context
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name=self.name, host=self.host, port=self.port, context=self._context, server_listener=self.listener
            )
        except RuntimeError as exc:
            raise LiveError(
                f"live view: cannot listen on {self.host}:{self.port}: {str(exc).split(': ', 1)[-1]}"
            ) from None
        self.port = self._server.port
        for topic, cls in LIVE_TOPICS.items():
            schema = getattr(messages, cls).get_schema()
            self._channels[topic] = foxglove.Channel(
                topic, schema=schema, message_encoding=SDK_ENCODING, context=self._context
            )
        logger.warning("live view: Foxglove WebSocket server at %s (%s)", self.url, context.name)
        if self.wait_s > 0 and not self.listener.subscribed.wait(self.wait_s):
            logger.warning("live view: no client subscribed within %.0f s; streaming anyway", self.wait_s)

    def write(self, step: Step) -> None:
        ctx = self._run
        assert ctx is not None and self._server is not None, "LiveSink.write before open"
        for topic, stamp, msg in step_messages(
            step, ctx, self.conf, self.child_frame, images=True, floorplan_every=self.floorplan_every
        ):
            self._channels[topic].log(msg.encode(), log_time=int(stamp))
            self.messages += 1

    def close(self) -> dict[str, object]:
        url = self.url
        self.abort()
        return {"live": url}

    def abort(self) -> None:
        for ch in self._channels.values():
            ch.close()
        self._channels = {}
        if self._server is not None:
            time.sleep(0.05)  # let the last messages leave
            self._server.stop()
            self._server = None
