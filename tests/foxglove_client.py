"""A Foxglove WebSocket client (the protocol's own messages, over the websockets library): what the
live-view test and benchmark subscribe with."""
import json
import struct
import threading

from websockets.sync.client import connect


class FoxgloveClient(threading.Thread):
    """Subscribes to `topics` once they are advertised; keeps every message received, by topic."""

    def __init__(self, url: str, topics: tuple[str, ...]):
        super().__init__(daemon=True)
        self.url, self.topics = url, topics
        self.subscribed, self.stop = threading.Event(), threading.Event()
        self.received: dict[str, list[tuple[int, bytes]]] = {t: [] for t in self.topics}
        self.advertised: dict[int, dict] = {}
        self._arrived = threading.Condition()

    def wait_for(self, topic: str, predicate, timeout: float) -> bool:
        """Until a message on topic satisfies predicate(decoded JSON), or the timeout (False)."""
        checked = 0

        def seen():
            nonlocal checked
            messages = self.received[topic]
            while checked < len(messages):
                checked += 1
                if predicate(json.loads(messages[checked - 1][1])):
                    return True
            return False
        with self._arrived:
            return self._arrived.wait_for(seen, timeout)

    def run(self):
        with connect(self.url, subprotocols=["foxglove.sdk.v1"]) as ws:
            topics = {}
            while not self.stop.is_set():
                try:
                    frame = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message["op"] == "advertise":
                        for channel in message["channels"]:
                            self.advertised[channel["id"]] = channel
                            topics[channel["topic"]] = channel["id"]
                        if all(t in topics for t in self.topics) and not self.subscribed.is_set():
                            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": i, "channelId": topics[t]} for i, t in enumerate(self.topics)]}))
                            self.subscribed.set()
                elif frame[0] == 0x01:          # message data: opcode, subscription id, log time, payload
                    subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                    with self._arrived:
                        self.received[self.topics[subscription]].append((log_time, bytes(frame[13:])))
                        self._arrived.notify_all()


def main(url: str) -> None:
    """A client in its own process, as Foxglove is: every channel subscribed, "subscribed" on
    stdout once it is, and at the end of stdin the count of messages received, as JSON."""
    import sys

    client = FoxgloveClient(url, tuple(sys.argv[2:]))
    client.start()
    client.subscribed.wait(10)
    print("subscribed", flush=True)
    sys.stdin.read()
    client.stop.set()
    client.join(5)
    print(json.dumps({topic: len(messages) for topic, messages in client.received.items()}), flush=True)


if __name__ == "__main__":
    import sys
    main(sys.argv[1])
