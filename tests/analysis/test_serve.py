"""`pennate serve`: a resident process answers `pennate query` as the query's own process
would, from a client that imports no JAX; bad input is a clear error; one server per model."""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from analysis.cli import main
from analysis.serve import (
    PROTOCOL,
    Answerer,
    Server,
    ask,
    rom_file_of,
    runtime_dir,
    socket_path,
)
from fullfe.base.layout import rom_file as rom_path
from tests.helpers import COARSE_MESH


def _config_file(tmp_path):
    """The ``trained`` fixture's configuration as a TOML file (its [rom] table is not part of
    the model's hash, so it is left out)."""
    path = tmp_path / "coarse.toml"
    path.write_text("[mesh]\n" + "".join(f"{k} = {v}\n" for k, v in COARSE_MESH.items())
                    + "[time]\nsteps = 10\n")
    return path


def test_the_rom_file_is_the_trainers():
    class Args:
        rom, out = None, "some/out"

    assert rom_file_of(Args) == rom_path("some/out")


def test_a_socket_left_behind_is_no_server(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    path = socket_path(tmp_path / "rom.npz", None)
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(str(path))
    s.close()  # the file stays, nobody listens
    assert path.exists() and ask(path, {}) is None


def test_a_shared_runtime_folder_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    (tmp_path / "pennate").mkdir(mode=0o755)
    os.chmod(tmp_path / "pennate", 0o755)
    with pytest.raises(ValueError, match="private"):
        runtime_dir()


def test_a_resident_process_answers_as_the_query_itself(trained, tmp_path, monkeypatch, capsys):
    fom, out = trained
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    monkeypatch.chdir(tmp_path)
    cfg, rom_file = _config_file(tmp_path), rom_path(out)
    server = Server(socket_path(rom_file, cfg), Answerer(rom_file, cfg))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        assert ask(server.path, {})["pid"] == os.getpid()
        with pytest.raises(ValueError, match="another `pennate serve` is starting or serving"):
            Server(server.path, None)
        args = ["query", "--profile", "NL10_A0.3", "--rom", str(rom_file), "--config",
                "coarse.toml"]  # relative: the server answers in the query's folder
        capsys.readouterr()
        served = main(args + ["--out", "served"])
        served_out = capsys.readouterr().out
        local = main(args + ["--out", "local", "--local"])
        local_out = capsys.readouterr().out
        assert served == local == 0 and served_out == local_out
        assert served_out.startswith("NL10_A0.3: peak force")
        folder = {k: tmp_path / k / "query" / "NL10_A0.3" for k in ("served", "local")}
        assert ((folder["served"] / "timeseries.csv").read_text()
                == (folder["local"] / "timeseries.csv").read_text())
        meta = {k: json.loads((f / "meta.json").read_text()) for k, f in folder.items()}
        for m in meta.values():  # the reduced solve's wall time differs, nothing else
            m.pop("rom_wall_s")
        assert meta["served"] == meta["local"] and meta["served"]["estimate"] is not None
        # bad input: the CLI's clear error and exit status, and the server goes on
        assert main(["query", "--profile", "nonlinear:k=-2,A0=0.5", "--rom", str(rom_file),
                     "--config", "coarse.toml", "--out", "bad"]) == 2
        assert "pennate: error:" in capsys.readouterr().err
    finally:
        server.stop()
        thread.join(timeout=30)
    assert not thread.is_alive() and not server.path.exists()


CLIENT = """import sys
from analysis.cli import main
status = main(sys.argv[1:])
light = {"fullfe", "fullfe.base", "fullfe.base.layout", "fullfe.base.lazy"}  # plain paths
heavy = sorted(m for m in sys.modules
               if m.split(".")[0] in ("jax", "numpy", "fullfe", "rom") and m not in light)
assert not heavy, heavy
sys.exit(status)
"""


def test_pennate_serve_answers_a_new_process_that_imports_no_jax(trained, tmp_path,
                                                                  monkeypatch):
    _, out = trained
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    cfg, rom_file, log = _config_file(tmp_path), rom_path(out), tmp_path / "serve.log"
    env = {**os.environ, "XDG_RUNTIME_DIR": str(tmp_path)}
    with open(log, "w") as err:
        server = subprocess.Popen([sys.executable, "-m", "analysis.cli", "serve", "--rom",
                                   str(rom_file), "--config", str(cfg), "--idle", "300"],
                                  env=env, stderr=err)
    try:
        path = socket_path(rom_file, cfg)
        deadline = time.monotonic() + 240
        while not (path.exists() and ask(path, {}, timeout=240) is not None):
            assert server.poll() is None, log.read_text()
            assert time.monotonic() < deadline, "the server did not start in 240 s"
            time.sleep(0.5)
        client = subprocess.run([sys.executable, "-c", CLIENT, "query", "--profile",
                                 "NL5_A0.5", "--rom", str(rom_file), "--config", str(cfg),
                                 "--out", str(tmp_path)], env=env, capture_output=True,
                                text=True, timeout=120)
        assert client.returncode == 0, client.stderr
        assert "answered by `pennate serve`" in client.stderr
        assert client.stdout.startswith("NL5_A0.5: peak force")
        assert (tmp_path / "query" / "NL5_A0.5" / "timeseries.csv").is_file()
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)
    assert server.returncode == 0 and not path.exists(), log.read_text()
    assert "serving" in log.read_text() and "query NL5_A0.5: exit status 0" in log.read_text()


