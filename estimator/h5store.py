"""HDF5 conventions shared by every stage: a ``units`` attribute on every dataset and
atomic file writes (nothing half-written is ever left behind)."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import h5py
import numpy as np

from estimator.errors import InputError

QUATERNION_ORDER = "scalar-first [w, x, y, z]"


COMPRESSION = {"compression": "gzip", "compression_opts": 4, "shuffle": True}
"""The HDF5 filters of every numeric array of more than :data:`COMPRESS_MIN_BYTES`:
byte shuffle + deflate (gzip), lossless and built into every HDF5 library (h5py, h5dump,
MATLAB, netCDF-4 readers), so a reader needs nothing of ours to read the file."""
COMPRESS_MIN_BYTES = 4096
CHUNK_BYTES = 1 << 18
"""Target chunk size (256 KiB) along the first axis."""
COLUMN_CHUNK_MAX = 16
"""Arrays whose rows hold at most this many elements (a time series of vectors, quaternions
or 3×3 blocks: (N, 3), (N, 4), (N, 9)) are chunked one column at a time: each chunk one
element's time series, so the shuffle filter groups bytes of one smooth signal and deflate
finds them alike (8–16 % smaller than whole-row chunks on the truth's vectors, measured on
sts1_nominal; lossless either way). Wider rows (the (E, 9, 9) covariances) keep whole-row
chunks (per-element chunks there gain 0.3 %)."""


def storage_options(arr: np.ndarray) -> dict:
    """``create_dataset`` keywords for ``arr``: chunked and compressed (:data:`COMPRESSION`)
    when numeric and larger than :data:`COMPRESS_MIN_BYTES`, else contiguous; column chunks
    for narrow rows (:data:`COLUMN_CHUNK_MAX`), whole-row chunks otherwise."""
    if arr.dtype.kind not in "biuf" or arr.ndim == 0 or arr.nbytes <= COMPRESS_MIN_BYTES:
        return {}
    width = int(np.prod(arr.shape[1:], dtype=np.int64))
    if arr.ndim > 1 and width <= COLUMN_CHUNK_MAX:
        rows = int(min(arr.shape[0], max(1, CHUNK_BYTES // arr.itemsize)))
        return {"chunks": (rows, *(1,) * (arr.ndim - 1)), **COMPRESSION}
    row = max(1, arr.nbytes // max(1, arr.shape[0]))
    rows = int(min(arr.shape[0], max(1, CHUNK_BYTES // row)))
    return {"chunks": (rows, *arr.shape[1:]), **COMPRESSION}


def write_array(group: h5py.Group, name: str, data, units: str, **attrs) -> h5py.Dataset:
    """Write ``data`` as dataset ``name`` with its ``units`` (and any other attributes),
    chunked and compressed when large (:func:`storage_options`; read back unchanged)."""
    if name in group:
        del group[name]
    arr = np.asarray(data)
    if arr.dtype.kind == "U":
        arr = arr.astype(h5py.string_dtype())
    ds = group.create_dataset(name, data=arr, **storage_options(arr))
    ds.attrs["units"] = units
    for key, value in attrs.items():
        ds.attrs[key] = value
    return ds


def read_group(parent: h5py.Group, key: str) -> h5py.Group:
    """Group ``key`` of ``parent``; raise :class:`InputError` naming it if absent or not a group."""
    if key not in parent:
        raise InputError(f"{parent.file.filename}: missing group /{key}")
    g = parent[key]
    if not isinstance(g, h5py.Group):
        raise InputError(f"{parent.file.filename}: {g.name} is a dataset, expected a group")
    return g


def read_attr_vector(group: h5py.Group, name: str, length: int, default: float = 0.0) -> np.ndarray:
    """Attribute ``name`` of ``group`` as a finite float vector of ``length`` (``default``
    everywhere if absent); :class:`InputError` naming the file, group and attribute otherwise."""
    if name not in group.attrs:
        return np.full(length, float(default))
    where = f"{group.file.filename}: attribute {name} of {group.name}"
    try:
        value = np.asarray(group.attrs[name], dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{where} is not numeric") from None
    if value.size == 1 and length > 1:
        raise InputError(f"{where} has 1 value, expected {length}")
    if value.size != length:
        raise InputError(f"{where} has {value.size} values, expected {length}")
    if not np.isfinite(value).all():
        raise InputError(f"{where} is not finite")
    return value


def read_array(group: h5py.Group, name: str, shape_tail: tuple[int, ...] | None = None,
               dtype=float) -> np.ndarray:
    """Read dataset ``name``; raise :class:`InputError` naming it if absent or misshapen."""
    fname = group.file.filename
    if name not in group:
        raise InputError(f"{fname}: missing dataset {group.name.rstrip('/')}/{name}")
    ds = group[name]
    if not isinstance(ds, h5py.Dataset):
        raise InputError(f"{fname}: {ds.name} is a group, expected a dataset")
    try:
        arr = ds[()]
    except (OSError, RuntimeError, ValueError, TypeError) as exc:
        raise InputError(f"{fname}: dataset {ds.name} cannot be read ({exc.__class__.__name__})") from None
    try:
        if dtype is str:
            arr = np.asarray([v.decode() if isinstance(v, bytes) else str(v) for v in np.atleast_1d(arr)],
                             dtype=str)
        elif dtype is not None:
            if arr.dtype.kind not in "biuf":
                raise TypeError(arr.dtype)
            arr = np.asarray(arr, dtype=dtype)
    except (TypeError, ValueError, UnicodeDecodeError):
        raise InputError(f"{fname}: dataset {ds.name} has dtype {ds.dtype}, "
                         f"expected {getattr(dtype, '__name__', dtype)}") from None
    if shape_tail is not None and tuple(arr.shape[1:]) != tuple(shape_tail):
        raise InputError(f"{group.file.filename}: dataset {ds.name} has shape {arr.shape}, "
                         f"expected (N, {', '.join(map(str, shape_tail))})")
    return arr


def check_output(output: str | os.PathLike, inputs=(), flag: str = "-o", directory: bool = False) -> Path:
    """Refuse an output path before any work is done; return it as a :class:`Path`.

    Refused (one-line :class:`InputError` naming ``output``): the same path or the same
    file (inode) as any existing input; an existing directory (a file is expected) or an
    existing file (``directory=True``: a folder is expected); a location that cannot be
    created or written (under a file, a read-only folder, /proc …): a probe file is
    created and removed in the nearest existing folder. Missing folders are created
    later, by the writer.
    """
    out = Path(output)
    for p in inputs:
        if p is None:
            continue
        p = Path(p)
        same = out.resolve() == p.resolve()
        if not same and out.exists() and p.exists():
            with contextlib.suppress(OSError):
                same = os.path.samefile(out, p)
        if same:
            raise InputError(f"{out}: {flag} would overwrite the input {p}; choose another output")
    if directory:
        if out.exists() and not out.is_dir():
            raise InputError(f"{out}: {flag} is an existing file, expected a folder")
    elif out.is_dir():
        raise InputError(f"{out}: {flag} is a folder, expected a file name")
    folder = out if directory else out.parent
    folder = Path(os.path.abspath(folder))
    while not folder.exists():
        if folder.parent == folder:
            break
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(f"{out}: {flag} lies under {folder}, which is a file, not a folder")
    import tempfile
    try:
        fd, probe = tempfile.mkstemp(prefix=".bet-probe-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"{out}: {flag} is not writable ({folder}: {exc.strerror or exc})") from None
    return out


def _remove_stale(path: Path) -> None:
    """Remove temporary siblings ``path.<pid>.tmp`` left by a killed process (SIGKILL)."""
    import glob
    for tmp in path.parent.glob(glob.escape(path.name) + ".*.tmp"):
        pid = tmp.name[len(path.name) + 1:-len(".tmp")]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            with contextlib.suppress(OSError):
                tmp.unlink()
        except OSError:
            pass


interrupted = False
"""Set by the command line's SIGINT/SIGTERM handler: a file being written is then never
renamed into place, even if the interrupt was swallowed somewhere (a ``__del__``)."""
writing = 0
"""How many :func:`atomic_h5` writes are open. While one is, the command line's handler
only sets :data:`interrupted` (an exception raised inside h5py's own code can come out as
an unrelated TypeError); the write then ends by removing its temporary file and raising
KeyboardInterrupt itself."""


@contextlib.contextmanager
def atomic_h5(path: str | os.PathLike, mode: str = "w"):
    """Open ``path`` for writing through a temporary sibling, renamed into place on success.

    ``mode="a"`` copies an existing file first, so adding a group to it is atomic too.
    On any exception the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(path)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    if mode == "a" and path.exists():
        import shutil
        shutil.copyfile(path, tmp)
        h5mode = "a"
    else:
        h5mode = "w"
    global writing
    writing += 1
    try:
        with h5py.File(tmp, h5mode, rdcc_nbytes=0) as f:   # no chunk cache: a chunk that cannot be
            # written fails in the write itself (one error line), not in a deallocation later
            yield f
        if interrupted:
            raise KeyboardInterrupt
        os.replace(tmp, path)
    except BaseException as exc:
        _unlink_uninterrupted(tmp)
        reason = _no_room(exc)
        if reason:
            raise InputError(f"{path}: cannot write ({reason}); nothing was written") from None
        raise
    finally:
        writing -= 1
    if interrupted:                    # arrived during the rename: the file is complete
        raise KeyboardInterrupt


