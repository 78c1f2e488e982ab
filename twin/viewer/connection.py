"""A connection to a meshcat server that never blocks for longer than its timeout.

meshcat's own ``ViewerWindow`` waits forever for the server's reply, so a server that
went away would freeze its caller. :class:`MeshcatConnection` speaks the same protocol
(the server's REP socket answers each command) with send and receive timeouts, and
serves as the ``window`` of a :class:`meshcat.Visualizer`, so the whole path API stays
available. Inside :meth:`MeshcatConnection.batch` commands go out back to back and their
answers are collected at the end: one wait per batch instead of one per command, which
matters to a thread that must win the GIL back from a busy control loop after each wait::

    connection = MeshcatConnection()          # starts a local meshcat-server
    vis = meshcat.Visualizer(window=connection)
    vis["ball"].set_object(meshcat.geometry.Sphere(0.02))
"""

from __future__ import annotations

import base64
import contextlib
import ipaddress
import re
import subprocess
import urllib.parse
from typing import Iterator

import umsgpack
import zmq
from twin.viewer.errors import ViewerError
from twin.viewer.options import LOOPBACK, check_host
from twin.viewer.server import BATCH, pack_batch, start_server

ZMQ_URL_FORM = "tcp://HOST:PORT"
_ZMQ_URL = re.compile(r"^tcp://(?P<host>[A-Za-z0-9.\-]+|\[[0-9A-Fa-f:.]+\]):(?P<port>\d{1,5})$")


def check_zmq_url(url: str) -> str:
    """Returns ``url`` if it has the form ``tcp://HOST:PORT`` with a port in 1..65535.

    Raises:
        ViewerError: Naming the valid form.
    """
    match = _ZMQ_URL.match(url)
    if match is None or not 1 <= int(match["port"]) <= 65535:
        raise ViewerError(
            f"Invalid meshcat server address {url!r}; expected {ZMQ_URL_FORM} "
            f"with a port in 1..65535, e.g. tcp://192.168.1.20:6000."
        )
    return url