def _answerer(tmp_path, monkeypatch, config=None, fail=lambda n: False):
    """An Answerer whose loading is counted (and fails when ``fail(n)`` for the n-th load),
    not done; its query answers 'answered'."""
    rom_file = tmp_path / "rom.npz"
    rom_file.write_bytes(b"one")
    loads = []

    def load(self):
        loads.append(1)
        self.signature = self._signature()
        if fail(len(loads)):
            raise ValueError("its content does not match its recorded hash")
        self.loaded = ("model", {})

    answerer = Answerer.__new__(Answerer)
    answerer.rom_file, answerer.config, answerer.broken = rom_file, config, None
    answerer.config_signature = answerer._config_signature()
    monkeypatch.setattr(Answerer, "_load", load)
    monkeypatch.setattr(Answerer, "_query", lambda self, q: (0, ["answered"]))
    answerer._load()
    return answerer, rom_file, loads


def test_a_changed_model_file_is_loaded_again(tmp_path, monkeypatch):
    """The server compares the file's signature at each query (loading itself is the tests
    above; here it is counted, not done)."""
    answerer, rom_file, loads = _answerer(tmp_path, monkeypatch)
    request = {"protocol": PROTOCOL, "query": {}, "cwd": str(tmp_path)}
    assert answerer(request)["stdout"] == ["answered"] and len(loads) == 1
    rom_file.write_bytes(b"retrained")  # another size: changed
    answer = answerer(request)
    assert len(loads) == 2 and any("loading it again" in m for m in answer["stderr"])
    assert answerer({"protocol": 0})["status"] == 2  # another request format: a clear error


def test_a_model_that_no_longer_loads_or_a_changed_config_is_refused(tmp_path, monkeypatch):
    """Never an answer from the model the server had: after a failed reload it refuses
    (status 2, a clear message) until the file loads again; after its configuration file
    changed it refuses until restarted."""
    answerer, rom_file, loads = _answerer(tmp_path, monkeypatch, fail=lambda n: n == 2)
    request = {"protocol": PROTOCOL, "query": {}, "cwd": str(tmp_path)}
    rom_file.write_bytes(b"damaged!")
    for _ in range(2):  # and it stays refused, though the file did not change again
        answer = answerer(request)
        assert answer["status"] == 2 and answer["stdout"] == []
        assert any("changed and does not load" in m and "does not match" in m
                   for m in answer["stderr"])
    rom_file.write_bytes(b"retrained again")
    assert answerer(request)["stdout"] == ["answered"] and len(loads) == 3
    config = tmp_path / "model.toml"
    config.write_text("[time]\nsteps = 10\n")
    answerer, _, _ = _answerer(tmp_path, monkeypatch, config=config)
    assert answerer(request)["status"] == 0
    config.write_text("[time]\nsteps = 20\n")
    answer = answerer(request)
    assert answer["status"] == 2 and any("configuration" in m and "changed" in m
                                         for m in answer["stderr"])


class _Args:
    """``pennate query``'s arguments, as the client sends them."""

    profile, csv, out, plot, verify, no_fallback, rom, config, local = (
        "L_A0.1", None, "out", False, False, False, None, None, False)


@pytest.fixture
def fake_server(tmp_path, monkeypatch):
    """A resident process (its real socket server) whose answers are canned: ``(server,
    requests)``; stopped after the test."""
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    requests = []

    def answer(request):
        requests.append(request)
        return {"protocol": PROTOCOL, "status": 0, "stdout": ["ok"], "stderr": [],
                "pid": os.getpid()}

    server = Server(socket_path(rom_file_of(_Args), None), answer)
    server.thread = threading.Thread(target=server.run, daemon=True)
    server.thread.start()
    yield server, requests
    server.stop()
    server.thread.join(timeout=5)


def test_a_silent_client_blocks_no_one_and_sigterm_stops_the_server_at_once(fake_server):
    server, _ = fake_server
    silent = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    silent.connect(str(server.path))  # connects, sends nothing
    try:
        t0 = time.monotonic()
        assert ask(server.path, {"query": {}}, timeout=10)["stdout"] == ["ok"]
        assert time.monotonic() - t0 < 2.0  # not after the silent one's READ_TIMEOUT
        t0 = time.monotonic()
        server.stop()  # what SIGTERM does
        server.thread.join(timeout=5)
        assert not server.thread.is_alive() and time.monotonic() - t0 < 1.0
        assert not server.path.exists()
    finally:
        silent.close()


