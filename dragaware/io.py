"""The files of the public interface (docs/interfaces.md): KEYFRAMES.json, PLAN.json, the Crazyflie CSV, LOG.csv, SUMMARY.json.

Every write goes to a uniquely named temporary file in the target folder, is flushed to disk and
renamed into place, so a failed command never leaves a partial file; a command with several outputs
writes them through one :func:`write_files` call, which checks and writes all of them before it
renames any (a failure there writes none). A target that
exists and is not a regular file (a folder, a device, a FIFO) is refused and left untouched, and so
is a target that is one of the command's inputs. Files get the usual mode (0666 less the umask).
Reads validate and raise :class:`~dragaware.errors.InputError`.
"""

from __future__ import annotations

import contextlib
import glob
import io as _io
import json
import os
import secrets
import shutil
import stat
import tempfile
import threading
from pathlib import Path

import numpy as np

from .errors import InputError
from .keyframes import Keyframes, validate_keyframes

_UMASK_LOCK = threading.Lock()

PLAN_FORMAT = "dragaware.plan/1"
OCP_FORMAT = "dragaware.ocp/1"
LOG_COLUMNS = (
    "t,x,y,z,vx,vy,vz,qx,qy,qz,qw,wx,wy,wz,eta1,eta2,eta3,eta4,x_ref,y_ref,z_ref,vx_ref,vy_ref,vz_ref,"
    "yaw_ref,yaw,yaw_cmd,thrust_cmd,mx_cmd,my_cmd,mz_cmd,eta_cmd1,eta_cmd2,eta_cmd3,eta_cmd4"
).split(",")  # the rotor commands (rad/s, before the motors clip them) last: what calibration from a log needs


MAX_INPUT_BYTES = 64 * 2**20  # a keyframe, plan or model.json file is far smaller
NAME_MAX = 255  # bytes in one file name on the usual file systems
_TEMP_EXTRA = 24  # the temporary name's prefix and suffix around the target's name


def check_output(path, inputs=()) -> Path:
    """The target ``path`` as a Path, or one InputError: an empty name, a name ending in a separator,
    a name too long for its temporary, a folder that cannot be made or written (a missing folder is
    fine: :func:`write_files` creates it, with its parents, when it writes), an existing target that
    is not a regular file, or a target that is one of ``inputs``."""
    text = path_text(path, "output")
    if not text:
        raise InputError("the output file name is empty")
    if text.endswith(("/", os.sep)) or Path(text).name in ("", ".", ".."):
        raise InputError(f"output {text!r} names a folder; give a file name")
    path = Path(text)
    if len(os.fsencode(path.name)) + _TEMP_EXTRA > NAME_MAX:
        raise InputError(f"output file name {path.name[:40]!r}... is too long (at most {NAME_MAX - _TEMP_EXTRA} bytes)")
    writable_folder(path.parent)  # a Path's parent is never empty: '.' for a bare name
    if os.path.lexists(path):
        mode = os.stat(path).st_mode if path.exists() else os.lstat(path).st_mode
        if not stat.S_ISREG(mode):
            kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file"
            raise InputError(f"output {text!r} exists and is {kind}; it is left as it is")
        for given in inputs:
            if given is not None and os.path.exists(given) and os.path.samefile(path, given):
                raise InputError(f"output {text!r} is also an input of this command; write elsewhere")
    return path


def path_text(path, what: str) -> str:
    """A file name given as text, bytes or a path object, as text; else one InputError."""
    try:
        return os.fsdecode(os.fspath(path))
    except TypeError:
        raise InputError(f"the {what} file name must be text or a path, got {type(path).__name__}") from None


def writable_folder(folder: Path) -> Path:
    """``folder`` if it is, or can be made as, a writable folder (its nearest existing ancestor a
    writable folder); else one InputError. Nothing is created here."""
    existing = folder
    while not os.path.lexists(existing) and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"output folder {str(folder)!r} cannot be made: {str(existing)!r} is not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"cannot write to output folder {str(existing)!r} (permission denied or read-only)")
    return folder


def make_folder(folder: Path) -> None:
    """Create ``folder`` and its parents where missing (a no-op for an existing one)."""
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot make output folder {str(folder)!r}: {exc.strerror or exc}") from None


