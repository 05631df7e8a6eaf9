"""A local MJPEG-over-HTTP camera for the tests: a thread on 127.0.0.1 that sends each pushed JPEG
as one ``multipart/x-mixed-replace`` part, and that can be stopped and started again on its port
(a camera that drops off the network and comes back)."""

from __future__ import annotations

import contextlib
import queue
import socket
import threading

import cv2
import numpy as np

BOUNDARY = "pvtppframe"


def jpeg(image: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    return buf.tobytes()


class MjpegServer:
    """``push(data)`` sends one part to the connected client (``with_length=False``: a part
    without Content-Length); ``stop()`` drops the client and stops listening; ``start()`` listens again."""

    def __init__(self, port: int = 0, content_type: str | None = None) -> None:
        self.port = port
        self.content_type = content_type or f"multipart/x-mixed-replace; boundary={BOUNDARY}"
        self.connections = 0
        self.connected = threading.Event()
        self._listener: socket.socket | None = None
        self._client: socket.socket | None = None
        self._parts: queue.Queue = queue.Queue()
        self._thread: threading.Thread | None = None
        self.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/stream.mjpg"

    def start(self) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", self.port))
        s.listen(4)
        self.port = s.getsockname()[1]
        self._listener = s
        self._parts = queue.Queue()
        self._thread = threading.Thread(target=self._serve, args=(s, self._parts), daemon=True)
        self._thread.start()

    def _serve(self, listener: socket.socket, parts: queue.Queue) -> None:
        try:
            client, _ = listener.accept()
        except OSError:
            return  # stopped before anyone connected
        client.recv(65536)  # the GET request (one small packet from http.client)
        # counted before the response: a client that has read it sees the count (a test may assert
        # it as soon as its open returns)
        self._client = client
        self.connections += 1
        self.connected.set()
        client.sendall(
            f"HTTP/1.0 200 OK\r\nContent-Type: {self.content_type}\r\nCache-Control: no-cache\r\n\r\n".encode()
        )
        while True:
            item = parts.get()
            if item is None:
                return
            try:
                client.sendall(item)
            except OSError:
                return

    def push(self, data: bytes, *, with_length: bool = True, content_type: str = "image/jpeg") -> None:
        head = f"--{BOUNDARY}\r\nContent-Type: {content_type}\r\n"
        if with_length:
            head += f"Content-Length: {len(data)}\r\n"
        self._parts.put(head.encode() + b"\r\n" + data + b"\r\n")

    def stop(self) -> None:
        self.connected.clear()
        self._parts.put(None)
        for s in (self._client, self._listener):
            if s is not None:
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
                s.close()
        self._client = self._listener = None
        if self._thread is not None:
            self._thread.join(timeout=5.0)
