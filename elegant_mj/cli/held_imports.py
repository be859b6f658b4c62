"""The first import of numba and of MuJoCo runs with SIGINT/SIGTERM held (`files.signals_held`).

Their C extensions' module inits run Python code (nested imports), so the command's signal
handler, which raises, can fire inside them, and there the exception is theirs to handle.
Measured by raising the interrupt at the start of each import that runs inside a C
extension's init (106 of `elegant-mj learn`'s 825 imports, one process each, an audit hook on
"import"; SIGINT and SIGTERM alike), two of those inits handle it badly:
- numba._dispatcher's init, importing numba._devicearray, prints the interrupt's traceback
  itself (7 lines) before it fails with "ImportError: numba._devicearray failed to import";
- MuJoCo's init (mujoco._specs importing mujoco._callbacks, pybind11) discards it: the
  interrupted command ran on to its end and exit 0.
Every other, numpy's and scipy's C inits included, passed the interrupt on; with these two
held, a SIGINT at each of the 825 gave one line and 130, but where no handler of ours was
installed yet (the package and the entry module themselves). Held, the
signal is noted and raised as the package's import ends, where the command turns it into its
one line and exit code; a Ctrl-C waits for the rest of that import (`import numba` took
0.7-0.8 s, `import mujoco` 0.4 s, at load 8 on two cores).

A finder first on `sys.meta_path` catches that first import wherever it happens (the commands
import lazily, and dm_control or Gymnasium may be what imports MuJoCo); for any other name it
returns at once (0.2 us a call, 0.2 ms over `learn`'s imports). It is on the path only while
a command runs (`cli.safety.run_guarded`).
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from types import ModuleType
from typing import Any

from elegant_mj.files import signals_held

HELD = frozenset({"numba", "mujoco"})
"""Top-level packages whose whole first import runs with the signals held."""


class _HeldLoader:
    """The package's own loader, its module's execution held; gone once the import ends."""

    def __init__(self, loader: Any) -> None:
        self.loader = loader

    def __getattr__(self, name: str) -> Any:
        return getattr(self.loader, name)

    def create_module(self, spec: Any) -> ModuleType | None:
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        with signals_held():
            try:
                self.loader.exec_module(module)
            finally:
                module.__loader__ = self.loader
                if module.__spec__ is not None:
                    module.__spec__.loader = self.loader
        if module.__name__ == "numba":
            _COMPILES.hold()


class _HeldFinder:
    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname not in HELD:
            return None
        for finder in sys.meta_path:  # the finders that would have found it, in their order
            find = getattr(finder, "find_spec", None)
            if finder is self or find is None:
                continue
            spec = find(fullname, path, target)
            if spec is not None:
                if spec.loader is not None and hasattr(spec.loader, "exec_module"):
                    spec.loader = _HeldLoader(spec.loader)
                return spec
        return None


class _CompilesHeld:
    """Every numba compilation runs with SIGINT/SIGTERM held (numba's "numba:compile" event,
    nested compiles counted): LLVM calls back into Python as it emits each object
    (llvmlite's `_raw_object_cache_notify`), and a SIGTERM whose handler raised there was
    printed by ctypes as "Exception ignored on calling ctypes callback function" with its
    traceback (a cold `learn` at 0.8 s in test_signals, outside the loop's own held
    compile). Held, the signal arrives as the compilation ends, outside numba's lock."""

    def __init__(self) -> None:
        self.listener: Any = None

    def hold(self) -> None:
        if self.listener is not None or "numba" not in sys.modules:
            return
        from numba.core import event

        class Held(event.Listener):
            depth = 0
            stack: contextlib.ExitStack | None = None

            def on_start(self, _event: Any) -> None:
                if self.depth == 0:
                    self.stack = contextlib.ExitStack()
                    self.stack.enter_context(signals_held())
                self.depth += 1

            def on_end(self, _event: Any) -> None:
                self.depth -= 1
                if self.depth == 0 and self.stack is not None:
                    stack, self.stack = self.stack, None
                    stack.close()  # a held signal is raised here, as the compile ends

        self.listener = Held()
        event.register("numba:compile", self.listener)

    def release(self) -> None:
        if self.listener is None:
            return
        from numba.core import event

        with contextlib.suppress(ValueError, KeyError):
            event.unregister("numba:compile", self.listener)
        self.listener = None


_COMPILES = _CompilesHeld()


@contextlib.contextmanager
def first_imports_held() -> Iterator[None]:
    """While the block runs, the first import of each `HELD` package is held, and so is
    every numba compilation."""
    finder = _HeldFinder()
    sys.meta_path.insert(0, finder)
    _COMPILES.hold()  # numba imported already (a command called from Python)
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):
            sys.meta_path.remove(finder)
        _COMPILES.release()
