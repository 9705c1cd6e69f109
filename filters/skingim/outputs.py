"""Safe output paths: never delete or overwrite what the user did not ask to replace.

Every command that writes goes through this module:

* `claim_file(path, inputs, force)` checks an output file before any work: it must not be one of
  the inputs (or inside an input folder), its folder must exist or be creatable and be writable, and
  an existing file is replaced only with ``force`` (otherwise one `SkingimError` line). Folders are
  never replaced by a file.
* `atomic_file(path)` writes through a temporary sibling, renamed over `path` when the block ends
  without an exception; `temp_file(folder)` gives a named scratch file for a writer that must close
  and reopen it (the encoder's DT video).
* `claim_frame_folder(path, inputs)` / `FrameFolder` write a sequence of frame files: a folder that
  does not exist is created (through a temporary sibling renamed at the end); an existing folder is
  accepted only when it is empty or holds nothing but our own frame files (``frame_NNNN.ply|obj``,
  ``rest.ply|obj``), whose stale extras are removed once the new frames are in place, and our own
  temporaries (swept when their process is gone). Anything else in it is refused: a folder holding
  other files is never emptied.

Temporary names start with `TEMP_PREFIX` and carry the writer's process id, so they are
recognisable. They are removed on an exception, on SIGINT (KeyboardInterrupt) and, once
`install_signal_handlers()` ran, on SIGTERM / SIGHUP (turned into `SystemExit`, so every ``finally``
runs). A SIGKILL cannot be caught: `sweep(folder)`, run whenever an output is claimed (in the
output's folder, and inside an existing frame folder, where `FrameFolder` puts its temporary),
removes temporaries whose process is gone. Finished files get the permissions of an ordinary
``open(..., "w")`` under the current umask (``mkstemp`` would leave them 0600, ``mkdtemp`` 0700).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

from skingim.errors import SkingimError

__all__ = ["TEMP_PREFIX", "claim_file", "atomic_file", "temp_file", "claim_frame_folder", "FrameFolder",
           "install_signal_handlers", "sweep", "temp_prefix", "apply_umask", "is_our_frame", "is_temp",
           "check_not_input"]

TEMP_PREFIX = ".skingim-tmp-"
_TEMP_RE = re.compile(re.escape(TEMP_PREFIX) + r"(\d+)-")
_FRAME_RE = re.compile(
    r"^((frame_\d{4,}|rest)\.(ply|obj)|materials\.mtl|texture_\d+\.(png|jpg|webp|ktx2|bin))$")
_SWEEP_AGE = 60.0  # seconds: a temporary younger than this is never swept (its pid may be reused)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def apply_umask(path, folder: bool = False) -> None:
    """Give `path` the mode a plain open() / mkdir() would: 0666 (0777 for folders) minus the umask."""
    os.chmod(path, (0o777 if folder else 0o666) & ~_umask())


def temp_prefix(name: str) -> str:
    """The recognisable prefix of this process's temporaries for an output called `name`."""
    return f"{TEMP_PREFIX}{os.getpid()}-{name[:60]}."


def _resolved(p) -> Path:
    return Path(os.path.abspath(os.path.expanduser(os.fspath(p))))


def _relation(out: Path, inp: Path) -> str | None:
    """How the output `out` meets the input `inp` (both resolved): "is" (the same file, by path or
    inode), "inside" (out lies in an input folder), "holds" (out is a folder holding the input)."""
    try:
        if out.exists() and inp.exists() and os.path.samefile(out, inp):
            return "is"
    except OSError:
        pass
    ro, ri = out.resolve(), inp.resolve()
    if ro == ri:
        return "is"
    if ri in ro.parents:
        return "inside"
    if out.is_dir() and ro in ri.parents:
        return "holds"
    return None


def check_not_input(path: Path, inputs: Iterable) -> None:
    for inp in inputs:
        if inp is None:
            continue
        rel = _relation(_resolved(path), _resolved(inp))
        if rel == "is":
            raise SkingimError(f"{path}: output would overwrite the input {inp}; choose another output")
        if rel == "inside":
            raise SkingimError(f"{path}: output lies inside the input {inp}; choose another output")
        if rel == "holds":
            raise SkingimError(f"{path}: output folder holds the input {inp}; choose another folder")


def _check_folder(folder: Path, what: Path, create: bool) -> None:
    """The folder that will hold `what`: created (with create) or its nearest existing ancestor
    checked; must be a writable folder."""
    if create:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise SkingimError(f"{what}: {folder} exists and is not a folder") from None
        except OSError as e:
            raise SkingimError(f"{what}: cannot create the folder {folder} ({e.strerror})") from None
    probe = folder
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise SkingimError(f"{what}: {probe} exists and is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise SkingimError(f"{what}: the folder {probe} is not writable")


def claim_file(path, inputs: Iterable = (), force: bool = False, create: bool = True) -> Path:
    """Check an output file before any work is done (see module notes); returns it as a Path.

    Raises SkingimError (one line naming `path`) when it is an input, a folder, an existing file
    without `force`, or in a folder that cannot be created or written. create=True makes the
    missing folders now (for writers that put scratch files there); otherwise the writer does.
    """
    p = Path(os.fspath(path)).expanduser()
    if p.is_dir():
        raise SkingimError(f"{p}: is a folder; give a file name")
    check_not_input(p, inputs)
    if p.exists() or p.is_symlink():
        if not force:
            raise SkingimError(f"{p}: exists; use --force to replace it")
        if not p.is_file():
            raise SkingimError(f"{p}: exists and is not a regular file")
    _check_folder(p.parent if str(p.parent) else Path("."), p, create)
    sweep(p.parent)
    return p


@contextlib.contextmanager
def temp_file(folder, name: str = "part", suffix: str = ".tmp") -> Iterator[str]:
    """A scratch file path in `folder` (recognisable name, removed when the block exits)."""
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(name), suffix=suffix, dir=os.fspath(folder))
    os.close(fd)
    try:
        yield tmp
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


