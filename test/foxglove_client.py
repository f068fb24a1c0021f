"""A client of the Foxglove WebSocket protocol, written from its specification (subprotocol
foxglove.sdk.v1): JSON `serverInfo` and `advertise` from the server, `subscribe` from the
client, binary message frames (opcode 0x01, subscription id u32, log time u64, payload).
Decodes with the advertised schema through mcap_ros2, a reader independent of sled_ros.
For the foxglove node's tests and its benchmark."""

from __future__ import annotations

import contextlib
import json
import struct
import threading
import time

from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from websockets.sync.client import connect

SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA = 0x01


class FoxgloveClient:
    """Connects, collects the advertised channels; subscribe() then receives on a thread."""

    def __init__(self, url: str, timeout_s: float = 10.0):
        self._exit = contextlib.ExitStack()
        self.ws = self._exit.enter_context(connect(url, subprotocols=[SUBPROTOCOL], open_timeout=timeout_s,
                                                   max_size=None))
        self.subprotocol = self.ws.subprotocol
        self.server_info: dict = {}
        self.channels: dict[str, dict] = {}  # topic -> advertised channel
        self.received: dict[str, list[tuple[int, bytes]]] = {}  # topic -> (log time, payload)
        self._by_subscription: dict[int, str] = {}
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        try:
            for frame in self.ws:
                if isinstance(frame, str):
                    self._control(json.loads(frame))
                elif frame and frame[0] == MESSAGE_DATA:
                    subscription, log_time = struct.unpack_from('<IQ', frame, 1)
                    topic = self._by_subscription.get(subscription)
                    if topic is not None:
                        self.received[topic].append((log_time, bytes(frame[13:])))
        except Exception:  # noqa: BLE001 - the connection closed
            pass
        finally:
            self._closed.set()

    def _control(self, message: dict) -> None:
        with self._lock:
            if message.get('op') == 'serverInfo':
                self.server_info = message
            elif message.get('op') == 'advertise':
                for channel in message['channels']:
                    self.channels[channel['topic']] = channel
            elif message.get('op') == 'unadvertise':
                ids = set(message['channelIds'])
                self.channels = {t: c for t, c in self.channels.items() if c['id'] not in ids}

    def wait_for_channels(self, topics, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not set(topics) <= set(self.channels):
            if time.monotonic() > deadline:
                raise TimeoutError(f'not advertised within {timeout_s} s: {sorted(set(topics) - set(self.channels))}')
            time.sleep(0.02)

    def subscribe(self, topics) -> None:
        subscriptions = []
        for topic in topics:
            sid = len(self._by_subscription) + 1
            self._by_subscription[sid] = topic
            self.received.setdefault(topic, [])
            subscriptions.append({'id': sid, 'channelId': self.channels[topic]['id']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subscriptions}))

    def decoder(self, topic: str):
        """A function of a payload: the message, decoded with the advertised schema alone."""
        channel = self.channels[topic]
        assert channel['encoding'] == 'cdr'
        assert channel['schemaEncoding'] == 'ros2msg'
        schema = Schema(id=channel['id'], name=channel['schemaName'], encoding='ros2msg',
                        data=channel['schema'].encode())
        return DecoderFactory().decoder_for('cdr', schema)

    def close(self) -> None:
        self._exit.close()
        self._closed.wait(5.0)
