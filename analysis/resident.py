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

Only the standard library is imported at the top: the client side must stay light.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import signal
import socket
import socketserver
import tempfile
import threading
import time
import traceback
from contextlib import contextmanager
from pathlib import Path

PROTOCOL = 1
"""The version of the request and answer format, sent with every request."""

QUERY_ARGS = ("profile", "csv", "out", "plot", "verify", "no_fallback")
"""The arguments of ``pennate query`` that a request carries."""

log = logging.getLogger(__name__)


def runtime_dir() -> Path:
    """The folder of the sockets, private to this user (mode 0700)."""
    base = os.environ.get("XDG_RUNTIME_DIR")
    folder = (Path(base) / "pennate" if base else
              Path(tempfile.gettempdir()) / f"pennate-{os.getuid()}")
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    st = folder.stat()
    if st.st_uid != os.getuid() or st.st_mode & 0o077:
        raise ValueError(f"'{folder}' must belong to this user and be private to it (mode "
                         f"0700) to hold a resident process's socket")
    return folder


def rom_file_of(args) -> Path:
    """The reduced-model file ``pennate query``/``serve`` name: ``--rom``, else
    ``OUT/rom/rom.npz`` (``rom.train.rom_path``, which this module must not import)."""
    return Path(args.rom) if args.rom else Path(args.out) / "rom" / "rom.npz"


def socket_path(rom_file: str | Path, config: str | Path | None) -> Path:
    """Where the resident process of ``rom_file`` on ``config`` (None: the default) listens."""
    key = f"{Path(rom_file).resolve()}\0{'' if config is None else Path(config).resolve()}"
    return runtime_dir() / f"{hashlib.sha256(key.encode()).hexdigest()[:20]}.sock"


def ask(path: Path, request: dict, timeout: float | None = None) -> dict | None:
    """Send ``request`` to the process listening at ``path``; its answer, or ``None`` when
    none listens there (no socket, or one left behind by a process that has gone)."""
    if not path.exists():
        return None
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(timeout)
        try:
            s.connect(str(path))
        except (ConnectionRefusedError, FileNotFoundError):
            return None
        try:
            s.sendall(json.dumps({"protocol": PROTOCOL, **request}).encode() + b"\n")
            s.shutdown(socket.SHUT_WR)
            data = b"".join(iter(lambda: s.recv(1 << 16), b""))
        except (ConnectionResetError, BrokenPipeError):  # it stopped before answering
            return None
    return json.loads(data) if data else None  # empty: it stopped while answering


def query_via_resident(args) -> dict | None:
    """``pennate query``'s answer from the resident process serving its model and
    configuration, or ``None`` when there is none."""
    request = {"query": {k: getattr(args, k) for k in QUERY_ARGS}, "cwd": os.getcwd()}
    return ask(socket_path(rom_file_of(args), args.config), request)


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
    creation (and compiles the solve), again when the file changes."""

    def __init__(self, rom_file: Path, config: Path | None):
        from fullfe.config import load_config
        from fullfe.model import build_model

        self.rom_file = Path(rom_file).resolve()
        self.fom = build_model(load_config(config))
        self._load()

    def _signature(self) -> tuple:
        st = self.rom_file.stat()
        return st.st_mtime_ns, st.st_size

    def _load(self) -> None:
        from rom.query import load_query_model

        self.signature = self._signature()
        self.loaded = load_query_model(self.fom, self.rom_file)
        self.loaded[0].solve_exported("L_A0.1")  # compiled now, not at the first query

    def __call__(self, request: dict) -> dict:
        if request.get("protocol") != PROTOCOL:
            return {"status": 2, "stdout": [], "stderr": [
                f"pennate: error: request format {request.get('protocol')!r}, this server "
                f"speaks {PROTOCOL}: restart `pennate serve`"]}
        if "query" not in request:  # a ping
            return {"status": 0, "rom": str(self.rom_file), "pid": os.getpid()}
        here = os.getcwd()
        with _captured_log() as lines:
            try:
                os.chdir(request["cwd"])
                if self._signature() != self.signature:
                    log.info(f"{self.rom_file} changed: loading it again")
                    self._load()
                status, stdout = self._query(request["query"])
            except ValueError as err:  # bad input: as the CLI says it
                status, stdout = 2, []
                lines.append(f"pennate: error: {err}")
            except Exception:  # noqa: BLE001  (reported to the client; the server goes on)
                status, stdout = 1, []
                lines.append(traceback.format_exc())
            finally:
                os.chdir(here)
        return {"status": status, "stdout": stdout, "stderr": lines, "pid": os.getpid()}

    def _query(self, q: dict) -> tuple[int, list[str]]:
        from rom.query import query

        spec = q["csv"] or q["profile"]
        if not spec:
            raise ValueError("give --profile SPEC or --csv FILE")
        res = query(self.fom, spec, self.rom_file, Path(q["out"]), plot=q["plot"],
                    verify=q["verify"], fallback=not q["no_fallback"], loaded=self.loaded)
        return (0 if res.trusted else 1), res.lines()


class _Handler(socketserver.StreamRequestHandler):
    def handle(self):
        t0 = time.perf_counter()
        try:
            request = json.loads(self.rfile.readline())
        except ValueError:
            return
        answer = self.server.answer(request)
        self.wfile.write(json.dumps(answer).encode() + b"\n")
        self.server.last = time.monotonic()
        if "query" in request:
            q = request["query"]
            log.info(f"query {q['csv'] or q['profile']}: exit status {answer['status']}, "
                     f"{time.perf_counter() - t0:.2f} s")


class Server(socketserver.UnixStreamServer):
    """The socket server: one request at a time, until :meth:`stop` or ``idle`` seconds
    without a request."""

    def __init__(self, path: Path, answer):
        try:
            alive = ask(path, {}, timeout=10) is not None
        except TimeoutError:  # busy answering a query
            alive = True
        if alive:
            raise ValueError(f"a resident process already listens at '{path}' for this model: "
                             f"stop it first")
        path.unlink(missing_ok=True)  # left behind by one that has gone
        super().__init__(str(path), _Handler)
        os.chmod(path, 0o600)
        self.path, self.answer, self.last = path, answer, time.monotonic()
        self.timeout, self._stop = 0.5, threading.Event()

    def run(self, idle: float = 0.0) -> None:
        try:
            while not self._stop.is_set():
                self.handle_request()  # returns after self.timeout without a request
                if idle and time.monotonic() - self.last > idle:
                    log.info(f"no query for {idle:g} s: stopping")
                    break
        finally:
            self.server_close()
            self.path.unlink(missing_ok=True)

    def stop(self, *_) -> None:
        self._stop.set()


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
        server.server_close()
        path.unlink(missing_ok=True)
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