def test_a_request_over_the_size_limit_gets_a_clear_error(fake_server):
    from analysis.serve import MAX_REQUEST

    server, requests = fake_server
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(10)
        s.connect(str(server.path))
        s.sendall(b'{"protocol": 2, "pad": "' + b"x" * (MAX_REQUEST + 10) + b'"}\n')
        answer = json.loads(b"".join(iter(lambda: s.recv(1 << 16), b"")))
    assert answer["status"] == 2 and f"at most {MAX_REQUEST} bytes" in answer["stderr"][0]
    assert requests == []  # never reached the model


def test_racing_servers_the_second_gives_up_and_the_first_keeps_its_socket(fake_server,
                                                                           monkeypatch):
    import analysis.serve as resident

    server, _ = fake_server
    inode = os.lstat(server.path).st_ino
    monkeypatch.setattr(resident, "ask", lambda *a, **k: None)  # both checked at once
    with pytest.raises(ValueError, match="another `pennate serve` is starting or serving"):
        Server(server.path, None)
    assert os.lstat(server.path).st_ino == inode


def test_an_unusable_server_or_runtime_folder_falls_back_with_one_warning(tmp_path,
                                                                           monkeypatch, capsys):
    """Another protocol (an older server answers without naming one), a runtime folder that
    is a symlink or not a folder at all: the query answers itself after one warning line."""
    from analysis.serve import query_via_resident

    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    old = Server(socket_path(rom_file_of(_Args), None), lambda request: {
        "status": 2, "stdout": [], "stderr": ["request format 2, this server speaks 1"]})
    thread = threading.Thread(target=old.run, daemon=True)
    thread.start()
    try:
        assert query_via_resident(_Args) is None
    finally:
        old.stop()
        thread.join(timeout=5)
    err = [e for e in capsys.readouterr().err.splitlines() if e.startswith("pennate:")]
    assert len(err) == 1 and "speaks protocol None, not 2" in err[0], err  # (the server's
    # own log, in this process, is not the client's)
    private = tmp_path / "mine"
    private.mkdir(mode=0o700)
    (tmp_path / "link").mkdir()
    (tmp_path / "link" / "pennate").symlink_to(private)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path / "link"))
    with pytest.raises(ValueError, match="symbolic link"):
        runtime_dir()
    assert query_via_resident(_Args) is None
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path / "file"))
    assert query_via_resident(_Args) is None
    err = [e for e in capsys.readouterr().err.splitlines() if e.startswith("pennate:")]
    assert len(err) == 2 and all(e.startswith("pennate: warning: not using `pennate serve`")
                                 for e in err), err


OTHER_CLIENT = """import socket, sys
s = socket.socket(socket.AF_UNIX)
s.settimeout(10)
s.connect({path!r})
try:
    s.sendall(b'{{"protocol": 2, "query": {{}}, "cwd": "/"}}\\n')
    s.shutdown(socket.SHUT_WR)
    got = s.recv(100)
except (ConnectionResetError, BrokenPipeError):
    got = b""
sys.stdout.write(repr(got))
"""


@pytest.mark.skipif(os.getuid() != 0, reason="another user's socket and client need root")
def test_another_users_socket_or_client_is_refused(monkeypatch, capsys):
    """The server answers no client of another user (SO_PEERCRED), even where the folder and
    socket let it connect; the client does not use a socket of another user."""
    import shutil
    import tempfile

    from analysis.serve import query_via_resident

    base = Path(tempfile.mkdtemp(dir="/tmp"))  # a folder the other user can reach
    try:
        os.chmod(base, 0o711)
        monkeypatch.setenv("XDG_RUNTIME_DIR", str(base))
        requests = []
        server = Server(socket_path(rom_file_of(_Args), None), lambda r: requests.append(r))
        thread = threading.Thread(target=server.run, daemon=True)
        thread.start()
        os.chmod(server.path.parent, 0o711)
        os.chmod(server.path, 0o666)
        code = OTHER_CLIENT.format(path=str(server.path))
        other = subprocess.run(["/usr/bin/python3", "-c", code], capture_output=True,
                               text=True, timeout=30, user=65534, group=65534, cwd="/")
        assert other.returncode == 0, other.stderr
        assert other.stdout == "b''" and requests == []  # dropped, nothing answered
        os.chmod(server.path.parent, 0o700)
        os.chown(server.path, 65534, 65534)
        assert query_via_resident(_Args) is None
        assert "is not a socket of this user" in capsys.readouterr().err
        server.stop()
        thread.join(timeout=5)
    finally:
        shutil.rmtree(base, ignore_errors=True)
