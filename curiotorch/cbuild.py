"""Build C sources into a cached shared library with the system C compiler, load it with ctypes.

Used by the native kernels, each with its own library: the agent's step (:mod:`curiotorch.native`,
``csrc/agent_step.c``), the arm's sensor read-out (:mod:`curiotorch.envs.arm.native_readout`,
``csrc/arm_readout.c``) and the arm's fused B = 1 loop (:mod:`curiotorch.envs.arm.fused`,
``csrc/arm_loop.c``). A library is compiled on first use (well under a second) into a cache folder
(``$CURIOTORCH_NATIVE_DIR``, else ``$XDG_CACHE_HOME/curiotorch`` or ``~/.cache/curiotorch``, else the
temporary folder), named by a hash of the sources, headers and flags, written to a temporary file and
renamed (safe for parallel sweeps). ``CURIOTORCH_NATIVE=0`` turns every kernel off.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

__all__ = ["CFLAGS", "CSRC", "Kernel", "build", "check_layout", "compiler"]

#: The folder of the C sources.
CSRC = Path(__file__).resolve().parent / "csrc"
# No contraction of a*b+c into one FMA and no fast-math: every operation rounds as written (IEEE 754).
CFLAGS = ["-O2", "-std=c11", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math"]


def cache_dir() -> Path:
    """The first folder a library is built into (``$CURIOTORCH_NATIVE_DIR`` or the user's cache)."""
    if os.environ.get("CURIOTORCH_NATIVE_DIR"):
        return Path(os.environ["CURIOTORCH_NATIVE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "curiotorch"


def compiler() -> str | None:
    """The C compiler: ``$CC``, else ``cc``, ``gcc`` or ``clang`` (None when none is found)."""
    for cc in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


def build(
    name: str,
    sources: Sequence[Path],
    headers: Sequence[Path] = (),
    cc: str | None = None,
    flags: Sequence[str] = (),
) -> ctypes.CDLL:
    """Compile ``sources`` (which include ``headers``) into ``<name>-<machine>-<hash>.so`` and load it.

    ``flags`` are added to :data:`CFLAGS` (include folders, for instance). A library already built for the
    same sources, headers, compiler and flags is loaded as it is. Raises RuntimeError without a compiler,
    when compiling fails, or when no cache folder can be written.
    """
    cc = cc or compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC, or install gcc/clang)")
    source = b"".join(src.read_bytes() for src in (*sources, *headers))
    tag = hashlib.sha256(source + " ".join([cc, *CFLAGS, *flags]).encode()).hexdigest()[:16]
    suffix = ".dll" if sys.platform == "win32" else ".so"
    file = f"{name}-{platform.machine()}-{tag}{suffix}"
    user = os.getuid() if hasattr(os, "getuid") else os.getlogin()
    places = [cache_dir() / file, Path(tempfile.gettempdir()) / f"curiotorch-{user}" / file]
    out = next((p for p in places if p.exists()), None)
    for place in places if out is None else ():  # not built yet: into the first folder that can be written
        try:
            place.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(suffix=suffix, dir=place.parent)
        except OSError:  # e.g. a read-only cache folder: try the temporary folder
            continue
        os.close(fd)
        try:
            cmd = [cc, *CFLAGS, *flags, "-o", tmp, *map(str, sources), "-lm"]
            res = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if res.returncode:
                raise RuntimeError(f"{' '.join(cmd)} failed:\n{res.stderr.strip()}")
            os.replace(tmp, place)  # atomic: a parallel build of the same sources writes the same bytes
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        out = place
        break
    if out is None:
        raise RuntimeError(f"no writable folder for the kernels among {[str(p.parent) for p in places]}")
    return ctypes.CDLL(str(out))


def check_layout(
    lib: ctypes.CDLL, name: str, mirror: type[ctypes.Structure], version: int, where: str
) -> None:
    """Check that the C struct ``name`` of ``lib`` is laid out as its ctypes ``mirror``: the library's
    ``<name>_size()`` and ``<name>_version()`` against ``sizeof(mirror)`` and ``version``; RuntimeError (the
    library is then unavailable) naming the source ``where`` and the mirror when they differ."""
    size_fn, version_fn = getattr(lib, f"{name}_size"), getattr(lib, f"{name}_version")
    size_fn.argtypes, size_fn.restype = [], ctypes.c_int64
    version_fn.argtypes, version_fn.restype = [], ctypes.c_int64
    size, got = size_fn(), version_fn()
    if (size, got) != (ctypes.sizeof(mirror), version):
        raise RuntimeError(
            f"{where}'s {name} (size {size}, version {got}) does not match {mirror.__module__}."
            f"{mirror.__qualname__} (size {ctypes.sizeof(mirror)}, version {version})"
        )


class Kernel:
    """One native library, built on first :meth:`library` call and kept (or the reason it is missing).

    Args:
        name: the library's file-name stem.
        sources: the C files compiled into it.
        headers: the headers they include (part of the cache key).
        bind: called with the loaded library to declare its functions' types and check its layout;
            a RuntimeError it raises makes the library unavailable with that reason.
        flags: compiler flags beyond :data:`CFLAGS` (part of the cache key).
    """

    def __init__(
        self,
        name: str,
        sources: Sequence[Path],
        headers: Sequence[Path] = (),
        bind: Callable[[ctypes.CDLL], None] | None = None,
        flags: Sequence[str] = (),
    ) -> None:
        self.name, self.sources, self.headers, self.bind = name, tuple(sources), tuple(headers), bind
        self.flags = tuple(flags)
        self._lib: ctypes.CDLL | None = None
        self._reason: str | None = None
        self._tried = False

    def build(self, cc: str | None = None) -> ctypes.CDLL:
        """Build (or load the cached build) and bind it; raises RuntimeError or OSError when it cannot."""
        lib = build(self.name, self.sources, self.headers, cc, self.flags)
        if self.bind is not None:
            self.bind(lib)
        return lib

    def library(self, build: Callable[[], ctypes.CDLL] | None = None) -> ctypes.CDLL | None:
        """The library (built on the first call with ``build``, default :meth:`build`), or None."""
        if not self._tried:
            self._tried = True
            if os.environ.get("CURIOTORCH_NATIVE", "1") == "0":
                self._reason = "disabled by CURIOTORCH_NATIVE=0"
            else:
                try:
                    self._lib = (build or self.build)()
                except (OSError, RuntimeError) as exc:
                    self._reason = f"could not build {', '.join(src.name for src in self.sources)}: {exc}"
        return self._lib

    def unavailable_reason(self) -> str | None:
        """Why :meth:`library` is None (None when it is available or was not asked for yet)."""
        return self._reason
