"""The Rerun viewer: open a recording in a window or serve it to the browser (``view``,
``run --live``); where the viewer processes explog starts listen and how they are started.

``explog view --web`` and ``explog run --live --web`` start one ``rerun --serve-web`` process:
the web viewer over HTTP on ``web_port`` and the gRPC proxy the recording streams to on
``grpc_port``, both bound to ``bind`` (127.0.0.1 unless ``--bind`` says otherwise). Neither
port has authentication, so a ``--bind`` other than loopback is announced as what it is: the
address and ports listened on, the URL a browser elsewhere opens, and a warning that anyone
who can reach them sees the recording (:meth:`WebAddress.announcement`). Rerun itself logs
"Address already in use" on a busy port and goes on (the browser then shows whatever the
other process serves), so both ports are checked here first: a busy one is bad input (one
line, exit 2).

Rerun's viewer prints a first-run banner about its anonymous usage analytics and colours its
log lines. Its processes started here get ``CI=1`` (which Rerun 0.41 reads as "no analytics":
no banner, no usage data) and, when stderr is not a terminal, ``NO_COLOR=1`` and
``RUST_LOG_STYLE=never``. ``rerun analytics disable`` turns the analytics off for every Rerun
process of the user.
"""

from __future__ import annotations

import errno
import ipaddress
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from explorer.errors import InputError

DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876
DEFAULT_BIND = "127.0.0.1"
_ANY = ("0.0.0.0", "::", "")


@dataclass(frozen=True)
class WebAddress:
    """Where the web viewer and its gRPC stream listen."""

    web_port: int = DEFAULT_WEB_PORT
    grpc_port: int = DEFAULT_GRPC_PORT
    bind: str = DEFAULT_BIND

    def __post_init__(self) -> None:
        for name in ("web_port", "grpc_port"):
            port = getattr(self, name)
            if not 1 <= port <= 65535:
                raise InputError(f"--{name.replace('_', '-')} {port}: pass a port in 1-65535")
        if self.web_port == self.grpc_port:
            raise InputError(
                f"--web-port and --grpc-port are both {self.web_port}; pass two different ports"
            )

    @property
    def host(self) -> str:
        """The host a browser on this machine opens (the bind address, or 127.0.0.1 for all)."""
        return "127.0.0.1" if self.bind in _ANY else self.bind

    @property
    def is_loopback(self) -> bool:
        """Whether only this machine can reach the ports (127.0.0.0/8, ::1, localhost)."""
        if self.bind == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.bind).is_loopback
        except ValueError:  # a host name: whatever it resolves to, it is not named loopback
            return False

    @property
    def public_host(self) -> str:
        """The host a browser opens: the bind address, or this machine's name for every
        interface (a browser elsewhere cannot open 127.0.0.1)."""
        return socket.gethostname() if self.bind in _ANY else self.bind

    @property
    def grpc_url(self) -> str:
        return f"rerun+http://{_url_host(self.public_host)}:{self.grpc_port}/proxy"

    @property
    def url(self) -> str:
        """The address to open in a browser: the web viewer, connected to the gRPC stream."""
        host = _url_host(self.public_host)
        return f"http://{host}:{self.web_port}/?url={quote(self.grpc_url, safe='')}"

    def announcement(self) -> list[str]:
        """The stderr lines that say where the viewer is: its URL and, off loopback, where it
        listens and a warning (the ports are unauthenticated)."""
        lines = [f"explog: web viewer at {self.url}"]
        if not self.is_loopback:
            where = "every interface" if self.bind in _ANY else "a non-loopback address"
            lines.append(
                f"explog: warning: listening on {_url_host(self.bind or '0.0.0.0')}:"
                f"{self.web_port} (web) and :{self.grpc_port} (gRPC), {where}, without "
                "authentication: anyone who can reach this machine can watch the recording; "
                "pass --bind 127.0.0.1 to keep it local"
            )
        return lines


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def check_ports_free(address: WebAddress) -> None:
    """InputError naming the first of the two ports that cannot be bound at ``address.bind``."""
    for option, port in (("--web-port", address.web_port), ("--grpc-port", address.grpc_port)):
        family = socket.AF_INET6 if ":" in address.bind else socket.AF_INET
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            # Like the server's own listener: a connection in TIME_WAIT does not block it.
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind((address.bind, port))
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    raise InputError(
                        f"port {port} on {address.bind} is in use (another viewer or server?); "
                        f"pass {option} with a free port"
                    ) from None
                raise InputError(
                    f"cannot listen on {address.bind}:{port} ({exc.strerror}); "
                    "pass another --bind address"
                ) from None


def quiet_third_party_output(stream: object = None) -> None:
    """Off a terminal, ask the libraries that log from native code (Rerun's SDK, inside this
    process) for plain lines: ``NO_COLOR`` and ``RUST_LOG_STYLE=never``, unless already set.
    Called by the CLI before any command imports them."""
    out = stream if stream is not None else sys.stderr
    if not getattr(out, "isatty", lambda: False)():
        os.environ.setdefault("NO_COLOR", "1")
        os.environ.setdefault("RUST_LOG_STYLE", "never")


def rerun_executable() -> list[str]:
    """The Rerun viewer command: the binary inside this Python's ``rerun_cli`` package (so that
    the process explog stops is the viewer itself, not a Python wrapper around it), else the
    venv's ``rerun`` script, else one on PATH, else the module."""
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin:
        binary = Path(spec.origin).parent / "rerun"
        if binary.is_file() and os.access(binary, os.X_OK):
            return [str(binary)]
    beside = Path(sys.executable).parent / "rerun"
    if beside.is_file():
        return [str(beside)]
    found = shutil.which("rerun")
    if found:
        return [found]
    return [sys.executable, "-m", "rerun_cli"]


