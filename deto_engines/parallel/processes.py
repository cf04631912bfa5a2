"""Child processes of subprocess engines: one contract for one-shot runs and long-lived workers.

Children start in their own session (a Ctrl-C in the terminal reaches the adapter, which then
closes them), are killed with their whole process group on close, timeout or garbage collection,
and their output is kept in a file so that errors can quote it.
"""
import ctypes
import json
import os
import select
import signal
import subprocess
import time
import weakref
from pathlib import Path

from ..common.errors import EngineError, EngineUnavailable
from .mpi import child_environment


def _die_with_parent():
    """In the child before exec: a SIGKILL when the adapter's process dies, even by kill -9
    (Linux PR_SET_PDEATHSIG), so no engine outlives the run that started it."""
    try:
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)
    except (OSError, AttributeError):
        pass


def _kill_group(proc):
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()


def tail(path, lines=25):
    """The last lines of a log file, for error messages."""
    try:
        text = Path(path).read_bytes().decode("utf-8", errors="replace")
    except OSError:
        return "(no output)"
    return "\n".join(text.rstrip().splitlines()[-lines:]) or "(no output)"


def run_process(engine, argv, cwd, timeout, log, env=None, hint=None, program=None):
    """Run argv to completion with stdout and stderr in `log`; EngineError on timeout or a
    non-zero exit status, quoting the end of the output (`program` names it in messages)."""
    program = program or Path(argv[0]).name
    with open(log, "wb") as out:
        try:
            proc = subprocess.Popen(argv, cwd=cwd, stdout=out, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, env=child_environment(env),
                                    start_new_session=True, preexec_fn=_die_with_parent)
        except OSError as e:
            raise EngineUnavailable(f"engine '{engine}': cannot start {argv[0]}: {e}") from None
        guard = weakref.finalize(proc, _kill_group, proc)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise EngineError(engine, f"{program} ran past its {timeout:.0f} s "
                              f"limit and was killed; last output:\n{tail(log)}",
                              hint or "raise the engine's timeout option") from None
        finally:
            guard()
    if proc.returncode != 0:
        raise EngineError(engine, f"{program} exited with status {proc.returncode}; "
                          f"last output:\n{tail(log)}", hint)


class JsonLineWorker:
    """A long-lived child speaking one JSON object per line on stdin/stdout.

    The child first writes a greeting {"ok": true, ...}; then each request {"op", "args"}
    gets one reply {"ok": true, ...} or {"ok": false, "error", "traceback"}.
    """

    def __init__(self, engine, argv, log, env=None, start_timeout=60.0, hint=None):
        self.engine, self.log, self.hint = engine, Path(log), hint
        self._err = open(self.log, "wb")
        try:
            self.proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=self._err, env=child_environment(env),
                                         start_new_session=True, preexec_fn=_die_with_parent)
        except OSError as e:
            self._err.close()
            raise EngineUnavailable(f"engine '{engine}': cannot start {argv[0]}: {e}") from None
        self._guard = weakref.finalize(self, _kill_group, self.proc)
        self.greeting = self._reply(start_timeout, "start-up")

    def request(self, op, timeout, **args):
        if self.proc.poll() is not None:
            raise EngineError(self.engine, f"the worker has exited (status {self.proc.returncode})"
                              f"; last output:\n{tail(self.log)}", self.hint)
        self.proc.stdin.write((json.dumps({"op": op, "args": args}) + "\n").encode())
        self.proc.stdin.flush()
        return self._reply(timeout, f"request '{op}'")

    def _reply(self, timeout, what):
        t_end = time.monotonic() + timeout
        while True:
            ready, _, _ = select.select([self.proc.stdout], [], [], max(t_end - time.monotonic(), 0))
            if ready:
                line = self.proc.stdout.readline()
                break
            if time.monotonic() >= t_end:
                self.close()
                raise EngineError(self.engine, f"{what} got no answer within {timeout:.0f} s; "
                                  "the worker was killed", self.hint or "raise the timeout option")
        if not line:
            self.proc.wait()
            raise EngineError(self.engine, f"the worker died during {what} (status "
                              f"{self.proc.returncode}); last output:\n{tail(self.log)}", self.hint)
        reply = json.loads(line)
        if not reply.pop("ok"):
            raise EngineError(self.engine, f"{what} failed: {reply['error']}\n"
                              f"{reply.get('traceback', '')}".rstrip(), self.hint)
        return reply

    def close(self):
        """Ask the worker to quit, then make sure it and its group are gone."""
        if self.proc.poll() is None:
            try:
                self.proc.stdin.write(b'{"op": "quit"}\n')
                self.proc.stdin.flush()
                self.proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                pass
        self._guard()
        for stream in (self.proc.stdin, self.proc.stdout, self._err):
            stream.close()


class CommandWorker:
    """A long-lived LAMMPS-family interpreter fed input commands on stdin.

    Each `run(commands)` ends with `print <sentinel>`; the screen output up to that line is
    returned, and an ERROR line or the interpreter's exit becomes an EngineError quoting it.
    Saves a process start-up, a data file read and the set-up per force evaluation.
    """

    SENTINEL = "DETO-COMMANDS-DONE"

    def __init__(self, engine, argv, cwd, env=None, hint=None, program=None):
        self.engine, self.hint = engine, hint
        self.program = program or Path(argv[0]).name
        try:
            self.proc = subprocess.Popen(argv, cwd=cwd, stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                         env=child_environment(env), start_new_session=True, preexec_fn=_die_with_parent)
        except OSError as e:
            raise EngineUnavailable(f"engine '{engine}': cannot start {argv[0]}: {e}") from None
        self._guard = weakref.finalize(self, _kill_group, self.proc)
        self._buffer, self._count = b"", 0

    def run(self, commands, timeout, what=""):
        """Run commands; their screen output (lines). `what` names the work in errors."""
        what = f"{what}: " if what else ""
        if self.proc.poll() is not None:
            raise EngineError(self.engine, f"{what}{self.program} has exited (status "
                              f"{self.proc.returncode})", self.hint)
        self._count += 1
        mark = f"{self.SENTINEL}-{self._count}"
        text = "\n".join(list(commands) + [f"print {mark}"]) + "\n"
        try:
            self.proc.stdin.write(text.encode())
            self.proc.stdin.flush()
        except OSError:
            pass                       # it died: the read below reports what it said
        lines, t_end, fd = [], time.monotonic() + timeout, self.proc.stdout.fileno()
        while True:
            while b"\n" in self._buffer:
                line, self._buffer = self._buffer.split(b"\n", 1)
                line = line.decode("utf-8", errors="replace")
                if line.strip() == mark:
                    return lines
                lines.append(line)
                if line.startswith("ERROR"):
                    self.close()
                    raise EngineError(self.engine, f"{what}{self.program} reported an error:\n" +
                                      "\n".join(lines[-15:]), self.hint)
            ready, _, _ = select.select([fd], [], [], max(t_end - time.monotonic(), 0))
            if not ready:
                self.close()
                raise EngineError(self.engine, f"{what}{self.program} ran past its "
                                  f"{timeout:.0f} s limit and was killed", self.hint)
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                self.proc.wait()
                raise EngineError(self.engine, f"{what}{self.program} exited (status "
                                  f"{self.proc.returncode}); last output:\n" +
                                  "\n".join(lines[-15:] + [self._buffer.decode(errors='replace')]),
                                  self.hint)
            self._buffer += chunk

    def close(self):
        """End of input ends the interpreter; then make sure it and its group are gone."""
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()
                self.proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                pass
        self._guard()
        for stream in (self.proc.stdin, self.proc.stdout):
            stream.close()
