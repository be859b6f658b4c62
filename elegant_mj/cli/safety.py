"""How a command ends: one line on stderr for every failure, and fixed exit codes.

- input and simulation errors (`ElegantError`), filesystem errors (disk full, file too large,
  permission, ...), a closed stdout pipe, input nested too deeply, out of memory: exit 2;
- SIGINT: 130, SIGTERM: 143, whatever the command was doing when it arrived. A second signal
  while the first unwinds leaves at once with the same code (files are written atomically, so
  that loses at most the trial in progress, which `--resume` runs again).
- anything else is a bug: one line naming it, exit 2; `ELEGANT_MJ_DEBUG=1` re-raises it so the
  traceback shows.

Every line starts `elegant-mj: error:`.
"""

from __future__ import annotations

import errno
import os
import signal
import sys
from collections.abc import Callable
from typing import Any

from elegant_mj.cli.held_imports import first_imports_held
from elegant_mj.errors import ElegantError

EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
UNWIND_GRACE_S = 10.0
"""After a signal, the command has this long to unwind before it is ended with its code."""
_DEBUG_ENV = "ELEGANT_MJ_DEBUG"
_REASONS = {
    errno.ENOSPC: "no space left on the device (disk full)",
    errno.EFBIG: "file too large (over the file-size limit)",
    errno.EROFS: "read-only filesystem",
    errno.EDQUOT: "disk quota exceeded",
}


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; a KeyboardInterrupt so that every `finally` and every
    `except KeyboardInterrupt` that saves work runs as for Ctrl-C."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


_said: list[str] = []


def say(message: str) -> None:
    """Write the one error line; a closed stderr cannot make it a second failure."""
    _said.append(message)
    try:
        sys.stderr.write(f"elegant-mj: error: {message}\n")
        sys.stderr.flush()
    except Exception:
        pass


def _interrupt_text(signum: int) -> str:
    name = signal.Signals(signum).name
    return (f"interrupted by {name}; finished results are on disk (continue with --resume "
            f"where the command has it)")


_SWALLOW_DEPTH = 6
"""Frames looked at, from the one a signal interrupted."""
_DEFER_S = 0.002
"""How long a signal that landed in such a frame waits to come again (the callback takes
microseconds)."""
_CALLBACKS = {("<frozen importlib._bootstrap>", "cb"),
              ("executionengine.py", "_raw_object_cache_notify"),
              ("executionengine.py", "_raw_object_cache_getbuffer")}
"""(file name, function) of the Python functions C calls back whose exceptions C prints and
drops: importlib's module-lock weakref callback and llvmlite's object-cache callbacks
(ctypes)."""


def _swallowing(frame: Any) -> bool:
    """Whether an exception raised at `frame` would not unwind the command: inside one of the
    `_CALLBACKS` or an object's `__del__` (or a few calls below one), where Python prints it
    as "Exception ignored in: ..." (or "... on calling ctypes callback function") with its
    traceback and goes on. Seen in test_signals: a SIGTERM 0.3 s into `learn` in importlib's
    callback (one CI run of six), a SIGINT 1.0 s into a `learn` that had to compile its loop
    in llvmlite's (`cli.held_imports` holds numba's compiles, but LLVM also emits objects
    outside them)."""
    f, depth = frame, 0
    while f is not None and depth < _SWALLOW_DEPTH:
        code = f.f_code
        if code.co_name == "__del__" or (
                (os.path.basename(code.co_filename), code.co_name) in _CALLBACKS):
            return True
        f, depth = f.f_back, depth + 1
    return False


