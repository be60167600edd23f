"""`scara-hil run --live`: the log's channels served while the run goes, through foxglove-sdk's
WebSocket server (Foxglove's own implementation of its protocol).

The log's writer thread publishes each message as it writes it, already JSON-encoded (~1 µs a
message), so the cycle does nothing more than without --live. The server sends from its own
(Rust) threads outside the GIL and drops the oldest messages of a client that cannot keep up,
never blocking the writer. What remains is CPU time, the server's and the client's: on a small
machine it shows in the loop's wake-up latency (benchmarks/bench_log.py measures it).
"""
from __future__ import annotations

import foxglove

from .files import LogError, channels


class LiveServer:
    """Foxglove's WebSocket server on host:port with one channel per log topic."""

    def __init__(self, port: int = 8765, host: str = "127.0.0.1", *, backlog: int = 4096):
        """backlog: messages buffered per client (~0.6 s of the log at 400 Hz) before its oldest are dropped."""
        self.context = foxglove.Context()
        self.channels = channels(self.context)
        try:
            self.server = foxglove.start_server(name="scara-hil", host=host, port=port, context=self.context,
                                                message_backlog_size=backlog)
        except RuntimeError as exc:
            raise LogError(f"cannot serve the live view on {host}:{port}: {exc}") from None
        self.host, self.port = host, self.server.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def publish(self, topic: str, log_time: int | None, data: bytes) -> None:
        self.channels[topic].log(data, log_time=log_time)

    def close(self) -> None:
        self.server.stop()

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