@contextlib.contextmanager
def atomic_file(path, mode: str = "wb") -> Iterator:
    """Open a temporary sibling of `path` for writing; rename it over `path` when the block succeeds.

    The file is flushed and fsynced before the rename, gets umask permissions, and is removed if
    the block raises (including KeyboardInterrupt and the SystemExit of a caught signal).
    """
    p = Path(os.fspath(path))
    folder = p.parent if str(p.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(p.name), suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        apply_umask(tmp)
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def is_temp(name: str) -> bool:
    """A name of our temporaries (`TEMP_PREFIX`, a process id, a dash); no output or input has one."""
    return bool(_TEMP_RE.match(name))


def is_our_frame(name: str) -> bool:
    """A file name our frame writers produce (frame_NNNN.ply|obj, rest.ply|obj, and beside textured
    frames materials.mtl and texture_N.png|jpg|webp|ktx2|bin)."""
    return bool(_FRAME_RE.match(name))


def claim_frame_folder(path, inputs: Iterable = (), ours=is_our_frame, what: str = "skingim frames") -> Path:
    """Check a folder output before any work (see module notes); returns it as a Path.

    `ours(name)` tells the file names this writer produces; an existing folder holding any other
    entry is refused (`what` names them in the message). Missing folders are made by the writer.
    """
    p = Path(os.fspath(path)).expanduser()
    check_not_input(p, inputs)
    if p.exists() or p.is_symlink():
        if not p.is_dir():
            raise SkingimError(f"{p}: exists and is not a folder; this output is a folder")
        if not p.is_symlink():
            sweep(p)  # FrameFolder writes into an existing folder through a temporary inside it
        try:  # our temporaries (a killed writer's not yet swept, a running one's) are not foreign
            foreign = sorted(e.name for e in os.scandir(p) if not (e.is_file(follow_symlinks=False)
                                                                   and ours(e.name) or is_temp(e.name)))
        except OSError as e:
            raise SkingimError(f"{p}: cannot list the folder ({e.strerror})") from None
        if foreign:
            more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
            raise SkingimError(f"{p}: folder holds files that are not {what} ({foreign[0]!r}"
                               f"{more}); give an empty or new folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise SkingimError(f"{p}: the folder is not writable")
    else:
        _check_folder(p.parent if str(p.parent) else Path("."), p, create=False)
    if p.parent.exists():
        sweep(p.parent)
    return p


class FrameFolder:
    """Write frame files into `path` (already checked by `claim_frame_folder`); use as a context.

    New folder: frames go to a temporary sibling renamed to `path` at the end. Existing folder (empty
    or our own frames): frames go to a temporary subfolder, are moved in one by one at the end
    (each rename replaces a same-named old frame), then old frames not rewritten are removed. On an
    exception nothing in `path` has changed.
    """

    def __init__(self, path):
        self.path = Path(os.fspath(path))
        self._existing = self.path.is_dir()
        base = self.path if self._existing else (self.path.parent if str(self.path.parent) else Path("."))
        base.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=temp_prefix(self.path.name), dir=base))
        self.names: list[str] = []

    def write(self, name: str, data: bytes) -> None:
        if not is_our_frame(name):
            raise SkingimError(f"{self.path}: {name!r} is not a frame file name")
        target = self.tmp / name
        with open(target, "wb") as fh:
            fh.write(data)
        self.names.append(name)

    def commit(self) -> None:
        if not self._existing:
            apply_umask(self.tmp, folder=True)
            os.replace(self.tmp, self.path)
            return
        for name in self.names:
            os.replace(self.tmp / name, self.path / name)
        keep = set(self.names)
        for e in os.scandir(self.path):
            if e.is_file(follow_symlinks=False) and is_our_frame(e.name) and e.name not in keep:
                os.unlink(e.path)
        os.rmdir(self.tmp)

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            try:
                self.commit()
            except BaseException:
                self.abort()
                raise
        else:
            self.abort()
        return False


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep(folder) -> list[str]:
    """Remove our temporaries in `folder` left by killed processes; returns the names removed.

    Only names starting with `TEMP_PREFIX` whose process id is not running and that are older than
    a minute are touched.
    """
    removed = []
    try:
        entries = list(os.scandir(os.fspath(folder) or "."))
    except OSError:
        return removed
    now = time.time()
    for e in entries:
        m = _TEMP_RE.match(e.name)
        if not m or _pid_alive(int(m.group(1))):
            continue
        try:
            if now - e.stat(follow_symlinks=False).st_mtime < _SWEEP_AGE:
                continue
            if e.is_dir(follow_symlinks=False):
                shutil.rmtree(e.path)
            else:
                os.unlink(e.path)
            removed.append(e.name)
        except OSError:
            continue
    return removed


def _raise_exit(signum, frame):
    signal.signal(signum, signal.SIG_DFL)  # a second signal of the same kind ends the process at once
    raise SystemExit(128 + signum)


def install_signal_handlers() -> None:
    """Turn SIGTERM and SIGHUP into SystemExit(128 + signal) so that every `finally` and `except
    BaseException` cleanup runs (temporaries removed). Only from the main thread; idempotent."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return
    for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
        if sig is not None and signal.getsignal(sig) in (signal.SIG_DFL, None):
            signal.signal(sig, _raise_exit)