def viewer_env(*, stream: object = None) -> dict[str, str]:
    """The environment of a Rerun process started here (see the module docstring)."""
    env = dict(os.environ)
    env.setdefault("CI", "1")
    out = stream if stream is not None else sys.stderr
    if not getattr(out, "isatty", lambda: False)():
        env.setdefault("NO_COLOR", "1")
        env.setdefault("RUST_LOG_STYLE", "never")
    return env


def serve_web_command(address: WebAddress, recording: Path | None = None) -> list[str]:
    """``rerun --serve-web`` on ``address``, serving ``recording`` or (None) the stream that a
    logging process sends to ``address.grpc_url``."""
    command = [
        *rerun_executable(),
        "--serve-web",
        "--bind",
        address.bind,
        "--web-viewer-port",
        str(address.web_port),
        "--port",
        str(address.grpc_port),
    ]
    return command if recording is None else [*command, str(recording)]


def start_web_viewer(
    address: WebAddress, recording: Path | None = None, *, timeout_s: float = 30.0
) -> subprocess.Popen[bytes]:
    """Start the web viewer process and return it once both ports accept connections.

    The ports are checked first (a busy one is an InputError); a process that exits before
    listening is an InputError too, with its last line.
    """
    check_ports_free(address)
    # Its own log goes to an unnamed temporary file: read for the one line of an early exit,
    # never a pipe that could fill up (or break) once nothing reads it.
    log = tempfile.TemporaryFile()
    process = subprocess.Popen(
        serve_web_command(address, recording),
        env=viewer_env(),
        stdin=subprocess.DEVNULL,
        stdout=log,
        stderr=log,
        start_new_session=True,  # its own process group: stop() ends it and any child
    )
    deadline = time.monotonic() + timeout_s
    pending = [address.web_port, address.grpc_port]
    while pending:
        if process.poll() is not None:
            log.seek(0)
            err = log.read().decode(errors="replace")
            log.close()
            last = err.strip().splitlines()[-1:] or [f"exit code {process.returncode}"]
            raise InputError(f"the Rerun web viewer did not start: {last[0].strip()}")
        try:
            with socket.create_connection((address.host, pending[0]), timeout=0.5):
                pending.pop(0)
        except OSError:
            if time.monotonic() > deadline:
                stop(process)
                raise InputError(
                    f"the Rerun web viewer did not listen on {address.host}:{pending[0]} "
                    f"within {timeout_s:.0f} s"
                ) from None
            time.sleep(0.1)
    log.close()  # the process keeps its own descriptor
    return process


def serve_until_interrupted(process: subprocess.Popen[bytes]) -> None:
    """Wait on the viewer process; Ctrl-C (or its exit) ends it."""
    try:
        process.wait()
    except KeyboardInterrupt:
        pass
    finally:
        stop(process)


def stop(process: subprocess.Popen[bytes]) -> None:
    """End a viewer process started here and its process group (terminate, then kill)."""
    import signal

    def _signal(sig: int) -> None:
        try:
            os.killpg(process.pid, sig)  # the group start_web_viewer gave it
        except (ProcessLookupError, PermissionError):
            pass

    if process.poll() is None:
        _signal(signal.SIGTERM)
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            _signal(signal.SIGKILL)
            process.wait()


NO_DISPLAY = "no display to open the Rerun viewer on (DISPLAY and WAYLAND_DISPLAY are unset)"


def has_display() -> bool:
    """Whether a native viewer window can open here."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def view_log(
    path: Path,
    *,
    web: bool = False,
    address: WebAddress | None = None,
    dry_run: bool = False,
) -> list[str]:
    """Open the Rerun viewer on a ``.rrd``, or on an MCAP log replayed to a temporary ``.rrd``;
    with ``web``, serve it to a browser at ``address`` (ports checked first) until Ctrl-C.

    Returns the viewer command; with ``dry_run`` only builds it (and still replays an MCAP).
    """
    if not path.is_file():
        raise FileNotFoundError(2, "no such log file", str(path))
    if not web and not has_display():
        raise InputError(NO_DISPLAY + "; pass --web to serve it to a browser")
    address = address or WebAddress()
    if web and not dry_run:
        check_ports_free(address)  # before the replay: a busy port fails at once
    tmp: Path | None = None
    if path.suffix == ".rrd":
        recording = path
    else:
        from recorder import replay_to_rrd

        tmp = Path(tempfile.mkdtemp(prefix="explog-view-"))
        recording = tmp / (path.name.split(".")[0] + ".rrd")
        replay_to_rrd(path, recording)
    if web:
        command = serve_web_command(address, recording)
    else:
        command = [*rerun_executable(), str(recording)]
    try:
        if not dry_run and web:
            process = start_web_viewer(address, recording)
            for line in address.announcement():
                print(line, file=sys.stderr)
            print("explog: serving until Ctrl-C", file=sys.stderr)
            serve_until_interrupted(process)
        elif not dry_run:
            # returns when the viewer window closes
            subprocess.run(command, check=False, env=viewer_env())
    finally:
        if tmp is not None and not dry_run:
            shutil.rmtree(tmp, ignore_errors=True)
    return command
