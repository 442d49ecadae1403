"""Atomic output files (bclss_runtime.atomic_write) and interrupted mesh writes."""

import os
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from bclss_runtime.atomic_write import atomic_output, check_output_path, new_file_mode
from bclss_runtime.errors import MeshError, TableError
from tests.fuzz.isolation import default_signals

ROOT = Path(__file__).resolve().parents[2]


def leftovers(directory, name):
    return sorted(p.name for p in Path(directory).iterdir() if p.name.startswith(f".{name}."))


@pytest.fixture
def default_handlers():
    """SIGINT and SIGTERM with Python's default handlers for the test. A suite started in the
    background by a non-interactive shell inherits SIGINT ignored, and atomic_output rightly
    leaves an ignored signal alone: these tests are about the default case."""
    olds = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    yield
    for sig, old in olds.items():
        signal.signal(sig, old)


@pytest.fixture
def umask():
    old = os.umask(0o022)
    os.umask(old)

    def set_(mask):
        os.umask(mask)

    yield set_
    os.umask(old)


def test_writes_and_replaces(tmp_path):
    target = tmp_path / "out.txt"
    with atomic_output(target) as tmp:
        assert Path(tmp).parent == tmp_path and Path(tmp).exists()
        assert not target.exists()  # nothing visible before the end
        Path(tmp).write_text("one")
    assert target.read_text() == "one"
    with atomic_output(str(target)) as tmp:
        Path(tmp).write_text("two")
    assert target.read_text() == "two"
    assert leftovers(tmp_path, "out.txt") == []


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_file_mode_honours_umask(tmp_path, umask, mask, mode):
    umask(mask)
    assert new_file_mode() == mode
    with atomic_output(tmp_path / "f.txt") as tmp:
        Path(tmp).write_text("x")
    assert stat.S_IMODE(os.stat(tmp_path / "f.txt").st_mode) == mode


def test_replaced_file_keeps_its_mode(tmp_path, umask):
    umask(0o022)
    target = tmp_path / "f.txt"
    target.write_text("old")
    os.chmod(target, 0o640)
    with atomic_output(target) as tmp:
        Path(tmp).write_text("new")
    assert target.read_text() == "new"
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o640


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt()])
def test_exception_removes_temporary_and_keeps_target(tmp_path, exc):
    target = tmp_path / "f.txt"
    target.write_text("old")
    with pytest.raises(type(exc)):
        with atomic_output(target) as tmp:
            Path(tmp).write_text("half")
            raise exc
    assert target.read_text() == "old"
    assert leftovers(tmp_path, "f.txt") == []


def test_symlink_target_is_followed(tmp_path):
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    with atomic_output(link) as tmp:
        Path(tmp).write_text("new")
    assert link.is_symlink() and real.read_text() == "new"


def test_errors_name_the_target_not_the_temporary(tmp_path, monkeypatch):
    import bclss_runtime.atomic_write as aw

    def refuse(*a, **k):
        raise PermissionError(13, "Permission denied", str(tmp_path / ".x.obj.abc123.tmp"))

    monkeypatch.setattr(aw, "_create_temporary", refuse)
    with pytest.raises(MeshError) as info:
        with atomic_output(tmp_path / "x.obj"):
            pass
    msg = str(info.value)
    assert msg.startswith(f"{tmp_path / 'x.obj'}: cannot write: Permission denied") and ".tmp" not in msg


def test_write_error_inside_block_names_target(tmp_path):
    with pytest.raises(TableError, match=r"t\.h5: cannot write: No such file or directory"):
        with atomic_output(tmp_path / "t.h5", error=TableError) as tmp:
            os.unlink(tmp)
            os.rmdir(tmp_path)  # the rename can no longer succeed
    assert not tmp_path.exists()


def test_target_is_a_directory(tmp_path):
    (tmp_path / "d.obj").mkdir()
    with pytest.raises(MeshError, match=r"d\.obj: cannot write: it is a directory"):
        with atomic_output(tmp_path / "d.obj"):
            pass


