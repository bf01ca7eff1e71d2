"""One process records a subject at a time: the session folder's lock."""

import os
import subprocess
import sys
import textwrap

import pytest

from hoexp.recording.lock import ENV_FD, SessionBusy, SessionLock, holder_of

HOLD = textwrap.dedent(
    """
    import sys, time
    from hoexp.recording.lock import SessionLock
    lock = SessionLock(sys.argv[1], "test holder").acquire()
    print("held", flush=True)
    time.sleep(60)
    """
)


def _holder(folder):
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_second_holder_is_refused_with_the_first_named_and_the_lock_dies_with_its_process(tmp_path):
    proc = _holder(tmp_path)
    try:
        with pytest.raises(SessionBusy, match=rf"process {proc.pid} on .*test holder"):
            SessionLock(tmp_path, "second").acquire()
        assert f"process {proc.pid}" in holder_of(tmp_path)
    finally:
        proc.kill()
        proc.wait()
    assert holder_of(tmp_path) is None  # the kernel dropped it: nothing to clean up after a crash
    with SessionLock(tmp_path, "after") as lock:
        assert lock.held
    assert not lock.held and holder_of(tmp_path) is None


def test_lock_handed_to_a_child_is_used_by_it_and_not_by_strangers(tmp_path):
    child = (
        "import sys\nfrom hoexp.recording.lock import SessionLock, SessionBusy\n"
        "try:\n    SessionLock(sys.argv[1], 'child').acquire(); print('ok')\n"
        "except SessionBusy as e:\n    print('busy')\n"
    )
    with SessionLock(tmp_path, "parent") as lock:
        pass_fds, env = lock.pass_to_child()
        handed = subprocess.run(
            [sys.executable, "-c", child, str(tmp_path)], pass_fds=pass_fds, env=env, capture_output=True, text=True
        )
        assert handed.stdout.strip() == "ok", handed.stderr
        stranger_env = {k: v for k, v in os.environ.items() if k != ENV_FD}
        stranger = subprocess.run(
            [sys.executable, "-c", child, str(tmp_path)], env=stranger_env, capture_output=True, text=True
        )
        assert stranger.stdout.strip() == "busy", stranger.stderr
        # A child's exit does not release the parent's lock.
        assert "parent" in holder_of(tmp_path)


def test_a_forged_fd_number_is_not_taken_as_the_lock(tmp_path, monkeypatch):
    other = tmp_path / "other.txt"
    other.write_text("x")
    fd = os.open(other, os.O_RDONLY)
    try:
        monkeypatch.setenv(ENV_FD, str(fd))
        proc = _holder(tmp_path)
        try:
            with pytest.raises(SessionBusy):
                SessionLock(tmp_path).acquire()
        finally:
            proc.kill()
            proc.wait()
    finally:
        os.close(fd)


def test_reserve_files_of_killed_runs_are_removed_only_under_the_lock(tmp_path):
    """A run killed with SIGKILL leaves its 256 KiB disk-full reserve; the session scan that may
    recover (only under the subject's lock, when no run of the subject is open) removes it."""
    from hoexp.experiment.session import scan_condition

    folder = tmp_path / "C1"
    folder.mkdir()
    stale = folder / ".measurement-01.mcap.reserve"
    stale.write_bytes(bytes(1024))
    scan_condition(folder)
    assert stale.exists()  # a reader without the lock leaves it: the run may still be recording
    scan_condition(folder, recover_killed=True)
    assert not stale.exists()
