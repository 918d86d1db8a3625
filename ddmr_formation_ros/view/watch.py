"""A person watching the live view, for the real-time bench (``bench --realtime-capacity --view``).

:class:`Watcher` is a Foxglove WebSocket client (``websockets``, subprotocol
``foxglove.sdk.v1``) in a thread of its own: it connects to the view, subscribes to the topics
it is given as soon as they are advertised (the bench gives it the topics of the shipped
layout for the run's robots, what the Foxglove app subscribes to when it shows that layout),
and counts the messages that arrive. It only reads: its cost to the graph is the view's.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
import time
from collections.abc import Iterable

SUBPROTOCOL = "foxglove.sdk.v1"
_MESSAGE_DATA = 1  # the binary opcode of a data frame


class Watcher:
    """Subscribe to ``topics`` on the view at ``url`` until :meth:`close`; ``received`` counts
    the data frames per topic."""

    def __init__(self, url: str, topics: Iterable[str], connect_timeout: float = 30.0) -> None:
        self.url = url
        self.topics = set(topics)
        self.received: dict[str, int] = {}
        self.error = ""
        self._timeout = connect_timeout
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True,
                                        name="view-watcher")
        self._thread.start()

    async def _connect(self):
        import websockets

        deadline = time.monotonic() + self._timeout
        while True:
            try:
                return await websockets.connect(self.url, subprotocols=[SUBPROTOCOL],
                                                max_size=None, open_timeout=5)
            except OSError:
                if time.monotonic() > deadline or self._stop.is_set():
                    raise
                await asyncio.sleep(0.1)

    async def _run(self) -> None:
        import websockets

        try:
            ws = await self._connect()
        except OSError as err:
            self.error = f"cannot connect to {self.url}: {err}"
            return
        topic_of: dict[int, str] = {}
        with contextlib.suppress(websockets.ConnectionClosed):
            async with ws:
                while not self._stop.is_set():
                    try:
                        frame = await asyncio.wait_for(ws.recv(), 0.2)
                    except TimeoutError:
                        continue
                    if isinstance(frame, str):
                        op = json.loads(frame)
                        if op.get("op") != "advertise":
                            continue
                        wanted = [c for c in op["channels"] if c["topic"] in self.topics
                                  and c["topic"] not in topic_of.values()]
                        subs = []
                        for ch in wanted:
                            sid = len(topic_of) + 1
                            topic_of[sid] = ch["topic"]
                            subs.append({"id": sid, "channelId": ch["id"]})
                        if subs:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    elif frame and frame[0] == _MESSAGE_DATA:
                        topic = topic_of.get(int.from_bytes(frame[1:5], "little"), "")
                        self.received[topic] = self.received.get(topic, 0) + 1

    def close(self) -> dict[str, int]:
        """Disconnect; returns the messages received per topic."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        return dict(self.received)
