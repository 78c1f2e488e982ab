"""A local meshcat server whose web page listens on one address: 127.0.0.1 unless told.

``meshcat-server`` serves its page on every network interface (tornado's ``listen`` on
the empty address), so anyone who reaches the machine could watch a session, a
participant's included. This server is meshcat's own bridge with the page bound to
``web_host``; its command port stays on 127.0.0.1 as meshcat's does. Opening the page to
the network takes an explicit address (``--meshcat-host 0.0.0.0`` on the command line).

    python -m twin.viewer.local_server --web-host 127.0.0.1
"""

from __future__ import annotations

import argparse
import atexit
import functools
import os
import re
import subprocess
import sys
import urllib.parse
from pathlib import Path

LOOPBACK = "127.0.0.1"
_ANY = ("0.0.0.0", "::", "")


def start_local_server(web_host: str = LOOPBACK) -> tuple[subprocess.Popen, str, str]:
    """Starts the server as a subprocess; returns it, its zmq URL and its page's URL.

    Raises:
        RuntimeError: If the server ends before it says where it listens (the message
            carries its error output, e.g. an address this machine does not have).
    """
    env = dict(os.environ)
    # The child imports this package as the parent does, installed or from a checkout.
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    server = subprocess.Popen(
        [sys.executable, "-u", "-m", "twin.viewer.local_server", "--web-host", web_host],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, start_new_session=True,
    )  # fmt: skip
    urls: dict[str, str] = {}
    while len(urls) < 2:
        line = server.stdout.readline().decode("utf-8").strip()
        match = re.match(r"^(zmq_url|web_url)=(.*)$", line)
        if match:
            urls[match[1]] = match[2]
        elif not line and server.poll() is not None:
            error = server.stderr.read().decode("utf-8").strip().splitlines()
            raise RuntimeError(error[-1] if error else f"exit code {server.returncode}")
    atexit.register(_stop, server)
    return server, urls["zmq_url"], urls["web_url"]


def _stop(server: subprocess.Popen) -> None:
    if server.poll() is None:
        server.kill()
        server.wait()


def page_url(web_url: str, web_host: str) -> str:
    """The page's URL under ``web_host`` (meshcat names it under its command host)."""
    if web_host in _ANY:
        return web_url
    page = urllib.parse.urlsplit(web_url)
    host = f"[{web_host}]" if ":" in web_host else web_host
    return urllib.parse.urlunsplit(page._replace(netloc=f"{host}:{page.port}"))


def main() -> None:
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class Bridge(ZMQWebSocketBridge):
        """meshcat's bridge, its page served on ``web_host`` only."""

        def __init__(self, web_host: str) -> None:
            self.web_host = web_host
            super().__init__()
            self.web_url = page_url(self.web_url, web_host)

        def make_app(self):
            app = super().make_app()
            app.listen = functools.partial(app.listen, address=self.web_host)
            return app

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--web-host", default=LOOPBACK, help="the page's address (default: 127.0.0.1)")
    args = parser.parse_args()
    bridge = Bridge(args.web_host)
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}")
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