def _is_loopback(host: str) -> bool:
    try:
        return host == "localhost" or ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class MeshcatConnection:
    """A meshcat server, started here or reached at ``zmq_url``.

    Args:
        zmq_url: ``tcp://HOST:PORT`` of a running ``meshcat-server``; None starts one as
            a subprocess on this machine (:mod:`twin.viewer.server`, closed with
            :meth:`close`, and gone by itself when this process is).
        timeout: Longest wait for the server's reply to one command [s].
        host: Address the page of a server started here listens on (127.0.0.1: this
            machine only; 0.0.0.0: every interface). Its command socket is on 127.0.0.1.
        web_port: The page's port of a server started here; None: the first free from 7000.

    Attributes:
        zmq_url: Where commands go.
        web_url: The page to open in a browser.

    Raises:
        ViewerError: If the server does not start or does not answer within ``timeout``.
    """

    def __init__(
        self, zmq_url: str | None = None, timeout: float = 2.0, host: str = LOOPBACK, web_port: int | None = None
    ) -> None:
        if not timeout > 0:
            raise ViewerError(f"timeout must be > 0 [s], got {timeout!r}.")
        self.timeout = float(timeout)
        self._context = zmq.Context.instance()
        self._socket: zmq.Socket | None = None
        self._batch: list[list[bytes]] | None = None
        self.server: subprocess.Popen | None = None
        if zmq_url is None:
            try:
                self.server, self.zmq_url, self.web_url = start_server(check_host(host), web_port)
            except (RuntimeError, OSError) as exc:
                raise ViewerError(f"The local meshcat-server did not start: {exc}") from exc
            self.reconnect()
        else:
            self.zmq_url = check_zmq_url(zmq_url)
            self.reconnect()
            self.web_url = self._public_web_url(self.request(b"url").decode("utf-8"))
            # meshcat's own client reconnects after asking for the URL: the server's
            # receive callback misbehaves otherwise until a reconnect.
            self.reconnect()

    def _public_web_url(self, web_url: str) -> str:
        # meshcat-server reports its page on 127.0.0.1 but serves it on every interface; a
        # browser on another machine reaches it under the host we reached the server at.
        zmq_host = urllib.parse.urlsplit(self.zmq_url).hostname or ""
        page = urllib.parse.urlsplit(web_url)
        if _is_loopback(page.hostname or "") and not _is_loopback(zmq_host):
            netloc = zmq_host + (f":{page.port}" if page.port else "")
            return urllib.parse.urlunsplit(page._replace(netloc=netloc))
        return web_url

    def reconnect(self) -> None:
        """Drops the socket (and any answers still due on it) and opens a fresh one."""
        if self._socket is not None:
            self._socket.close(linger=0)
        # A DEALER talks to the server's REP socket like a REQ would, but may have several
        # requests in flight (each behind an empty delimiter frame).
        socket = self._context.socket(zmq.DEALER)
        timeout_ms = int(self.timeout * 1000)
        socket.setsockopt(zmq.SNDTIMEO, timeout_ms)
        socket.setsockopt(zmq.RCVTIMEO, timeout_ms)
        socket.setsockopt(zmq.LINGER, 0)
        socket.connect(self.zmq_url)
        self._socket = socket

    def request(self, *frames: bytes) -> bytes:
        """One exchange with the server; returns its answer.

        Raises:
            ViewerError: If the server does not answer within the timeout (the socket is
                then reopened, ready for the next request).
        """
        return self._exchange([list(frames)])[0]

    def _exchange(self, requests: list[list[bytes]]) -> list[bytes]:
        if self._socket is None:
            raise ViewerError(f"The connection to the meshcat server at {self.zmq_url} is closed.")
        try:
            for frames in requests:
                self._socket.send_multipart([b"", *frames])
            return [self._socket.recv_multipart()[-1] for _ in requests]
        except zmq.ZMQError as exc:
            self.reconnect()
            raise ViewerError(
                f"The meshcat server at {self.zmq_url} did not answer within {self.timeout:g} s "
                f"({exc}). Start one there with `meshcat-server --zmq-url {self.zmq_url}`, or "
                f"check the host and port."
            ) from exc

    def send(self, command) -> None:
        """Sends one meshcat command (``meshcat.commands.*``); the ``window`` protocol."""
        data = command.lower()
        self.send_packed(data["type"], data["path"], umsgpack.packb(data))

    def send_packed(self, kind: str, path: str, packed: bytes) -> None:
        """Sends a command already packed with msgpack (``kind`` and ``path`` as inside it)."""
        frames = [kind.encode("utf-8"), path.encode("utf-8"), packed]
        if self._batch is not None:
            self._batch.append(frames)
        else:
            self._exchange([frames])

    @contextlib.contextmanager
    def batch(self) -> Iterator[None]:
        """Commands sent inside go out together at the end, and their answers are awaited.
        A server started here takes them as one request (:data:`twin.viewer.server.BATCH`).

        Raises:
            ViewerError: As :meth:`request`, on leaving the block.
        """
        self._batch = []
        try:
            yield
            requests = self._batch
        finally:
            self._batch = None
        if self.server is not None and len(requests) > 1:
            # Each send and receive gives the GIL away and takes it back from the loop.
            answer = self._exchange([[BATCH, b"", pack_batch(requests)]])[0]
            if answer != b"ok":
                raise ViewerError(f"The meshcat server at {self.zmq_url} refused a batch of commands: {answer!r}.")
        else:
            self._exchange(requests)

    def scene_html(self) -> str:
        """The server's scene as one self-contained HTML page (its ``get_scene``)."""
        return self.request(b"get_scene").decode("utf-8")

    def scene_commands(self) -> list[dict]:
        """The commands the server holds (the last of each kind per path), decoded.

        The server only gives its scene away as :meth:`scene_html`, which embeds each
        command as a base64 msgpack blob; this reads them back, to check what a browser
        that connects now would be sent.
        """
        blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", self.scene_html())
        return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]

    def close(self) -> None:
        """Closes the socket and stops the server if this connection started it."""
        if self._socket is not None:
            self._socket.close(linger=0)
            self._socket = None
        if self.server is not None:
            self.server.kill()
            self.server.wait()
            self.server = None

    def __enter__(self) -> MeshcatConnection:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
