"""A resident query process: ``pennate serve`` loads a reduced model once and answers
``pennate query`` for it, so that a query in a new process skips importing JAX and loading
the compiled solve (most of a cold query's time).

The two meet at a Unix socket whose name is a hash of the reduced-model file and the
configuration file (absolute paths), in a folder only this user can enter
(``$XDG_RUNTIME_DIR/pennate``, else ``<tmp>/pennate-<uid>``). A query sends one JSON line (its
arguments and working folder) and gets one JSON line back: its exit status, what it prints to
stdout and what it logs to stderr. Nothing is unpickled. When no process listens there,
``pennate query`` answers in its own process, as before. The server answers one query at a
time in the query's working folder, reloads the model when its file changes, and removes its
socket when it stops (Ctrl-C, SIGTERM, ``--idle``).

What each end trusts, as ``ssh-agent``'s socket does: the folder must be a real folder (no
symlink, ``lstat``) of this user with mode 0700, the socket a socket of this user, and each end
checks the other's uid (``SO_PEERCRED``). A request has at most :data:`MAX_REQUEST` bytes and
:data:`READ_TIMEOUT` seconds to arrive; each connection is read in its own thread, so a
silent client never blocks another, and the server stops within :data:`TICK` of SIGTERM. A
lock file next to the socket lets one server at a time bind it. A model file that changed and
no longer loads, or a configuration file that changed, makes the server refuse with a clear
message (restart it) rather than answer from what it loaded before. On the client's side, a
protocol mismatch, an unusable runtime folder or a socket of another user gives one warning
line and the query's own answer.

Only the standard library is imported at the top: the client side must stay light.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import logging
import os
import signal
import socket
import socketserver
import stat
import struct
import sys
import tempfile
import threading
import time
import traceback
from contextlib import contextmanager
from pathlib import Path

from fullfe.base.layout import rom_file

PROTOCOL = 2
"""The version of the request and answer format, sent with every request and answer (2: the
answer names it too)."""

MAX_REQUEST = 1 << 20
"""The most bytes a request may have (a query's arguments are a few hundred)."""

READ_TIMEOUT = 5.0
"""Seconds a client has to send its request; one that sends nothing is dropped."""

TICK = 0.2
"""Seconds between the server's checks of its stop flag (SIGTERM, ``--idle``)."""


class Unusable(ValueError):
    """A resident process that a query must not use: another user's socket, a protocol it
    does not speak, a runtime folder that is not private."""

QUERY_ARGS = ("profile", "csv", "out", "plot", "verify", "no_fallback")
"""The arguments of ``pennate query`` that a request carries."""

log = logging.getLogger(__name__)


def _why_not_private(folder: Path) -> str | None:
    """Why ``folder`` may not hold the sockets. Like :func:`fullfe.base.private.unsafe`, but
    stricter (no group or other bit at all: the socket names are private too) and repeated
    here because the query's client must not import ``fullfe`` (a test holds it to the
    standard library)."""
    st = os.lstat(folder)
    if stat.S_ISLNK(st.st_mode):
        return "it is a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return "it is not a folder"
    if st.st_uid != os.getuid():
        return f"it is owned by uid {st.st_uid}"
    if st.st_mode & 0o077:
        return f"its mode is {stat.S_IMODE(st.st_mode):04o}"
    return None


def runtime_dir() -> Path:
    """The folder of the sockets, private to this user (a real folder of this user, mode
    0700); :class:`Unusable` naming why not."""
    base = os.environ.get("XDG_RUNTIME_DIR")
    folder = (Path(base) / "pennate" if base else
              Path(tempfile.gettempdir()) / f"pennate-{os.getuid()}")
    try:
        if not os.path.lexists(folder):
            folder.mkdir(mode=0o700, parents=True)
        why = _why_not_private(folder)
    except OSError as err:
        raise Unusable(f"cannot use '{folder}' for a resident process's socket: {err}") from None
    if why is not None:
        raise Unusable(f"'{folder}' must belong to this user and be private to it (mode 0700) "
                       f"to hold a resident process's socket: {why}")
    return folder


def peer_uid(sock: socket.socket) -> int | None:
    """The uid of the process at the other end of a Unix socket (``SO_PEERCRED``), None
    where the system does not say."""
    try:
        creds = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    except (AttributeError, OSError):
        return None
    return struct.unpack("3i", creds)[1]


def rom_file_of(args) -> Path:
    """The reduced-model file ``pennate query``/``serve`` name: ``--rom``, else
    ``OUT/rom/rom.npz`` (:func:`fullfe.base.layout.rom_file`)."""
    return Path(args.rom) if args.rom else rom_file(args.out)


def socket_path(rom_file: str | Path, config: str | Path | None) -> Path:
    """Where the resident process of ``rom_file`` on ``config`` (None: the default) listens."""
    key = f"{Path(rom_file).resolve()}\0{'' if config is None else Path(config).resolve()}"
    return runtime_dir() / f"{hashlib.sha256(key.encode()).hexdigest()[:20]}.sock"


def ask(path: Path, request: dict, timeout: float | None = None) -> dict | None:
    """Send ``request`` to the process listening at ``path``; its answer, or ``None`` when
    none listens there (no socket, or one left behind by a process that has gone).
    :class:`Unusable` when the socket or the process at it is another user's, or when it
    answers in another protocol."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    if not stat.S_ISSOCK(st.st_mode) or st.st_uid != os.getuid():
        raise Unusable(f"'{path}' is not a socket of this user")
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(timeout)
        try:
            s.connect(str(path))
        except (ConnectionRefusedError, FileNotFoundError):
            return None
        uid = peer_uid(s)
        if uid not in (None, os.getuid()):
            raise Unusable(f"the process at '{path}' runs as uid {uid}, not as this user")
        try:
            s.sendall(json.dumps({"protocol": PROTOCOL, **request}).encode() + b"\n")
            s.shutdown(socket.SHUT_WR)
            data = b"".join(iter(lambda: s.recv(1 << 16), b""))
        except (ConnectionResetError, BrokenPipeError):  # it stopped before answering
            return None
    if not data:  # it stopped while answering
        return None
    try:
        answer = json.loads(data)
    except ValueError:
        answer = None
    if not isinstance(answer, dict) or answer.get("protocol") != PROTOCOL:
        got = answer.get("protocol") if isinstance(answer, dict) else None
        raise Unusable(f"the resident process at '{path}' speaks protocol {got!r}, not "
                       f"{PROTOCOL} (another version of pennate: restart `pennate serve`)")
    return answer


def query_via_resident(args) -> dict | None:
    """``pennate query``'s answer from the resident process serving its model and
    configuration, or ``None`` when there is none, or when it cannot be used (one warning
    line on stderr, then the query answers itself)."""
    request = {"query": {k: getattr(args, k) for k in QUERY_ARGS}, "cwd": os.getcwd()}
    try:
        return ask(socket_path(rom_file_of(args), args.config), request)
    except (Unusable, OSError) as err:
        print(f"pennate: warning: not using `pennate serve`: {err}; answering here",
              file=sys.stderr)
        return None


@contextmanager
def _captured_log():
    """The messages logged meanwhile, as a list (what the client prints to stderr)."""
    lines: list[str] = []

    class Collect(logging.Handler):
        def emit(self, record):
            lines.append(self.format(record))

    handler = Collect(logging.INFO)
    handler.setFormatter(logging.Formatter("%(message)s"))
    root = logging.getLogger()
    level = root.level
    root.addHandler(handler)
    root.setLevel(min(level, logging.INFO) if level else logging.INFO)  # as the CLI logs
    try:
        yield lines
    finally:
        root.removeHandler(handler)
        root.setLevel(level)


class Answerer:
    """Answers requests for one reduced-model file and configuration; loads them on
    creation (and compiles the solve), again when the file changes. It refuses to answer
    (status 2, a clear message) once the configuration file has changed, or while the model
    file has changed and does not load: never from a model it no longer has."""

    def __init__(self, rom_file: Path, config: Path | None):
        from fullfe.base.config import load_config
        from fullfe.muscle.model import build_model

        self.rom_file = Path(rom_file).resolve()
        self.config = None if config is None else Path(config).resolve()
        self.config_signature = self._config_signature()
        self.fom = build_model(load_config(config))
        self.broken = None
        self._load()

    def _signature(self) -> tuple:
        st = self.rom_file.stat()
        return st.st_mtime_ns, st.st_size

    def _config_signature(self) -> str | None:
        config = getattr(self, "config", None)
        return None if config is None else hashlib.sha256(config.read_bytes()).hexdigest()

    def _load(self) -> None:
        from rom.query import load_query_model

        self.signature = self._signature()
        self.loaded = load_query_model(self.fom, self.rom_file)
        self.loaded[0].solve_exported("L_A0.1")  # compiled now, not at the first query

    def _current(self) -> None:
        """Load the model again if its file changed; a ValueError naming why this server
        cannot answer (a changed configuration, a model that no longer loads)."""
        try:
            config = self._config_signature()
        except OSError as err:
            config = f"unreadable: {err}"
        if config != getattr(self, "config_signature", None):
            raise ValueError(f"the configuration '{self.config}' changed since `pennate serve` "
                             f"loaded it: restart `pennate serve` (or query with --local)")
        if self._signature() != self.signature:
            log.info(f"{self.rom_file} changed: loading it again")
            self.broken = None
            try:
                self._load()
            except Exception as err:  # noqa: BLE001  (refused below, until it loads)
                self.loaded, self.broken = None, f"{type(err).__name__}: {err}"
        if getattr(self, "broken", None):
            raise ValueError(f"'{self.rom_file}' changed and does not load ({self.broken}): "
                             f"this server answers nothing from the model it had; fix or "
                             f"retrain it, or restart `pennate serve`")

    def __call__(self, request: dict) -> dict:
        if request.get("protocol") != PROTOCOL:
            return {"protocol": PROTOCOL, "status": 2, "stdout": [], "stderr": [
                f"pennate: error: request format {request.get('protocol')!r}, this server "
                f"speaks {PROTOCOL}: restart `pennate serve`"]}
        if "query" not in request:  # a ping
            return {"protocol": PROTOCOL, "status": 0, "rom": str(self.rom_file),
                    "pid": os.getpid()}
        here = os.getcwd()
        with _captured_log() as lines:
            try:
                os.chdir(request["cwd"])
                self._current()
                status, stdout = self._query(request["query"])
            except ValueError as err:  # bad input or a stale server: as the CLI says it
                status, stdout = 2, []
                lines.append(f"pennate: error: {err}")
            except Exception:  # noqa: BLE001  (reported to the client; the server goes on)
                status, stdout = 1, []
                lines.append(traceback.format_exc())
            finally:
                os.chdir(here)
        return {"protocol": PROTOCOL, "status": status, "stdout": stdout, "stderr": lines,
                "pid": os.getpid()}

    def _query(self, q: dict) -> tuple[int, list[str]]:
        from rom.query import query

        spec = q["csv"] or q["profile"]
        if not spec:
            raise ValueError("give --profile SPEC or --csv FILE")
        res = query(self.fom, spec, self.rom_file, Path(q["out"]), plot=q["plot"],
                    verify=q["verify"], fallback=not q["no_fallback"], loaded=self.loaded)
        return (0 if res.trusted else 1), res.lines()


class _Handler(socketserver.StreamRequestHandler):
    timeout = READ_TIMEOUT  # on the connection: a silent client is dropped

    def handle(self):
        t0 = time.perf_counter()
        uid = peer_uid(self.request)
        if uid not in (None, os.getuid()):
            log.warning(f"refused a connection from uid {uid}")
            return
        try:
            line = self.rfile.readline(MAX_REQUEST + 1)
        except OSError:  # nothing within READ_TIMEOUT, or the client went away
            return
        if len(line) > MAX_REQUEST:
            answer = {"protocol": PROTOCOL, "status": 2, "stdout": [], "stderr": [
                f"pennate: error: a request may have at most {MAX_REQUEST} bytes"]}
            request = {}
        else:
            try:
                request = json.loads(line)
            except ValueError:
                return
            if not isinstance(request, dict):
                return
            with self.server.lock:  # one query at a time (each in its working folder)
                answer = self.server.answer(request)
        try:
            self.wfile.write(json.dumps(answer).encode() + b"\n")
        except OSError:
            return
        self.server.last = time.monotonic()
        if "query" in request:
            q = request["query"]
            log.info(f"query {q.get('csv') or q.get('profile')}: exit status "
                     f"{answer['status']}, {time.perf_counter() - t0:.2f} s")


class Server(socketserver.ThreadingMixIn, socketserver.UnixStreamServer):
    """The socket server: each connection read in its own thread, one answer at a time,
    until :meth:`stop` or ``idle`` seconds without a request. A lock file beside the socket
    (``<socket>.lock``) is held from before the socket is bound until it is removed: a second
    server for the same model gives up cleanly instead of taking the socket."""

    daemon_threads = True

    def __init__(self, path: Path, answer):
        self.lock_fd = _lock(path)
        try:
            try:
                alive = ask(path, {}, timeout=10) is not None
            except (TimeoutError, Unusable):  # busy answering, or another version's
                alive = True
            if alive:
                raise ValueError(f"a resident process already listens at '{path}' for this "
                                 f"model: stop it first")
            path.unlink(missing_ok=True)  # left behind by one that has gone
            super().__init__(str(path), _Handler)
        except BaseException:
            os.close(self.lock_fd)
            raise
        os.chmod(path, 0o600)
        self.path, self.answer, self.last = path, answer, time.monotonic()
        self.timeout, self._stop, self.lock = TICK, threading.Event(), threading.Lock()

    def run(self, idle: float = 0.0) -> None:
        try:
            while not self._stop.is_set():
                self.handle_request()  # returns after self.timeout without a request
                if idle and time.monotonic() - self.last > idle:
                    log.info(f"no query for {idle:g} s: stopping")
                    break
        finally:
            self.close()

    def close(self) -> None:
        """Stop listening, remove the socket (ours: we hold the lock), release the lock."""
        self.server_close()
        self.path.unlink(missing_ok=True)
        if self.lock_fd is not None:
            os.close(self.lock_fd)
            self.lock_fd = None

    def stop(self, *_) -> None:
        self._stop.set()


def _lock(path: Path) -> int:
    """The exclusive lock of the socket ``path`` (an open descriptor), or a ValueError when
    another server holds it."""
    lock = path.with_name(path.name + ".lock")
    fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise ValueError(f"another `pennate serve` is starting or serving this model (it holds "
                         f"'{lock}'): stop it first") from None
    return fd


def serve(rom_file: Path, config: Path | None, idle: float = 0.0) -> int:
    """``pennate serve``: load the model, then answer queries until stopped."""
    rom_file = Path(rom_file)
    if not rom_file.is_file():
        raise ValueError(f"no reduced model at '{rom_file}': run `pennate rom train` or "
                         f"`pennate reproduce` first, or pass --rom FILE")
    if idle < 0:
        raise ValueError(f"--idle must be >= 0 seconds (0: never stop), got {idle}")
    path = socket_path(rom_file, config)
    t0 = time.perf_counter()
    server = Server(path, None)  # refuses a second server before the model is loaded
    try:
        server.answer = Answerer(rom_file, config)
    except BaseException:
        server.close()
        raise
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, server.stop)
    log.info(f"serving {rom_file} (loaded in {time.perf_counter() - t0:.1f} s) at {path}: "
             f"`pennate query` with the same --rom/--out and --config is answered here; "
             f"Ctrl-C stops it")
    try:
        server.run(idle)
    except KeyboardInterrupt:
        log.info("stopped")
    return 0
