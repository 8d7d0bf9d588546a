"""`python -m flightstack.cli …` as a test subprocess: its own session, output collected line by line."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

START_S = 60.0  # a subprocess importing numpy and pymavlink on a shared machine that stalls now and then


def pid_gone(pid: int) -> bool:
    """No such process, or only its zombie (nobody may reap an orphan here; it runs no more)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return True
    return stat.rpartition(")")[2].split()[0] in ("Z", "X")


def is_flightstack(pid: int) -> bool:
    try:
        return b"flightstack" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


class Proc:
    """`python -m flightstack.cli ARGS` in its own session; stdout and stderr collected line by line."""

    def __init__(self, args: list[str], cwd: Path):
        self.argv = [sys.executable, "-m", "flightstack.cli", *args]
        self.popen = subprocess.Popen(self.argv, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      text=True, start_new_session=True)
        self.pid = self.popen.pid
        self.children: list[int] = []  # pids it reported (the launcher's), killed too at cleanup
        self.lines: dict[str, list[str]] = {"out": [], "err": []}
        self._cond = threading.Condition()
        self._readers = [threading.Thread(target=self._read, args=(stream, self.lines[name]), daemon=True)
                         for name, stream in (("out", self.popen.stdout), ("err", self.popen.stderr))]
        for t in self._readers:
            t.start()

    def _read(self, stream, lines: list[str]) -> None:
        try:
            for line in stream:
                with self._cond:
                    lines.append(line.rstrip("\n"))
                    self._cond.notify_all()
        except ValueError:  # kill() closed the pipe under us: the process is gone, nothing more to read
            pass

    def text(self) -> str:
        with self._cond:
            return "\n".join(["$ " + " ".join(self.argv[2:]), "--- stdout", *self.lines["out"],
                              "--- stderr", *self.lines["err"]])

    def _found(self, pattern: str, stream: str) -> list[str]:
        """Each match of the pattern in the stream, to the end of its line (two children share a pipe:
        look for messages, not for whole lines)."""
        text = "\n".join(self.lines[stream])
        return [text[m.start():].partition("\n")[0] for m in re.finditer(pattern, text, re.M)]

    def matching(self, pattern: str, stream: str = "err") -> list[str]:
        with self._cond:
            return self._found(pattern, stream)

    def wait_line(self, pattern: str, count: int = 1, stream: str = "err", timeout: float = START_S) -> str:
        """The count-th line matching the pattern, waiting for it."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                found = self._found(pattern, stream)
                if len(found) >= count:
                    return found[count - 1]
                left = deadline - time.monotonic()
                code = self.popen.poll()
                if left <= 0 or code is not None:
                    if code is not None:  # give the readers a moment for its last words
                        self._cond.wait(0.2)
                        found = self._found(pattern, stream)
                        if len(found) >= count:
                            return found[count - 1]
                    state = f"it exited with code {code}" if code is not None else f"{timeout:g} s passed"
                    raise AssertionError(f"no {count}× line matching {pattern!r} on std{stream} ({state}):\n"
                                         f"{self.text()}")
                self._cond.wait(min(left, 0.1))

    def running(self) -> bool:
        return self.popen.poll() is None

    def signal(self, sig: int) -> None:
        self.popen.send_signal(sig)

    def wait(self, timeout: float, then=None) -> int:
        """Its exit code; `then()` runs the moment it has exited, before its output is read to the end
        (which waits for whatever else holds the pipes: a launcher's children)."""
        try:
            code = self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"pid {self.pid} still runs after {timeout:g} s:\n{self.text()}") from None
        if then is not None:
            then()
        for t in self._readers:
            t.join(5.0)
        return code

    def kill(self) -> None:
        if self.popen.poll() is None:
            try:
                os.killpg(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for pid in self.children:
            if not pid_gone(pid) and is_flightstack(pid):
                try:
                    os.killpg(pid, signal.SIGKILL)  # a launcher's child leads a session of its own
                except ProcessLookupError:
                    pass
        try:
            self.popen.wait(10.0)
        except subprocess.TimeoutExpired:
            pass
        for stream in (self.popen.stdout, self.popen.stderr):
            stream.close()
