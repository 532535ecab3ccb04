"""The run directory (README "The run directory"; stable: other tools read it).

    trajectory.npz   recorded arrays (SI, float64) + follower_names, leader_names, adjacency
    metrics.json     compute_summary(result)
    scenario.toml    the fully resolved scenario that reproduces the run
    recording.rrd    the Rerun recording (written by auv_mujoco.sinks.rerun_sink)
    warnings.txt     numerical warnings of the run, if any (a diverging run's details)

How a run directory is written as a whole (lock, staging folder, swap) is :class:`StagedRun`; the policy is in
docs/run-directory.md.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import re
import shutil
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

import numpy as np

from auv_mujoco.errors import ConfigError

if TYPE_CHECKING:
    from auv_mujoco.loop.closed_loop import RunResult

TRAJECTORY_KEYS = (
    "t_s", "eta", "nu", "tau", "tau_w", "f", "f_hat", "z1", "z2", "w_hat_dot_norm", "leaders_eta",
    "leaders_eta_dot", "target_eta", "hull_distance_m", "clearance_m", "nu_d", "nu_hat", "current_world",
)
"""The arrays of trajectory.npz, in this order (f_hat, z2, w_hat_dot_norm, nu_d, nu_hat: the DSC laws' signals,
absent for a law that does not declare them); a per-vehicle law's declared signals follow, by name."""

THRUSTER_SIGNALS = ("tau_cmd", "thrust_N", "thrust_saturated")
"""Written only when the followers have thrusters (auv_mujoco.loop.recorder.THRUSTER_SIGNALS)."""


# ---------------------------------------------------------------------------------------------- output errors
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS})
"""Errors only writing raises: a full disk, a quota, a file beyond the size limit, a read-only file system."""

PATH_ERRNOS = frozenset({errno.EACCES, errno.EPERM, errno.ENOTDIR, errno.EISDIR, errno.EEXIST, errno.ENAMETOOLONG,
                         errno.ELOOP})
"""Errors of a path that cannot be written (not permitted, a file where a folder must be): an output's problem when
the path is an output's."""


class OutputError(ConfigError):
    """An output could not be written (exit 2): one line naming the output, the file and the problem.

    Attributes:
        kept: the folder that keeps what was written (marked INCOMPLETE), or None.
    """

    def __init__(self, message: str, *, kept: Path | None = None) -> None:
        super().__init__(message)
        self.kept = kept


def _under(filename: Any, roots: Sequence[Path]) -> bool:
    path = os.path.abspath(os.fsdecode(filename))
    for root in roots:
        r = os.path.abspath(root)
        if path == r or path.startswith(r.rstrip(os.sep) + os.sep):
            return True
    return False


def output_error(e: OSError, where: str, *, within: Sequence[Path] | None = None, folder: Path | None = None,
                 kept: Path | None = None) -> OutputError | None:
    """``e`` as the OutputError of an output, or None when it is not one (a bug's OSError stays one).

    Args:
        e: what writing raised.
        where: the output as the user named it (``--out runs/x``), the message's start ("": none).
        within: the paths the block writes; None: the block writes nothing else, so every error of
            WRITE_ERRNOS or PATH_ERRNOS is an output's. Otherwise an error of PATH_ERRNOS is an output's only
            when its file lies under one of them (a file the block reads is not).
        folder: the folder written to, named when ``e`` names no file (an error of ``write()``).
        kept: the folder that keeps what was written, named in the message.
    """
    if e.errno not in WRITE_ERRNOS and e.errno not in PATH_ERRNOS:
        return None
    if e.errno in PATH_ERRNOS and within is not None and (e.filename is None or not _under(e.filename, within)):
        return None
    problem = e.strerror or os.strerror(e.errno or 0)
    if e.filename is not None:
        what = f"cannot write {os.fsdecode(e.filename)}"
    else:
        what = f"cannot write in {folder}" if folder is not None else "cannot write"
    tail = f"; what was written is kept in {kept} (marked {INCOMPLETE})" if kept is not None else ""
    return OutputError(f"{where}: {what}: {problem}{tail}" if where else f"{what}: {problem}{tail}", kept=kept)


