"""The local meshcat server: meshcat's own bridge, on the address asked for, tied to its run.

``start_server`` runs this file as a subprocess (by path, so it imports meshcat and
tornado only, not the twin). Three things differ from ``meshcat-server``:

* the page (HTTP and its websocket) listens on ``--host`` (127.0.0.1 unless the user
  opened it); the command socket always listens on 127.0.0.1 only;
* it takes a batch of commands in one request (:data:`BATCH`, :func:`pack_batch`:
  meshcat's own ``[command, path, data]`` frames, each behind its three lengths) and
  answers once; a stream sending a frame's dozen transforms then gives the control
  loop's thread the GIL back twice a frame, not twice a transform;
* the server watches its parent and exits as soon as the parent is gone, however it
  ended (SIGKILL included). ``prctl(PR_SET_PDEATHSIG)`` would fire when the *thread* that
  started the server ends, which need not be the end of the run; the parent's pid is the
  process itself, so the server polls ``getppid`` (every :data:`PARENT_POLL` seconds);
* ``/static/`` is the twin's page: meshcat's viewer plus camera buttons, the episode's
  status in large type over the view (:mod:`twin.viewer.page_status` sends it) and a
  notice when the run's server goes away; the page then polls its address and reloads
  itself when the next run's server answers there (docs/viewer.md, "When a run ends").
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import socket
import struct
import subprocess
import sys

PARENT_POLL = 0.2  # [s]
BATCH = b"twin_batch"  # a request of many commands (twin.viewer.connection sends it to a server started here)
_LENGTHS = struct.Struct("<III")


def pack_batch(requests: list[list[bytes]]) -> bytes:
    """Many commands' frames as one request's payload: each command's three frame lengths,
    then its frames (a few microseconds a command, where msgpack took tens)."""
    return b"".join(_LENGTHS.pack(*map(len, frames)) + b"".join(frames) for frames in requests)


def unpack_batch(payload: bytes) -> list[list[bytes]]:
    """The commands of :func:`pack_batch`'s payload."""
    commands, at = [], 0
    while at < len(payload):
        lengths = _LENGTHS.unpack_from(payload, at)
        at += _LENGTHS.size
        frames = []
        for n in lengths:
            frames.append(payload[at : at + n])
            at += n
        commands.append(frames)
    return commands
READY_TIMEOUT = 20.0  # [s] for the server's first two lines
VIEW_BUTTONS = (
    ("perspective", "Start view"), ("top", "Board from above"), ("side", "Arm from the side"),
    ("person", "The person's side"),
)