def test_missing_directory(tmp_path):
    with pytest.raises(MeshError, match=r"x\.obj: cannot write: directory .*nope does not exist"):
        with atomic_output(tmp_path / "nope" / "x.obj"):
            pass


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_directory(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    try:
        with pytest.raises(MeshError, match=r"x\.obj: cannot write"):
            check_output_path(ro / "x.obj", {".obj"})
        with pytest.raises(MeshError, match=r"x\.obj: cannot write: Permission denied"):
            with atomic_output(ro / "x.obj"):
                pass
    finally:
        os.chmod(ro, 0o755)


def test_check_output_path(tmp_path, monkeypatch):
    kinds = {".obj", ".ply"}
    assert check_output_path(tmp_path / "a.OBJ", kinds) == str(tmp_path / "a.OBJ")
    with pytest.raises(MeshError, match=r"a\.vtk: cannot write: unknown extension '\.vtk' \(supported: \.obj, \.ply\)"):
        check_output_path(tmp_path / "a.vtk", kinds)
    (tmp_path / "d.obj").mkdir()
    with pytest.raises(MeshError, match=r"d\.obj: cannot write: it is a directory"):
        check_output_path(tmp_path / "d.obj", kinds)
    with pytest.raises(MeshError, match=r"does not exist"):
        check_output_path(tmp_path / "missing" / "a.obj", kinds)
    (tmp_path / "file").write_text("")
    with pytest.raises(MeshError, match=r"is not a directory"):
        check_output_path(tmp_path / "file" / "a.obj", kinds)
    os.mkfifo(tmp_path / "p.obj")
    with pytest.raises(MeshError, match=r"p\.obj: cannot write: it is a FIFO"):
        check_output_path(tmp_path / "p.obj", kinds)
    # what a read-only directory gives, without needing a non-root user
    monkeypatch.setattr(os, "access", lambda p, m: False)
    with pytest.raises(MeshError, match=r"a\.obj: cannot write: directory .* is not writable"):
        check_output_path(tmp_path / "a.obj", kinds)


def test_sigterm_handler_is_restored_and_signal_redelivered(tmp_path):
    calls = []

    def handler(signum, frame):  # a Python handler that does not end the process
        calls.append(signum)

    old = signal.signal(signal.SIGTERM, handler)
    try:
        target = tmp_path / "f.txt"
        target.write_text("old")
        with pytest.raises(MeshError, match=r"f\.txt: not written: interrupted by SIGTERM"):
            with atomic_output(target) as tmp:
                Path(tmp).write_text("half")
                assert signal.getsignal(signal.SIGTERM) is not handler
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(1)  # the handler raises before this ends
                raise AssertionError("SIGTERM did not interrupt the block")
        assert calls == [signal.SIGTERM]  # delivered once, to the handler in place before
        assert signal.getsignal(signal.SIGTERM) is handler
        assert target.read_text() == "old" and leftovers(tmp_path, "f.txt") == []
        with atomic_output(target) as tmp:  # a normal write restores it too
            Path(tmp).write_text("new")
        assert signal.getsignal(signal.SIGTERM) is handler
    finally:
        signal.signal(signal.SIGTERM, old)


_WRITER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from bclss_runtime import mesh_io
    from bclss_runtime.mesh_io import write_mesh

    real_writer = mesh_io._writer

    def slow_writer(fmt):  # the real writer, then a pause inside the write: the signal
        write = real_writer(fmt)  # always lands while the temporary file exists

        def slow(fh, V, F):
            write(fh, V, F)
            fh.flush()
            time.sleep(30)
        return slow

    mesh_io._writer = slow_writer
    n = 100_000
    rng = np.random.default_rng(0)
    V = rng.random((n, 3))
    F = rng.integers(0, n, (2 * n, 3))
    print("ready", flush=True)
    write_mesh(sys.argv[1], V, F, validate=False)
    print("done", flush=True)
    """
)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_interrupted_mesh_write_leaves_old_target(tmp_path, sig):
    target = tmp_path / "big.obj"
    target.write_text("old contents\n")
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(target)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=default_signals)
    try:
        assert proc.stdout.readline().strip() == "ready"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # wait until the temporary file has data
            tmps = leftovers(tmp_path, "big.obj")
            if tmps and os.path.getsize(tmp_path / tmps[0]) > 0:
                break
            time.sleep(0.005)
        else:
            pytest.fail("the writer never started writing")
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "done" not in out, "the write finished before the signal: make the mesh larger"
    assert proc.returncode == -sig, (proc.returncode, err[-2000:])  # ended by the signal itself
    assert target.read_text() == "old contents\n"
    assert leftovers(tmp_path, "big.obj") == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_outside_the_generator_still_removes_the_temporary(tmp_path, sig, default_handlers):
    """The race a fuzz run found: the signal lands after the block, in contextlib's __exit__,
    before the generator resumes (so no except clause of atomic_output runs). The handler
    itself removes the temporary file. Simulated by calling the installed handler while the
    generator is suspended at its yield."""
    target = tmp_path / "f.txt"
    target.write_text("old")
    calls = []
    previous = signal.signal(signal.SIGTERM, lambda s, f: calls.append(s))  # a Python handler
    try:
        cm = atomic_output(target)
        tmp = cm.__enter__()
        Path(tmp).write_text("new")
        handler = signal.getsignal(sig)
        with pytest.raises(KeyboardInterrupt if sig == signal.SIGINT else BaseException):
            handler(sig, None)
        assert not os.path.exists(tmp) and leftovers(tmp_path, "f.txt") == []
        assert target.read_text() == "old"
        # let the generator finish: it restores the handlers and does not swallow the interrupt
        assert cm.__exit__(KeyboardInterrupt, KeyboardInterrupt(), None) is False
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        assert target.read_text() == "old" and leftovers(tmp_path, "f.txt") == []
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_the_temporary_is_live_before_it_exists(tmp_path, monkeypatch, default_handlers):
    """A signal may land between the creation of the temporary file and the moment its name is
    returned (a process-directed signal goes to any thread; the main thread then runs the
    handler at its next instruction). The name is in the live set before the file exists, so
    the handler finds and removes it: simulated by a handler call right after the creation."""
    import bclss_runtime.atomic_write as aw

    real_open = os.open
    seen = []

    def open_then_interrupt(path, flags, mode=0o777):
        fd = real_open(path, flags, mode)
        seen.append((path, path in aw._LIVE))
        os.close(fd)
        signal.getsignal(signal.SIGINT)(signal.SIGINT, None)  # the interrupt lands here

    monkeypatch.setattr(aw.os, "open", open_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        with atomic_output(tmp_path / "x.obj"):
            pass
    monkeypatch.undo()
    assert seen and seen[0][1]  # live before the call returned
    assert leftovers(tmp_path, "x.obj") == [] and not aw._LIVE


def test_an_ignored_signal_stays_ignored(tmp_path):
    """A process that runs with SIGINT ignored (started by nohup, or in the background by a
    script) keeps it ignored while a file is written: atomic_output installs no handler of its
    own for it, and the file is still written completely."""
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with atomic_output(tmp_path / "f.txt") as tmp:
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            Path(tmp).write_text("new")
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old)
    assert (tmp_path / "f.txt").read_text() == "new" and leftovers(tmp_path, "f.txt") == []