def _umask() -> int:
    """The process's umask. Linux reports it in /proc (read, not set: threads writing files at the same
    moment never see a umask of 0); elsewhere it is set and restored under a lock."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _UMASK_LOCK:
        mask = os.umask(0)
        os.umask(mask)
    return mask


def write_files(outputs, inputs=()) -> list[Path]:
    """Write every (path, content) of ``outputs`` (content: text, written as UTF-8, or bytes): all
    targets are checked (:func:`check_output`), all written to temporaries beside them and flushed to
    disk, then renamed into place one by one. A failure before the renames writes none; a rename
    that fails (rare: each is within one folder) leaves those before it done, and the error says so."""
    targets = [check_output(path, inputs) for path, _ in outputs]
    inputs = [path_text(p, "input") for p in inputs if p is not None]
    if len({os.path.abspath(t) for t in targets}) < len(targets):
        raise InputError("two outputs of this command name the same file")
    temps, replaced, current = [], [], targets[0]
    mode = 0o666 & ~_umask()
    for target in targets:
        make_folder(target.parent)
    try:
        for target, (_, content) in zip(targets, outputs):
            current = target
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
            temps.append(tmp)
            with os.fdopen(fd, "wb") as f:
                f.write(content.encode("utf-8") if isinstance(content, str) else content)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, mode)
        with _folders_locked({t.parent for t in targets}):
            for target, tmp in zip(targets, temps):
                current = target
                os.replace(tmp, target)
                replaced.append(target)
    except OSError as exc:
        done = f" ({', '.join(repr(str(t)) for t in replaced)} already written)" if replaced else ""
        raise InputError(f"cannot write {str(current)!r}: {exc.strerror or exc}{done}") from None
    finally:
        for tmp in temps:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return targets


FOLDER_TEMP_TAG = ".dragaware-partial-"  # in the name of a folder being written: no user file has it


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):  # another user's process, or no such pid
        return True
    return True


def check_output_folder(out) -> Path:
    """``out`` as a Path if a folder can be written there by :func:`writing_folder`: absent or an
    empty folder (not a symbolic link), with a name short enough for its temporary; else one InputError."""
    text = path_text(out, "output folder")
    if not text:
        raise InputError("the output folder name is empty")
    out = Path(text)
    if out.name in ("", ".", ".."):
        raise InputError(f"output folder {text!r} must name a new folder")
    if len(os.fsencode(out.name)) + len(FOLDER_TEMP_TAG) + 40 > NAME_MAX:
        raise InputError(f"output folder name {out.name[:40]!r}... is too long "
                         f"(at most {NAME_MAX - len(FOLDER_TEMP_TAG) - 40} bytes)")
    if out.is_symlink():
        raise InputError(f"output folder {text!r} is a symbolic link; give the folder itself")
    if os.path.lexists(out) and not out.is_dir():
        raise InputError(f"output folder {text!r} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        raise InputError(f"output folder {text!r} exists and is not empty")
    writable_folder(out.parent)
    return out


@contextlib.contextmanager
def writing_folder(out):
    """Write a folder whole or not at all: yields a temporary folder beside ``out`` (checked by
    :func:`check_output_folder`), named ``.NAME.dragaware-partial-PID-RANDOM`` so that no user file
    matches it, which becomes ``out`` by one rename when the block ends without an error (mode 0777
    less the umask) and is removed when it fails. Temporaries of processes that are gone (killed
    mid-write) are removed first; those of running processes are left alone."""
    out = check_output_folder(out)
    make_folder(out.parent)
    stem = f".{out.name}{FOLDER_TEMP_TAG}"
    for stale in out.parent.glob(glob.escape(stem) + "*"):  # a name like a[1] matches itself only
        pid = stale.name[len(stem):].split("-")[0]
        if pid.isascii() and pid.isdigit() and stale.is_dir() and not stale.is_symlink() and not _process_alive(int(pid)):
            shutil.rmtree(stale, ignore_errors=True)
    tmp = out.parent / f"{stem}{os.getpid()}-{secrets.token_hex(6)}"
    try:
        tmp.mkdir(mode=0o700)
    except OSError as exc:
        raise InputError(f"cannot make a folder in {str(out.parent)!r}: {exc.strerror or exc}") from None
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())
        try:
            os.rename(tmp, out)  # over an absent or empty folder only: atomic
        except OSError as exc:
            if os.path.lexists(out):
                raise InputError(f"output folder {str(out)!r} was written by another process meanwhile; "
                                 "this result is discarded") from None
            raise InputError(f"cannot write output folder {str(out)!r}: {exc.strerror or exc}") from None
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def _folders_locked(folders):
    """Hold an flock on each folder (in a fixed order) for the block: two processes writing the same
    several outputs rename them one whole set after the other, never interleaved (the kernel drops
    the locks when a process dies). A folder that cannot be locked is renamed into unlocked."""
    import fcntl

    fds = []
    try:
        for folder in sorted({os.path.realpath(f) for f in folders}):
            try:
                fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
            except OSError:
                continue
            fds.append(fd)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
            except OSError:  # a file system without flock
                pass
        yield
    finally:
        for fd in fds:
            os.close(fd)


def save_figure(fig, path, **savefig_kwargs) -> Path:
    """Save a matplotlib figure (the format from the target's suffix, default PNG) as
    :func:`write_files` writes, so an interrupted run never leaves half a picture. A PNG records
    the size of its smallest text (:func:`dragaware.plotstyle.png_metadata`)."""
    buf = _io.BytesIO()
    fmt = (Path(path).suffix or ".png")[1:]
    if fmt == "png":
        from .plotstyle import png_metadata

        savefig_kwargs["metadata"] = {**png_metadata(fig), **savefig_kwargs.get("metadata", {})}
    fig.savefig(buf, format=fmt, **savefig_kwargs)
    return write_files([(path, buf.getvalue())])[0]


def write_atomic(path: str | os.PathLike, text: str, inputs=()) -> Path:
    """Write text to path through a flushed temporary file in the same folder and a rename."""
    return write_files([(path, text)], inputs)[0]


def json_text(obj) -> str:
    """The JSON text of obj (indented); a non-finite number is an InputError, never invalid JSON."""
    try:
        return json.dumps(obj, indent=2, allow_nan=False) + "\n"
    except ValueError:
        raise InputError("the result holds a non-finite number (an input far out of range?); nothing written") from None


def write_json(path, obj, inputs=()) -> Path:
    return write_atomic(path, json_text(obj), inputs)


def read_bytes(path, what: str, limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them; else one InputError. The
    file is opened without blocking and checked before it is read: a FIFO would block forever, a
    device such as /dev/zero never end."""
    path = path_text(path, what)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise InputError(f"{what} file {str(path)!r} not found") from None
    except (OSError, TypeError, ValueError) as exc:
        raise InputError(f"cannot read {what} file {str(path)!r}: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise InputError(f"{what} file {str(path)!r} is {kind}")
        if info.st_size > limit:
            raise InputError(f"{what} file {str(path)!r} is larger than {_size(limit)}")
        chunks, total = [], 0
        while True:
            chunk = os.read(fd, min(1 << 24, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > limit:  # it grew while being read
                raise InputError(f"{what} file {str(path)!r} is larger than {_size(limit)}")
        return b"".join(chunks)
    except OSError as exc:
        raise InputError(f"cannot read {what} file {str(path)!r}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)


def _size(n: int) -> str:
    return f"{n // 2**20} MiB" if n >= 2**20 else f"{n} bytes"


def parse_json(raw: bytes, path, what: str):
    """The JSON value in ``raw`` (read from ``path``), or one InputError; NaN and Infinity are read
    as NaN, which every reader's own checks then refuse."""
    try:
        return json.loads(raw.decode("utf-8"), parse_constant=lambda c: float("nan"))
    except UnicodeDecodeError:
        raise InputError(f"{what} file {str(path)!r} is not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{what} file {str(path)!r} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:
        raise InputError(f"{what} file {str(path)!r} is nested too deeply to be a {what} file") from None
    except ValueError as exc:  # e.g. an integer literal with more digits than Python converts
        raise InputError(f"{what} file {str(path)!r} is not usable JSON ({exc})") from None


def read_json(path, what: str) -> dict:
    """A JSON object from the regular file ``path`` (at most MAX_INPUT_BYTES), or one clear InputError."""
    obj = parse_json(read_bytes(path, what), path, what)
    if not isinstance(obj, dict):
        raise InputError(f"{what} file {str(path)!r} must hold a JSON object")
    return obj


def read_keyframes(path) -> Keyframes:
    """KEYFRAMES.json: ``{"points": [[x, y, z], ...], "yaw": [...], "v_avg": 2.0}`` (yaw, v_avg optional)."""
    obj = read_json(path, "keyframes")
    if "points" not in obj:
        raise InputError(f"keyframes file {str(path)!r} has no 'points'")
    unknown = set(obj) - {"points", "yaw", "v_avg"}
    if unknown:
        raise InputError(f"keyframes file {str(path)!r} has unknown keys: {', '.join(sorted(unknown))}")
    return validate_keyframes(obj["points"], obj.get("yaw"), obj.get("v_avg", 2.0))


def segments_json(durations, coefficients) -> list:
    """PLAN.json ``segments``: per segment its duration (s) and ascending-power coefficient lists."""
    return [
        {"duration": float(d), **{v: np.asarray(seg[i]).tolist() for i, v in enumerate(("x", "y", "z", "yaw"))}}
        for d, seg in zip(durations, coefficients)
    ]


def crazyflie_csv(durations: np.ndarray, coefficients: np.ndarray) -> str:
    """The Crazyflie's piecewise-polynomial CSV: Duration, then x^0..x^n, y^.., z^.., yaw^.. per segment."""
    n = coefficients.shape[-1]
    header = ["Duration"] + [f"{v}^{k}" for v in ("x", "y", "z", "yaw") for k in range(n)]
    buf = _io.StringIO()
    buf.write(",".join(header) + "\n")
    for d, seg in zip(durations, coefficients):
        buf.write(",".join(repr(float(v)) for v in [d, *seg.ravel()]) + "\n")
    return buf.getvalue()


def csv_text(columns, rows: np.ndarray) -> str:
    buf = _io.StringIO()
    buf.write(",".join(columns) + "\n")
    np.savetxt(buf, rows, delimiter=",", fmt="%.10g")
    return buf.getvalue()
