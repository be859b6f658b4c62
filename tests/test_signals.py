"""SIGINT and SIGTERM at any moment of a command's life (issue 23 item 10): a sweep of delays
from 0 to 2 s after the console command starts (its exec), each signal once per delay, each
delay a new process (`learn`, which imports everything, calibrates, compiles or loads the
loop, claims its directory and runs trials).

Where the signal lands is read from /proc just before it is sent:
- the process has a handler for SIGTERM (the entry module's or the command's: Python itself
  installs one for SIGINT only), or it has mapped `_json` (imported by the command line,
  never by the package or the entry module, so its import has begun): the entry module has
  run, and the command must end with 130 / 143 and exactly one line, no traceback;
- otherwise the interpreter has not yet run the console script's first line of ours (its own
  start-up, then `site` with the environment's .pth files, e.g. an editable install's
  finder). No code of the project has run: the signal's default action ends the process
  (a shell shows 130 / 143), or, for SIGINT once Python has installed its own handler, the
  KeyboardInterrupt that Python prints. Nothing may be on disk then. How short that window
  is, the second test bounds: the package and the entry module import nothing else.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

DELAYS = (0.0, 0.001, 0.002, 0.005, 0.01, 0.02, 0.04, 0.07, 0.1, 0.15, 0.2, 0.3, 0.45, 0.6,
          0.8, 1.0, 1.3, 1.6, 2.0)
AFTER_CLI = (0.0, 0.01, 0.05, 0.2, 0.5, 1.0)
"""Delays after the command line's import began (its `_json` mapped)."""
EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}
_SIGTERM_BIT = 1 << (signal.SIGTERM - 1)


def _command() -> list[str]:
    exe = Path(sys.executable).with_name("elegant-mj")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "elegant_mj"]


