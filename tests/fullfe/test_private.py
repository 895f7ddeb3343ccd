"""Compiled code is kept and read back only from folders private to the user
(fullfe/base/private.py): made 0700 whatever the umask; a symlink, a folder open to others or owned
by another user is refused with a clear reason, and then nothing is cached; the exported
solve's key names the backend, and a cache that cannot be written never fails a solve."""

import os
import stat
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fullfe import enable_compilation_cache
from fullfe.base.private import UnsafeFolder, private_folder, user_tag
from fullfe.runs.cluster import worker_cache_dir


def _mode(path):
    return stat.S_IMODE(os.lstat(path).st_mode)


def test_a_new_cache_folder_is_private_whatever_the_umask(tmp_path):
    old = os.umask(0)
    try:
        made = private_folder(tmp_path / "a" / "cache")
    finally:
        os.umask(old)
    assert made.is_dir() and _mode(made) == 0o700
    assert private_folder(made) == made  # an existing private folder is used as it is


def test_folders_others_can_reach_are_refused(tmp_path):
    open_ = tmp_path / "open"
    open_.mkdir()
    os.chmod(open_, 0o777)
    with pytest.raises(UnsafeFolder, match="mode 0777 lets other users write in it"):
        private_folder(open_)
    readable = tmp_path / "readable"
    readable.mkdir()
    os.chmod(readable, 0o755)  # ours, others may only read: closed, then used
    assert private_folder(readable) == readable and _mode(readable) == 0o700
    real = private_folder(tmp_path / "real")
    link = tmp_path / "link"
    link.symlink_to(real)
    with pytest.raises(UnsafeFolder, match="symbolic link"):
        private_folder(link)
    assert enable_compilation_cache(str(open_)) is None  # nothing cached, a warning
    assert enable_compilation_cache(str(link)) is None


@pytest.mark.skipif(os.getuid() != 0, reason="making a folder of another user needs root")
def test_a_folder_of_another_user_is_refused(tmp_path):
    theirs = tmp_path / "theirs"
    theirs.mkdir(mode=0o700)
    os.chown(theirs, 65534, 65534)
    with pytest.raises(UnsafeFolder, match="owned by uid 65534"):
        private_folder(theirs)


def test_a_workers_cache_in_the_temporary_folder_names_the_user(monkeypatch):
    monkeypatch.delenv("PENNATE_JAX_CACHE", raising=False)
    assert f"pennate-jax-{user_tag()}-" in worker_cache_dir()


def test_the_exported_solves_key_names_the_backend(monkeypatch):
    from rom.reduced.export import export_key
    from rom.reduced.newton import NewtonControl

    model = SimpleNamespace(op=(jnp.ones(3),), times=np.linspace(0, 1, 3),
                            control=NewtonControl(xtol=1e-8))
    here = export_key(model)
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    assert export_key(model) != here


@pytest.fixture
def cache_at(tmp_path):
    """JAX's compilation cache folder set to a private folder under tmp_path (restored
    after), and that folder."""
    before = jax.config.jax_compilation_cache_dir
    folder = private_folder(tmp_path / "jax")
    jax.config.update("jax_compilation_cache_dir", str(folder))
    yield folder
    jax.config.update("jax_compilation_cache_dir", before)


def test_a_cache_that_cannot_be_written_never_fails_the_call(cache_at, monkeypatch):
    """The exported-program cache (rom/reduced/export.py, whose solve and inference Jacobian
    go through ``_exported``), on a small program of its own: a folder open to others is not
    used; a full disk leaves no file and the exported call still gives the jitted answer.
    (That the exported solve gives the reduced model's answer: tests/rom/test_cli.py's query
    against the FE, and tests/rom/test_infer.py.)"""
    from contextlib import contextmanager

    import rom.reduced.export
    from rom.reduced.newton import NewtonControl

    model = SimpleNamespace(op=(jnp.ones(3),), times=np.linspace(0, 1, 5),
                            control=NewtonControl(xtol=1e-8))

    def make():
        return jax.jit(lambda a: {"force": jnp.cumsum(jnp.tanh(a)) * 2.0})

    shapes = (jax.ShapeDtypeStruct((5,), jnp.float64),)
    (cache_at / "exports").mkdir(mode=0o777)
    os.chmod(cache_at / "exports", 0o777)
    assert rom.reduced.export._exported(model, "solve", make, shapes) is None  # open to others

    os.chmod(cache_at / "exports", 0o700)

    @contextmanager
    def full_disk(path):
        raise OSError(28, "No space left on device")
        yield

    monkeypatch.setattr(rom.reduced.export, "atomic_path", full_disk)
    fn = rom.reduced.export._exported(model, "solve", make, shapes)
    assert fn is not None and not list((cache_at / "exports").iterdir())
    a = jnp.linspace(0.0, 1.0, 5)
    np.testing.assert_array_equal(np.asarray(fn(a)["force"]), np.asarray(make()(a)["force"]))
    monkeypatch.undo()  # the disk has room again: the program is kept, and read back
    rom.reduced.export._exported(model, "solve", make, shapes)
    assert len(list((cache_at / "exports").iterdir())) == 1