@contextlib.contextmanager
def interrupts_held():
    """An HDF5 write in place (an append to an open file) that a SIGINT/SIGTERM does not
    cut in two: the command line's handler only notes the signal (:data:`writing`), and
    KeyboardInterrupt is raised when the write is over."""
    global writing
    writing += 1
    try:
        yield
    finally:
        writing -= 1
    if interrupted and not writing:
        raise KeyboardInterrupt


def _no_room(exc: BaseException) -> str | None:
    """The reason when ``exc`` is a full disk, a quota or a file size limit (``ulimit -f``):
    an OSError with that errno, or h5py's RuntimeError/OSError quoting it."""
    import errno
    import re
    codes = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT}
    if isinstance(exc, OSError) and exc.errno in codes:
        return os.strerror(exc.errno)
    if isinstance(exc, (OSError, RuntimeError)):
        m = re.search(r"errno = (\d+)", str(exc))
        if m and int(m.group(1)) in codes:
            return os.strerror(int(m.group(1)))
    return None


def _unlink_uninterrupted(tmp: Path) -> None:
    """Remove ``tmp`` with SIGINT and SIGTERM held off (a second Ctrl-C must not keep it)."""
    import signal
    blocked = {signal.SIGINT, signal.SIGTERM}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
    except (AttributeError, OSError, ValueError):
        old = None
    try:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def open_h5(path: str | os.PathLike) -> h5py.File:
    """Open an existing HDF5 file read-only, with a one-line error if it is not one."""
    try:
        return h5py.File(path, "r")
    except (OSError, FileNotFoundError) as exc:
        raise InputError(f"{path}: cannot open as HDF5 ({exc.__class__.__name__})") from None