@contextlib.contextmanager
def guarded_output(where: str, *, within: Sequence[Path] | None = None,
                   folder: Path | None = None) -> Iterator[None]:
    """The block's OSError of writing an output (see :func:`output_error`) raised as an OutputError (exit 2)."""
    try:
        yield
    except OSError as e:
        err = output_error(e, where, within=within, folder=folder)
        if err is None:
            raise
        raise err from e


@contextlib.contextmanager
def naming(path: Path) -> Iterator[None]:
    """An OSError raised while ``path`` is written names it (``write()`` raises without a file name)."""
    try:
        yield
    except OSError as e:
        if e.filename is None:
            e.filename = str(path)
        raise


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.generic):
        return _json_safe(x.item())
    return x


def write_json(path: Path, data: dict[str, Any]) -> Path:
    with naming(path):
        path.write_text(json.dumps(_json_safe(data), indent=2) + "\n")
    return path


def write_bytes_durably(path: Path, data: bytes) -> Path:
    """``data`` written to ``path`` and synced to the disk; an OSError names ``path`` (a full disk: ENOSPC, and
    what fitted stays in the file)."""
    view = memoryview(data)
    with naming(path), open(path, "wb") as f:
        for k in range(0, len(view), WRITE_BACK_BYTES):
            f.write(view[k : k + WRITE_BACK_BYTES])
        f.flush()
        os.fsync(f.fileno())
    return path


WRITE_BACK_BYTES = 8 << 20
"""save_npz hands the file to the disk and drops it from the page cache every this many bytes (see save_npz)."""