def _state(pid: int) -> tuple[bool, bool]:
    """(a SIGTERM handler is installed, the command line's import has begun)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        maps = Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False, False
    caught = next(int(ln.split()[1], 16) for ln in status.splitlines()
                  if ln.startswith("SigCgt:"))
    return bool(caught & _SIGTERM_BIT), "/_json." in maps


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _one(sig: signal.Signals, delay: float, tmp: Path, after_cli: bool = False) -> bool:
    """Send `sig` `delay` s after the start (or after the command line's import began);
    check the outcome; return whether the entry module had run."""
    out = tmp / f"r-{sig.name}-{delay}-{after_cli}"
    p = subprocess.Popen([*_command(), "learn", "--out", str(out), "--trials", "100000",
                          "--set", "trial.timeout_cycles=2", "--quiet"], cwd=tmp,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    # The command exists from its exec on: a signal sent between fork and exec reaches the
    # forked copy of this test process, whose handler only sets a flag that exec discards,
    # so the command would never hear of it (seen once: `learn` ran on with its handlers).
    deadline = time.monotonic() + 60
    while b"learn" not in _cmdline(p.pid):
        assert p.poll() is None and time.monotonic() < deadline, p.communicate()
    if after_cli:
        deadline = time.monotonic() + 300
        while not _state(p.pid)[1]:
            assert p.poll() is None and time.monotonic() < deadline, p.communicate()
            time.sleep(0.001)
    end = time.monotonic() + delay
    while time.monotonic() < end:
        pass
    handled, cli = _state(p.pid)
    p.send_signal(sig)
    err = p.communicate(timeout=600)[1]  # a cold numba compile holds signals to its end
    lines = [ln for ln in err.splitlines() if ln.strip()]
    where = f"{sig.name} at {delay} s (handler={handled}, cli={cli}): rc {p.returncode}\n{err}"
    if handled or cli:
        assert p.returncode == EXIT[sig], where
        assert "Traceback" not in err and "Fatal Python error" not in err, where
        assert len(lines) == 1, where
        assert lines[0].startswith(f"elegant-mj: error: interrupted by {sig.name}"), where
        if "while starting" in lines[0]:  # said by the entry module: nothing written yet
            assert not out.exists() or not any(out.iterdir()), where
        return True
    python_said = (sig == signal.SIGINT and p.returncode in (-sig, 1)
                   and "KeyboardInterrupt" in err)
    ours = p.returncode == EXIT[sig] and len(lines) == 1 and "elegant-mj: error:" in err
    assert (p.returncode == -sig and not lines) or python_said or ours, where
    assert not out.exists() or not any(out.iterdir()), where
    return False


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_at_any_moment_is_one_line_and_its_exit_code(sig, tmp_path):
    if not Path("/proc/self/status").exists():
        pytest.skip("needs /proc")
    for d in DELAYS:
        _one(sig, d, tmp_path)
    # However loaded the machine, some land in the command line's import, its calibration,
    # the loop's loading, the claim of its directory and its first trials.
    for d in AFTER_CLI:
        assert _one(sig, d, tmp_path, after_cli=True)


_IMPORT_PROBE = """
import os, signal, sys
target, sig = sys.argv[1], getattr(signal, sys.argv[2])
def hook(event, args):
    if event == "import" and args[0] == target and not sent:
        sent.append(target)
        print("sent", flush=True)
        os.kill(os.getpid(), sig)
sent = []
sys.addaudithook(hook)
sys.argv = ["elegant-mj", *sys.argv[3:]]
from elegant_mj.entry import main
main()
"""


@pytest.mark.parametrize("target", ["numba._devicearray", "mujoco._callbacks"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_inside_numbas_or_mujocos_c_init_is_one_line(sig, target, tmp_path):
    # The signal is raised as the import of `target` begins, inside a C extension's module
    # init (numba._dispatcher's, MuJoCo's mujoco._specs). Unheld, numba's init printed the
    # interrupt's traceback itself (then "ImportError: numba._devicearray failed to import"),
    # and MuJoCo's discarded it: `learn` ran on to exit 0. cli.held_imports holds the
    # signals over each package's first import; the signal arrives as the import ends.
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-c", _IMPORT_PROBE, target, sig.name, "learn",
                        "--out", str(out), "--trials", "3", "--quiet"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    where = f"{sig.name} at the import of {target}: rc {r.returncode}\n{r.stderr}"
    assert r.stdout.split() == ["sent"], where  # the import happened, inside the command
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == EXIT[sig], where
    assert len(lines) == 1 and lines[0].startswith(
        f"elegant-mj: error: interrupted by {sig.name}"), where
    assert not out.exists() or not any(out.iterdir()), where


def test_the_entry_module_imports_nothing_before_its_handlers(tmp_path):
    # The window in which a signal meets Python's defaults ends where the console script
    # imports `elegant_mj.entry`: the package and the entry module must stay that light
    # (a package that imported ctypes.util to pick MUJOCO_GL ran `ldconfig -p` in a
    # subprocess there, 0.2-0.4 s under load, and a SIGINT in it printed a traceback).
    code = ("import signal, sys; before = set(sys.modules); import elegant_mj.entry; "
            "print(' '.join(sorted(set(sys.modules) - before)))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=tmp_path, env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"},
                       check=True)
    new = set(r.stdout.split())
    assert new <= {"elegant_mj", "elegant_mj.entry"}, sorted(new)


def test_a_finished_command_leaves_the_signals_ignored():
    # Between the command's end and the exit, the entry module's handler would say
    # "interrupted ... while starting; nothing was written" and exit 130 over a finished
    # command's code: the console command leaves the signals ignored instead.
    from elegant_mj.cli.safety import run_guarded

    def mine(_signum: int, _frame: object) -> None:
        pass

    old = {s: signal.signal(s, mine) for s in EXIT}
    try:
        assert run_guarded(lambda _arg: 0, None, then_ignore=True) == 0
        assert all(signal.getsignal(s) is signal.SIG_IGN for s in EXIT)
        for s in EXIT:
            signal.signal(s, mine)
        assert run_guarded(lambda _arg: 0, None) == 0  # the API's main(): handlers restored
        assert all(signal.getsignal(s) is mine for s in EXIT)
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def test_an_interrupt_that_a_library_swallows_still_ends_the_command(tmp_path):
    # A SIGTERM 1 s after start once left `learn` running for over ten minutes, its
    # handlers installed: the Interrupted was caught somewhere below (a ctypes callback, a
    # bare `except:`). The command is ended with its code and line UNWIND_GRACE_S later.
    from elegant_mj.cli.safety import UNWIND_GRACE_S

    code = ("import sys, time\n"
            "from elegant_mj.cli.safety import run_guarded\n"
            "def swallowing(_):\n"
            "    while True:\n"
            "        try:\n"  # 'ready' from inside: the signal cannot land before the try
            "            print('ready', flush=True)\n"
            "            while True:\n"
            "                time.sleep(0.05)\n"
            "        except BaseException:\n"
            "            pass\n"
            "sys.exit(run_guarded(swallowing, None))\n")
    p = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    t = time.monotonic()
    p.send_signal(signal.SIGTERM)
    err = p.communicate(timeout=UNWIND_GRACE_S + 60)[1]
    assert p.returncode == 143, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("elegant-mj: error: interrupted by SIGTERM")
    assert UNWIND_GRACE_S - 0.5 < time.monotonic() - t < UNWIND_GRACE_S + 30


def test_the_grace_timer_is_cancelled_when_the_command_returns():
    # From the Python API (`elegant_mj.cli.main` in a notebook) the process lives on after
    # an interrupted command: the timer must not end it later.
    from elegant_mj.cli.safety import Interrupted, _Signals, run_guarded

    sig = _Signals()
    with pytest.raises(Interrupted):
        sig(signal.SIGINT, None)
    assert sig.timer is not None and sig.timer.is_alive()
    sig.restore(False)
    sig.timer.join(1.0)
    assert not sig.timer.is_alive()
    assert run_guarded(lambda _arg: 0, None) == 0


def test_an_interrupted_api_call_gives_the_callers_handlers_back():
    # `main()` from Python after an interrupt left SIGINT/SIGTERM ignored in the caller, and
    # every process it started later inherited them ignored: in the full suite, a SIGINT sent
    # before a later command's Python had installed its handler was dropped (CI: ten minutes
    # waiting for `learn` to end).
    from elegant_mj.cli.safety import run_guarded

    def interrupted(_arg: object) -> int:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)
        return 0

    before = {s: signal.getsignal(s) for s in EXIT}
    assert run_guarded(interrupted, None) == 130
    assert {s: signal.getsignal(s) for s in EXIT} == before
    child = subprocess.run([sys.executable, "-c", "import signal; print(signal.getsignal("
                            "signal.SIGINT) is signal.SIG_IGN)"], capture_output=True, text=True)
    assert child.stdout.strip() == "False"


def test_every_numba_compile_inside_a_command_runs_with_the_signals_held():
    # A SIGTERM raised inside LLVM's callback into Python while numba emits an object was
    # printed by ctypes with its traceback; cli.held_imports holds the signals over every
    # compilation while a command runs. A listener registered after it sees the handlers
    # swapped for the one that only notes a signal, and the command's back afterwards.
    from numba import njit
    from numba.core import event

    from elegant_mj.cli.held_imports import first_imports_held

    seen = []

    class Spy(event.Listener):
        def on_start(self, _event):
            seen.append(signal.getsignal(signal.SIGINT))

        def on_end(self, _event):
            pass

    outside = signal.getsignal(signal.SIGINT)
    spy = Spy()
    with first_imports_held():
        event.register("numba:compile", spy)
        try:
            njit(lambda x: x + 1)(1)  # a new function: compiled here
        finally:
            event.unregister("numba:compile", spy)
    assert seen and all(h is not outside for h in seen), seen
    assert signal.getsignal(signal.SIGINT) is outside


_IN_CALLBACK = """
import os, signal, sys
from elegant_mj.cli.safety import run_guarded
sig, where = getattr(signal, sys.argv[1]), sys.argv[2]
sys.path.insert(0, sys.argv[3])

def import_lock():
    import fresh_a, fresh_b  # noqa: F401  (imported for the first time: their locks die)

def llvm_object():  # outside any numba compile: no hold
    import llvmlite.binding as llvm

    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    machine = llvm.Target.from_default_triple().create_target_machine()
    engine = llvm.create_mcjit_compiler(llvm.parse_assembly(""), machine)
    engine.set_object_cache(notify_func=lambda module, data: None,
                            getbuffer_func=lambda module: None)
    engine.add_module(llvm.parse_assembly("define i32 @f() {\\n ret i32 1\\n}\\n"))
    engine.finalize_object()

CASES = {"import_lock": (import_lock, "<frozen importlib._bootstrap>", "cb"),
         "llvm_object": (llvm_object, "executionengine.py", "_raw_object_cache_notify")}

def command(argv):
    work, file, function = CASES[where]
    sent = []

    def tracer(frame, event, arg):
        # The signal sent from inside the callback: it is handled there.
        code = frame.f_code
        if (event == "call" and not sent and code.co_name == function
                and os.path.basename(code.co_filename) == file):
            sent.append(1)
            os.kill(os.getpid(), sig)

    sys.settrace(tracer)
    work()
    sys.settrace(None)
    import time
    time.sleep(3)
    print("ran on", sent, file=sys.stderr)
    return 0

sys.exit(run_guarded(command, None))
"""


@pytest.mark.parametrize("where", ["import_lock", "llvm_object"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_inside_a_callback_that_c_drops_exceptions_of_is_one_line(tmp_path, sig,
                                                                           where):
    """Raised inside a Python function that C calls back and whose exceptions it prints and
    drops, the interrupt was printed with a traceback and the command ran on; each seen once
    in test_signals' sweep:
    - importlib's weakref callback `_get_module_lock.<locals>.cb` (run as an import releases
      its lock): "Exception ignored in: ...", a SIGTERM 0.3 s into `learn`;
    - llvmlite's `_raw_object_cache_notify` (a ctypes callback, as LLVM emits an object):
      "Exception ignored on calling ctypes callback function", a SIGINT 1.0 s into a `learn`
      that compiled its loop.
    Now it comes again a moment later, out of there."""
    for name in ("fresh_a", "fresh_b"):
        (tmp_path / f"{name}.py").write_text("X = 1\n")
    r = subprocess.run([sys.executable, "-c", _IN_CALLBACK, sig.name, where, str(tmp_path)],
                       capture_output=True, text=True, timeout=60)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == EXIT[sig], r.stderr
    assert len(lines) == 1 and lines[0].startswith(f"elegant-mj: error: interrupted by "
                                                   f"{sig.name}"), r.stderr