PAGE = """<!DOCTYPE html>
<html>
<head><meta charset=utf-8><meta name="viewport" content="width=device-width, initial-scale=1">
<title>MICO board twin</title>
<style>
  body { margin: 0; font-family: sans-serif; }
  #meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
  #twin-views { position: absolute; left: 8px; bottom: 8px; display: flex; gap: 4px; flex-wrap: wrap; }
  #twin-views button { font-size: 13px; padding: 4px 8px; opacity: 0.85; }
  #twin-notice { position: absolute; left: 50%; top: 40%; transform: translate(-50%, -50%);
    max-width: min(90vw, 560px); padding: 16px 20px; background: #fff3c4; color: #222;
    border: 2px solid #c9a227; border-radius: 6px; font-size: 16px; line-height: 1.4; display: none; }
  #twin-notice.twin-words { font-size: max(24px, min(3vw, 4.6vh)); max-width: min(90vw, 900px); }
  /* Read from 2 m: 36 px at 1280 x 800, never under 24 px; it wraps inside the page and
     scrolls rather than run off it. */
  #twin-status { position: absolute; left: 50%; bottom: 48px; transform: translateX(-50%);
    width: max-content; max-width: calc(100vw - 32px); max-height: calc(100vh - 96px); overflow-y: auto;
    box-sizing: border-box; padding: 0.35em 0.8em; border-radius: 10px; background: rgba(18, 18, 18, 0.82);
    color: #fff; text-align: center; font-size: max(24px, min(3vw, 4.6vh)); line-height: 1.25;
    overflow-wrap: anywhere; display: none; }
  #twin-status .twin-line + .twin-line { font-size: 0.85em; margin-top: 0.15em; }
  #twin-status .twin-line:first-child { font-weight: bold; }
  #twin-status .twin-bar { width: 70%; height: 0.45em; margin: 0.35em auto 0.15em; border: 2px solid #ccc; }
  #twin-status .twin-bar div { height: 100%; background: #eee; }
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="twin-views">BUTTONS</div>
<div id="twin-status" role="status" aria-live="polite"></div>
<div id="twin-notice"><b>This run has ended</b>: its meshcat server closed, and what you see is
its last frame.<br>Start the next run on this machine (e.g. <code>twin run --meshcat</code>):
this tab shows it by itself, on this same address. Otherwise close the tab.</div>
<script type="text/javascript" src="main.min.js"></script>
<script>
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  var CAMERA = ["Cameras", "default", "rotated", "<object>"];
  function twinView(name) {
    // The twin stores each view's camera position (meshcat's y-up camera frame) as the
    // position of an empty node /meshcat/twin/views/NAME.
    var p = viewer.scene_tree.find(["meshcat", "twin", "views", name]).object.position;
    if (p.lengthSq() > 0) { viewer.set_property(CAMERA, "position", [p.x, p.y, p.z]); viewer.set_dirty(); }
  }
  // The twin's status and notice arrive as the userData of empty groups (set_object),
  // read here as each command arrives (twin/viewer/page_status.py).
  var TWIN_STATUS = "/meshcat/twin_page/status", TWIN_NOTICE = "/meshcat/twin_page/notice";
  var twinNotice = null;
  function twinStatus(data) {
    var box = document.getElementById("twin-status");
    box.textContent = "";
    var lines = data ? data.lines : [];
    lines.forEach(function (text) {
      var line = document.createElement("div");
      line.className = "twin-line";
      line.textContent = text;
      box.appendChild(line);
    });
    if (data && data.progress !== null && data.progress !== undefined) {
      var bar = document.createElement("div"), fill = document.createElement("div");
      bar.className = "twin-bar";
      fill.style.width = (100 * data.progress) + "%";
      bar.appendChild(fill);
      box.appendChild(bar);
    }
    box.style.display = lines.length ? "block" : "none";
  }
  function twinCovers(deleted, path) { return (path + "/").indexOf(deleted + "/") === 0; }
  var twinHandle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {
    if (cmd.type == "set_object" && cmd.path == TWIN_STATUS) twinStatus(cmd.object.object.userData);
    if (cmd.type == "set_object" && cmd.path == TWIN_NOTICE) twinNotice = cmd.object.object.userData.text;
    if (cmd.type == "delete" && twinCovers(cmd.path, TWIN_STATUS)) twinStatus(null);
    if (cmd.type == "delete" && twinCovers(cmd.path, TWIN_NOTICE)) twinNotice = null;
    twinHandle(cmd);
  };
  function twinEnded() {
    var notice = document.getElementById("twin-notice");
    if (twinNotice !== null) {
      // A participant's page: their words, not the developer's; the status goes with it.
      notice.textContent = twinNotice;
      notice.className = "twin-words";
      twinStatus(null);
    }
    notice.style.display = "block";
    window.twinRunEnded = true;
    setTimeout(twinPoll, 1000);
  }
  function twinPoll() {
    fetch("/static/", {cache: "no-store"}).then(function (r) {
      if (r.ok) { location.reload(); } else { setTimeout(twinPoll, 1000); }
    }).catch(function () { setTimeout(twinPoll, 1000); });
  }
  try {
    viewer.connect();
    viewer.connection.onclose = twinEnded;
  } catch (e) {
    console.info("Not connected to the meshcat websocket server: ", e);
  }
</script>
</body>
</html>
"""


def page_html() -> str:
    """The twin's page, served at ``/static/``."""
    buttons = "".join(f'<button onclick="twinView(\'{name}\')">{label}</button>' for name, label in VIEW_BUTTONS)
    return PAGE.replace("BUTTONS", buttons)


def public_address(host: str) -> str:
    """The address a browser elsewhere would use for a page listening on ``host``: the
    host itself, or for every interface (0.0.0.0, ::) this machine's outward address."""
    if host == "localhost" or not ipaddress.ip_address(host).is_unspecified:
        return f"[{host}]" if ":" in host else host
    try:
        # A UDP "connection" sends nothing; it only picks the interface of the default route.
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.connect(("192.0.2.1", 9))  # TEST-NET-1: never routed anywhere real
            return probe.getsockname()[0]
    except OSError:
        return socket.gethostname()


