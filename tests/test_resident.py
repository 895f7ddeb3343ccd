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

import pytest

from analysis.cli import main
from analysis.resident import Answerer, Server, ask, rom_file_of, runtime_dir, socket_path
from rom.train import rom_path

from .helpers import COARSE_MESH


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
        with pytest.raises(ValueError, match="already listens"):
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
heavy = sorted(m for m in sys.modules if m.split(".")[0] in ("jax", "numpy", "fullfe", "rom"))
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


def test_a_changed_model_file_is_loaded_again(tmp_path, monkeypatch):
    """The server compares the file's signature at each query (loading itself is the tests
    above; here it is counted, not done)."""
    rom_file = tmp_path / "rom.npz"
    rom_file.write_bytes(b"one")
    loads = []
    answerer = Answerer.__new__(Answerer)
    answerer.rom_file = rom_file
    monkeypatch.setattr(Answerer, "_load", lambda self: (
        loads.append(1), setattr(self, "signature", self._signature())))
    monkeypatch.setattr(Answerer, "_query", lambda self, q: (0, ["answered"]))
    answerer._load()
    request = {"protocol": 1, "query": {}, "cwd": str(tmp_path)}
    assert answerer(request)["stdout"] == ["answered"] and len(loads) == 1
    rom_file.write_bytes(b"retrained")  # another size: changed
    answer = answerer(request)
    assert len(loads) == 2 and any("loading it again" in m for m in answer["stderr"])
    assert answerer({"protocol": 0})["status"] == 2  # another request format: a clear error