class _Signals:
    """Turns the first SIGINT/SIGTERM into `Interrupted` in the main process."""

    def __init__(self) -> None:
        self.pid = os.getpid()
        self.first: int | None = None
        self.saved: dict[int, Any] = {}
        self.timer: Any = None
        """Set by the first signal; cancelled once the command has returned (`restore`)."""

    def __call__(self, signum: int, frame: object) -> None:
        if os.getpid() != self.pid:
            # A forked worker: its parent got the signal too (a terminal's Ctrl-C reaches the
            # whole group) and reports it; the worker leaves quietly. Its last finished trial
            # is on disk, the one in progress is run again on --resume.
            os._exit(EXIT_CODES[signum])
        if self.first is not None:
            if not _said:
                say(_interrupt_text(self.first))
            os._exit(EXIT_CODES[self.first])
        if _swallowing(frame):
            # Raised here, Interrupted would be printed as "Exception ignored" and dropped: the
            # signal comes again in a moment, from a timer (raised now, it would be handled
            # at once, still in there), when the callback has long returned.
            import threading

            again = threading.Timer(_DEFER_S, os.kill, (self.pid, signum))
            again.daemon = True
            again.start()
            return
        self.first = signum
        self._watch(signum)
        raise Interrupted(signum)

    def _watch(self, signum: int) -> None:
        """Leave anyway if the command has not ended UNWIND_GRACE_S after the signal. A
        library that catches every exception (a ctypes callback, a bare `except:`) can
        swallow the Interrupted; once, a SIGTERM 1 s after start left `learn` running on
        for over ten minutes, its handlers still installed. Unwinding itself takes a second
        or two (pools are stopped at once, a Dask cluster closes in about 1.3 s)."""
        import threading

        def leave() -> None:
            if not _said:
                say(_interrupt_text(signum))
            os._exit(EXIT_CODES[signum])

        self.timer = threading.Timer(UNWIND_GRACE_S, leave)
        self.timer.daemon = True
        self.timer.start()

    def install(self) -> None:
        for s in EXIT_CODES:
            try:
                self.saved[s] = signal.signal(s, self)
            except ValueError:  # not the main thread (e.g. called from a test's thread)
                pass

    def restore(self, ignore: bool) -> None:
        """`ignore`: the console command, on its way out with its code; a late signal must
        not kill it by the default action instead. Otherwise (`main()` called from Python)
        the caller's handlers come back, interrupted or not: ignoring SIGINT there outlived
        the command, and every process the caller started afterwards inherited the ignored
        signal (a SIGINT before its Python installed a handler was lost)."""
        if self.timer is not None:  # the command unwound: `main()` may be called again
            self.timer.cancel()
        for s, h in self.saved.items():
            signal.signal(s, signal.SIG_IGN if ignore else h)


def os_error_text(exc: OSError) -> str:
    reason = _REASONS.get(exc.errno or 0, exc.strerror or str(exc))
    name = exc.filename
    if exc.errno in _REASONS:
        return f"cannot write {name}: {reason}" if name else f"cannot write: {reason}"
    return f"{name}: {reason}" if name else reason


def _signal_behind(exc: BaseException) -> int | None:
    """The signal an error stands for, if it was raised in the signal's place or while one
    was being handled. A C extension's module init that the interrupt lands in (pybind11's,
    MuJoCo's) reports it as "ImportError: initialization failed" with the interrupt as its
    cause: the command was interrupted, not broken."""
    seen: set[int] = set()
    todo: list[BaseException | None] = [exc.__cause__, exc.__context__]
    while todo:
        e = todo.pop()
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        if isinstance(e, Interrupted):
            return e.signum
        if isinstance(e, KeyboardInterrupt):
            return signal.SIGINT
        todo += [e.__cause__, e.__context__]
    return None


def run_guarded(fn: Callable[[Any], int], arg: Any, *, then_ignore: bool = False) -> int:
    """Run `fn(arg)` and map every way it can fail to (one stderr line, exit code).

    `then_ignore`: leave SIGINT/SIGTERM ignored when it returns (the console command, whose
    code stands once the command has ended), not the handlers it found (the entry module's,
    which would say "while starting" and exit 130 after a finished command)."""
    sig = _Signals()
    sig.install()
    _said.clear()
    try:
        try:
            try:
                with first_imports_held():  # numba's and MuJoCo's C inits mishandle a signal
                    code = fn(arg)
                sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
                return code
            except Exception as exc:
                signum = _signal_behind(exc)
                if signum is None:
                    # A C extension's init can replace the interrupt with an error of its
                    # own and no chain (numba's "numba._devicearray failed to import"):
                    # once a signal has arrived, whatever the command raises is that signal.
                    signum = sig.first
                if signum is None:
                    raise
                raise Interrupted(signum) from exc
        except Interrupted as exc:
            say(_interrupt_text(exc.signum))
            return EXIT_CODES[exc.signum]
        except KeyboardInterrupt:
            say(_interrupt_text(signal.SIGINT))
            return 130
        except ElegantError as exc:
            say(str(exc))
            return 2
        except BrokenPipeError:
            # Keep the interpreter's final flush from failing again on the closed pipe.
            try:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, sys.stdout.fileno())
            except (OSError, ValueError):
                pass
            say("the output pipe was closed before all output was written")
            return 2
        except OSError as exc:
            say(os_error_text(exc))
            return 2
        except RecursionError:
            say("input nested too deeply to read")
            return 2
        except MemoryError:
            say("out of memory")
            return 2
        except ModuleNotFoundError as exc:
            say(f"missing module {exc.name!r} (is the package installed with its extras?)")
            return 2
        except Exception as exc:
            if os.environ.get(_DEBUG_ENV):
                raise
            first = str(exc).splitlines()[0][:200] if str(exc) else ""
            say(f"internal error, please report it: {type(exc).__name__}: {first} "
                f"(set {_DEBUG_ENV}=1 for the traceback)")
            return 2
    except Interrupted as exc:  # arrived while handling another failure
        say(_interrupt_text(exc.signum))
        return EXIT_CODES[exc.signum]
    finally:
        sig.restore(then_ignore)