def start_server(host: str = "127.0.0.1", web_port: int | None = None) -> tuple[subprocess.Popen, str, str]:
    """Starts the server as a subprocess of this process; returns (process, zmq_url, web_url).

    Raises:
        RuntimeError: If it exits or does not report its addresses within :data:`READY_TIMEOUT`.
    """
    import select

    args = [sys.executable, "-u", os.path.abspath(__file__), "--host", host, "--parent", str(os.getpid())]
    if web_port is not None:
        args += ["--web-port", str(web_port)]
    # A session of its own: Ctrl-C in the terminal reaches the run, which closes the
    # server in order (a page's last frame is sent first); the parent watch covers the rest.
    process = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, start_new_session=True
    )
    lines: list[str] = []
    buffer = b""
    while len(lines) < 2:
        ready, _, _ = select.select([process.stdout], [], [], READY_TIMEOUT)
        chunk = os.read(process.stdout.fileno(), 4096) if ready else b""
        if not chunk:
            process.kill()
            _, err = process.communicate()
            raise RuntimeError(
                f"the meshcat server exited or stayed silent (exit code {process.poll()}): "
                f"{err.decode('utf-8', 'replace').strip().splitlines()[-1:] or ''}"
            )
        buffer += chunk
        *done, buffer = buffer.split(b"\n")
        lines += [line.decode("utf-8").strip() for line in done if line.strip()]
    values = dict(line.split("=", 1) for line in lines[:2])
    process.stderr.close()  # nothing reads it from now on; the server writes none that matters
    return process, values["zmq_url"], values["web_url"]


def main(argv: list[str] | None = None) -> None:
    import tornado.ioloop
    import tornado.web
    from meshcat.servers import zmqserver

    parser = argparse.ArgumentParser(description="The twin's meshcat server (started by the twin).")
    parser.add_argument("--host", default="127.0.0.1", help="address the page listens on")
    parser.add_argument("--web-port", type=int, default=None, help="the page's port (default: first free from 7000)")
    parser.add_argument("--parent", type=int, required=True, help="pid of the run this server belongs to")
    args = parser.parse_args(argv)
    if os.getppid() != args.parent:
        return  # the run ended before the server started

    class PageHandler(tornado.web.RequestHandler):
        def get(self) -> None:
            self.set_header("Cache-Control", "no-store")
            self.write(page_html())

    class App(tornado.web.Application):
        def listen(self, port: int, **kwargs):
            return super().listen(port, address=args.host, **kwargs)

    class Replies:
        """Stands in for the command socket while a batch's commands run: keeps their answers."""

        def __init__(self) -> None:
            self.sent: list[bytes] = []

        def send(self, data: bytes) -> None:
            self.sent.append(data)

    class Bridge(zmqserver.ZMQWebSocketBridge):
        def handle_zmq(self, frames):
            if frames[0] != BATCH:
                return super().handle_zmq(frames)
            socket, replies = self.zmq_socket, Replies()
            self.zmq_socket = replies  # each command's "ok" is kept; the batch answers once
            try:
                for command in unpack_batch(frames[-1]):
                    if command[0] not in (c.encode() for c in zmqserver.MESHCAT_COMMANDS):
                        replies.send(b"error: a batch holds drawing commands only")
                        continue
                    super().handle_zmq(list(command))
            finally:
                self.zmq_socket = socket
            errors = [r for r in replies.sent if r != b"ok"]
            socket.send(errors[0] if errors else b"ok")

        def make_app(self):
            return App([
                (r"/static/(?:index\.html)?", PageHandler),
                (r"/static/(.*)", zmqserver.StaticFileHandlerNoCache,
                 {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
                (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
            ])

    bridge = Bridge(host="127.0.0.1", port=args.web_port)  # zmq on 127.0.0.1 only
    bridge.web_url = f"http://{public_address(args.host)}:{bridge.fileserver_port}/static/"
    sys.stderr = open(os.devnull, "w")  # meshcat logs every websocket; nobody reads it
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}")

    def watch_parent() -> None:
        if os.getppid() != args.parent:
            os._exit(0)

    tornado.ioloop.PeriodicCallback(watch_parent, PARENT_POLL * 1000).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