def _sync_file_range() -> Any:
    """libc's sync_file_range (Linux), or None."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        fn = ctypes.CDLL(None, use_errno=True).sync_file_range
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_int64, ctypes.c_int64, ctypes.c_uint]
    return fn


_SYNC_RANGE_ALL = 1 | 2 | 4  # SYNC_FILE_RANGE_WAIT_BEFORE | _WRITE | _WAIT_AFTER


def _write_back(f: Any, start: int, sync_range: Any) -> int:
    """Bytes ``start`` .. the end of ``f`` written to the disk and dropped from the page cache; returns the end."""
    f.flush()
    end = f.tell()
    if end > start:
        fd = f.fileno()
        if sync_range is not None:
            sync_range(fd, start, end - start, _SYNC_RANGE_ALL)  # a failure only leaves the pages to fsync
        if hasattr(os, "posix_fadvise"):
            try:
                os.posix_fadvise(fd, start, end - start, os.POSIX_FADV_DONTNEED)
            except OSError:
                pass
    return end


def save_npz(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    """``np.savez(path, **arrays)`` (the same archive: stored members ``<key>.npy``, zip64, format 1.0 headers;
    tests/test_run_dir_npz.py), written faster:

    * each array's memory is written as it is (``format.write_array`` copies every 16 MiB chunk for a file in
      a zip);
    * every WRITE_BACK_BYTES the file so far goes to the disk (``sync_file_range``) and leaves the page cache
      (``posix_fadvise(DONTNEED)``), so the cache reuses a few megabytes of pages instead of taking new ones for
      the whole file: 126 MB of npz written and synced in 0.27-0.31 s instead of np.savez's 0.53-0.72 s here (a
      VM, where a page the guest has never used costs a fault in the host). The run directory syncs its files
      at commit anyway (:class:`StagedRun`), so the disk writes are not extra work, only earlier; a reader
      right after the run reads the file from the disk, not from the cache.

    Uncompressed: float64 state with noise does not compress (105 MB zipped vs 108 MB raw for the 80 s paper
    run) and zlib took more than half of the run's wall time.
    """
    import zipfile

    from numpy.lib import format as npy

    sync_range = _sync_file_range()
    with open(path, "wb") as raw, zipfile.ZipFile(raw, mode="w", compression=zipfile.ZIP_STORED,
                                                  allowZip64=True) as zf:
        done = 0
        for key, value in arrays.items():
            a = np.asarray(value)
            if not a.flags.c_contiguous:
                a = a.copy(order="C")
            if a.dtype.hasobject:
                raise TypeError(f"save_npz: {key} holds Python objects")
            with zf.open(f"{key}.npy", "w", force_zip64=True) as f:
                npy.write_array_header_1_0(f, npy.header_data_from_array_1_0(a))
                data = a.reshape(-1).view(np.uint8)
                for k in range(0, data.size, WRITE_BACK_BYTES):
                    f.write(data[k : k + WRITE_BACK_BYTES])
                    if raw.tell() - done >= WRITE_BACK_BYTES:
                        done = _write_back(raw, done, sync_range)
    return path


def write_trajectory(result: RunResult, path: Path) -> Path:
    a = result.arrays
    return save_npz(path, {
        **{k: np.asarray(a[k], dtype=float) for k in (*TRAJECTORY_KEYS, *sorted(set(a) - set(TRAJECTORY_KEYS)))
           if k in a},
        "follower_names": np.array(result.scenario.follower_names),
        "leader_names": np.array(result.scenario.leader_names),
        "adjacency": np.asarray(result.graph.adjacency, dtype=float),
        **({"edge_names": np.array(result.edge_names)} if result.edge_names else {}),
    })


class TrajectoryWriter:
    """trajectory.npz written and synced to disk by a thread while the caller goes on (the summary is computed
    meanwhile: ``save_npz``'s writes and ``fsync`` let go of the GIL); :meth:`wait` returns once the file is on
    the disk and raises what the writer raised (a full disk: the OSError). The thread is not a daemon: a process
    that ends early still finishes the file, which its staging folder keeps marked incomplete."""

    def __init__(self, result: RunResult, path: Path) -> None:
        self.path = Path(path)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._write, args=(result,), name="auv-trajectory-writer")
        self._thread.start()

    def _write(self, result: RunResult) -> None:
        try:
            with naming(self.path):
                write_trajectory(result, self.path)
                with open(self.path, "rb") as f:
                    os.fsync(f.fileno())
        except BaseException as e:  # noqa: BLE001 -- handed to the caller's thread by wait(), which raises it
            self._error = e

    def wait(self) -> Path:
        """The written file's path, once it is whole and synced (an OSError of the writer names the file)."""
        self._thread.join()
        if self._error is not None:
            error, self._error = self._error, None
            raise error
        return self.path


def write_run_dir(result: RunResult, out_dir: Path, *, summary: dict[str, Any], scenario_toml: str) -> Path:
    """Write trajectory.npz, metrics.json and scenario.toml into out_dir (created if needed)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "scenario.toml").write_text(scenario_toml)
    write_trajectory(result, out_dir / "trajectory.npz")
    write_json(out_dir / "metrics.json", summary)
    return out_dir


# ---------------------------------------------------------------------------------------------- whole runs
INCOMPLETE = "INCOMPLETE"
"""The marker file of a folder being written (or left behind by a writer that died)."""

RUN_FILES = ("metrics.json", "trajectory.npz", "scenario.toml", "recording.rrd", "comparison.json", INCOMPLETE)
"""A folder holding any of these is a run directory (an earlier run, complete or not)."""

_RENAME_EXCHANGE = 2  # linux/fs.h
_AT_FDCWD = -100


def safe_name(name: str) -> str:
    """``name`` as one file-name component: letters, digits, '.', '_', '-' only, no leading dot.

    A scenario named ``../../x`` or ``/etc/x`` or holding control characters gives ``x`` or ``etc_x``: the
    default run directory ``runs/<name>-<what>`` can never leave ``runs/``.
    """
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._-")
    return safe[:100] or "scenario"


def try_lock(path: Path) -> Any:
    """An exclusive flock on ``path`` (created): the open file holding it, None when another process holds it,
    True where there are no locks (not POSIX)."""
    try:
        import fcntl
    except ImportError:
        return True
    with naming(path):
        f = open(path, "a+")  # noqa: SIM115  (held by the caller until it lets go)
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        return None
    return f


def is_run_dir(path: Path) -> bool:
    """Whether ``path`` is a folder holding a run (complete or not)."""
    return path.is_dir() and any((path / f).exists() for f in RUN_FILES)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE); False where that is not available."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_tree(path: Path) -> None:
    """Every file below ``path``, then ``path`` itself, synced to disk."""
    for p in sorted(path.rglob("*")):
        if p.is_file():
            with open(p, "rb") as f:
                os.fsync(f.fileno())
    fsync_dir(path)


def _earlier(path: Path) -> str:
    """What an earlier run directory holds, for a message."""
    if (path / INCOMPLETE).exists():
        return "an incomplete run"
    try:
        m = json.loads((path / "metrics.json").read_text())
        about = ", ".join(f"{k} {m[k]}" for k in ("status", "seed") if m.get(k) is not None)
    except (OSError, ValueError, AttributeError, TypeError):
        return "an earlier run"
    return f"an earlier run ({about})" if about else "an earlier run"


class StagedRun:
    """A run directory written whole: files go to a sibling staging folder that replaces ``out`` at commit.

    Layout while a run goes on (``out = runs/paper-pndsc``)::

        runs/.paper-pndsc.lock              flock held by the writer (a second writer is refused)
        runs/paper-pndsc.incomplete-<pid>/  the new run, with an INCOMPLETE file saying who writes it and why
                                            it would stay incomplete
        runs/paper-pndsc/                   the earlier run (if any), untouched until the commit

    ``commit()`` removes the marker, syncs the files and swaps the staging folder into place in one
    ``renameat2(RENAME_EXCHANGE)`` (two renames where the system lacks it), then deletes the earlier run.
    A crash at any moment leaves the earlier complete run, the new complete run, or the staging folder,
    named ``.incomplete-<pid>`` and holding its INCOMPLETE note. Use as a context manager: leaving it
    without commit() removes the staging folder when nothing was simulated (``keep`` false), else keeps it
    and writes the reason into INCOMPLETE.

    Writing an output is guarded here, from the lock to the commit: an OSError of writing one (a full disk, a
    read-only file system, a file too large: :func:`output_error`), raised while the staging folder is set up
    or inside the ``with`` block (the background TrajectoryWriter's included, re-raised by its ``wait()``),
    leaves as an :class:`OutputError` naming ``--out`` and the file (exit 2); the staging folder keeps what
    was written, marked INCOMPLETE, and the earlier run is untouched.
    """

    def __init__(self, out: Path, *, overwrite: bool = False, option: str = "--out") -> None:
        # through a symlink: the folder it points to is locked and replaced, the link stays
        self.out = out = Path(out).resolve() if Path(out).is_symlink() else Path(out)
        self.option = option
        self.committed = False
        self.keep = False
        """Set once there is something worth keeping (the simulation ran): a failure then keeps the folder."""
        self._extra: list[tuple[Path, Path]] = []
        self._extra_options: dict[Path, str] = {}  # a temporary file -> the option that named its final path
        self._lock_file = None
        self._extra_locks: list[Any] = []
        where = f"{option} {out}"
        with guarded_output(where, folder=out.parent):  # nothing but outputs is written here
            self._set_up(where, overwrite)

    def _set_up(self, where: str, overwrite: bool) -> None:
        out = self.out
        for parent in [out, *out.parents]:
            if parent.exists() and not parent.is_dir():
                raise ConfigError(f"{where}: {parent} is a file, not a folder")
            if parent.exists():
                break
        name = out.name
        if name in ("", ".", ".."):
            raise ConfigError(f"{where}: name a folder of its own (not {str(out)!r})")
        parent = out.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"{where}: cannot create {parent}: {e.strerror}") from None
        self._lock(parent / f".{name}.lock")
        try:
            if out.exists():
                if any(out.iterdir()):
                    if not is_run_dir(out):
                        raise ConfigError(f"{where}: the folder exists and holds files that are not a run; "
                                          "choose another folder")
                    if not overwrite:
                        raise ConfigError(f"{where}: holds {_earlier(out)}; pass --overwrite to replace it "
                                          "(it is kept until the new run is complete), or choose another folder")
                if not os.access(out, os.W_OK | os.X_OK):
                    raise ConfigError(f"{where}: the folder is not writable")
            self.path = parent / f"{name}.incomplete-{os.getpid()}"
            if self.path.exists():
                shutil.rmtree(self.path)
            self.path.mkdir()
            try:
                self._note("is being written")
            except BaseException:  # nothing is written yet: no folder is left behind
                shutil.rmtree(self.path, ignore_errors=True)
                raise
        except BaseException:
            self._unlock()
            raise

    # ------------------------------------------------------------------ lock
    def _lock(self, path: Path) -> None:
        try:
            f = try_lock(path)
        except OSError as e:
            raise ConfigError(f"{self.option} {self.out}: cannot write in {path.parent}: {e.strerror}") from None
        if f is True:  # not POSIX: no lock
            return
        if f is None:
            try:
                who = path.read_text().strip()  # what the holder wrote: "pid N"
            except OSError:
                who = ""
            raise ConfigError(f"{self.option} {self.out}: another run is writing this folder"
                              + (f" ({who})" if who else "") + "; wait for it or choose another folder")
        try:
            with naming(path):
                f.seek(0)
                f.truncate()
                f.write(f"pid {os.getpid()}\n")
                f.flush()
        except OSError:
            with contextlib.suppress(OSError):  # closing flushes the same bytes again (the fd is closed anyway)
                f.close()
            raise
        self._lock_file = f

    def _unlock(self) -> None:
        if self._lock_file is not None:
            self._lock_file.close()  # closing releases the flock; the empty lock file stays (harmless)
            self._lock_file = None
        while self._extra_locks:
            self._extra_locks.pop().close()

    # ------------------------------------------------------------------ writing
    def _note(self, what: str) -> None:
        with naming(self.path / INCOMPLETE):
            self._write_note(what)

    def _write_note(self, what: str) -> None:
        (self.path / INCOMPLETE).write_text(
            f"This folder is incomplete: auv-mujoco (pid {os.getpid()}, started "
            f"{time.strftime('%Y-%m-%d %H:%M:%S %z')}) {what}.\n"
            f"It was to become {self.out}. If no auv-mujoco process {os.getpid()} is running, it died (killed, "
            "out of memory or disk) before the run was complete; what it wrote is kept here, and the folder may "
            "be deleted.\n"
        )

    def file(self, final: Path, *, option: str = "--rrd") -> Path:
        """Where to write a file that belongs outside the run directory (--rrd PATH); moved at commit. The final
        path (through a symlink: its target) is locked until then, so two runs cannot write one file.

        Raises:
            ConfigError: another run is writing that file.
        """
        final = Path(final).resolve()
        lock = final.parent / f".{final.name}.lock"
        f = try_lock(lock)
        if f is None:
            raise ConfigError(f"{option} {final}: another run is writing this file; wait for it or choose another "
                              "file")
        if f is not True:
            self._extra_locks.append(f)
        tmp = final.parent / f".{final.name}.incomplete-{os.getpid()}"
        self._extra.append((tmp, final))
        self._extra_options[tmp] = f"{option} {final}"
        return tmp

    def commit(self) -> Path:
        """Put the staged run in place of ``out`` (see the class); returns ``out``."""
        (self.path / INCOMPLETE).unlink()
        _fsync_tree(self.path)
        out, parent = self.out, self.out.parent
        old = parent / f".{out.name}.replaced-{os.getpid()}"
        if out.exists():
            if _exchange(self.path, out):
                self.path.rename(old)
            else:
                out.rename(old)
                self.path.rename(out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            self.path.rename(out)
        fsync_dir(parent)
        for tmp, final in self._extra:
            if tmp.exists():
                os.replace(tmp, final)
        self.committed = True
        self._unlock()
        return out

    def __enter__(self) -> Self:
        return self

    def _outputs(self) -> list[Path]:
        """Every path this run writes: the run directory, its staging and replaced folders, the lock, --rrd."""
        parent = self.out.parent
        return [self.out, self.path, parent / f".{self.out.name}.lock",
                parent / f".{self.out.name}.replaced-{os.getpid()}", *(p for pair in self._extra for p in pair)]

    def __exit__(self, exc_type, exc, tb) -> None:
        kept = None
        try:
            if not self.committed:
                if self.keep and self.path.exists():
                    kept = self.path
                    why = "stopped" if exc is None else f"stopped by {type(exc).__name__}: {str(exc)[:300]}"
                    try:
                        self._note(why)
                    except OSError:  # the disk that is full: what was written stays, the note may not
                        pass
                else:
                    shutil.rmtree(self.path, ignore_errors=True)
                    for tmp, _ in self._extra:
                        tmp.unlink(missing_ok=True)
        finally:
            self._unlock()
        if isinstance(exc, OSError):
            where = self._extra_options.get(Path(os.fsdecode(exc.filename))) if exc.filename is not None else None
            err = output_error(exc, where or f"{self.option} {self.out}", within=self._outputs(), folder=self.path,
                               kept=kept)
            if err is not None:
                raise err from exc


RUN_DIR_WRITES = (*RUN_FILES, "warnings.txt")
"""Files a run directory may hold that no other output may be given as (``--rrd DIR/metrics.json``)."""


def check_distinct_outputs(out_dir: Path, files: dict[str, Path | None]) -> None:
    """Refuse (ConfigError) output files that are one file (``--rrd x --junit x``: the second replaced the
    first), or a file the run directory ``out_dir`` writes itself (``--rrd DIR/metrics.json``: the recording
    replaced the summary). ``files``: option -> path (None: not given); compared as resolved paths."""
    seen: dict[Path, str] = {}
    run_dir = Path(out_dir).resolve()
    for option, path in files.items():
        if path is None:
            continue
        real = Path(path).resolve()
        if real.parent == run_dir and real.name in RUN_DIR_WRITES and not (
                option == "--rrd" and real.name == "recording.rrd"):
            raise ConfigError(f"{option} {path}: the run directory {out_dir} writes its own {real.name}; choose "
                              "another file")
        if real in seen:
            raise ConfigError(f"{option} {path}: is also the file of {seen[real]}; give each output its own file")
        seen[real] = option


def check_writable_file(path: Path, option: str, *, overwrite: bool = True) -> None:
    """Refuse (ConfigError) a file path that cannot be created or written: ``option`` names it."""
    path = Path(path)
    where = f"{option} {path}"
    if path.is_dir():
        raise ConfigError(f"{where}: is a folder, not a file")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise ConfigError(f"{where}: {parent} is a file, not a folder")
        if parent.exists():
            break
    if path.exists() and not overwrite:
        raise ConfigError(f"{where}: the file exists; pass --overwrite to replace it, or choose another path")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        probe = path.parent / f".{path.name}.probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        if path.exists():
            with open(path, "ab"):
                pass
    except OSError as e:
        raise ConfigError(f"{where}: cannot write: {e.strerror}") from None


def write_file_atomic(path: Path, text: str) -> None:
    """Write ``text`` beside ``path`` and rename it into place (a reader sees the old file or the new)."""
    path = Path(path)
    tmp = path.parent / f".{path.name}.incomplete-{os.getpid()}"
    with naming(tmp):
        tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
