"""Dataset folders: shards of labelled flights and the manifest that describes them.

Folder layout::

    manifest.json        format, the full configuration, counts, and every finished shard's sha256
    shard_00000.npy      one structured NumPy array per shard (fields: see collect.shard_dtype)
    stats.json           crash and saturation fractions, label quantiles (written at the end)
    labels_hist.png      histogram of log10 labels per rho_bar

Shards are plain ``.npy`` files (read with ``allow_pickle=False``: loading never executes code),
written to a temporary name and renamed. ``.npy`` bytes depend only on the array, so the same
configuration gives byte-identical shards. The manifest is rewritten (atomically) after every
finished shard; it holds nothing that depends on time or machine.
"""

from __future__ import annotations

import contextlib
import hashlib
import io as _io
import os
import socket
import stat
import time
from pathlib import Path

import numpy as np

from ..errors import InputError, is_seed
from ..io import parse_json, read_bytes, save_figure, write_files, write_json

MANIFEST = "manifest.json"
SHARD_HEADER_BYTES = 1 << 16  # a .npy header (the record layout) is far smaller


def shard_name(index: int) -> str:
    return f"shard_{index:05d}.npy"


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_shard(folder: Path, index: int, records: np.ndarray) -> str:
    """Write one shard atomically; returns its sha256."""
    buf = _io.BytesIO()
    np.save(buf, records, allow_pickle=False)
    data = buf.getvalue()
    write_files([(folder / shard_name(index), data)])  # on disk before the manifest names it
    return hashlib.sha256(data).hexdigest()


def read_manifest(folder: Path) -> dict | None:
    """The folder's manifest, or None where it has none; one InputError where it is not a regular
    file, too large, not JSON, or its shard list is malformed (:func:`check_manifest`)."""
    path = Path(folder) / MANIFEST
    if not os.path.lexists(path):
        return None
    obj = parse_json(read_bytes(path, "dataset manifest"), path, "dataset manifest")
    if not isinstance(obj, dict) or not isinstance(obj.get("configuration"), dict):
        raise InputError(f"{path} is not a dragaware dataset manifest")
    check_manifest(obj, path)
    return obj


def check_manifest(obj: dict, path) -> None:
    """Refuse (InputError) a manifest whose shard list does not add up: every entry an object with a
    ``file`` named for its ``index`` (unique, below the shard count), a positive ``n`` and a sha256;
    the counts the sum of the entries; ``complete`` true exactly when every shard is listed, and the
    flights then the configuration's ``n``."""
    bad = f"{path} is malformed"
    shards, counts, cfg = obj.get("shards"), obj.get("counts"), obj["configuration"]
    if not isinstance(shards, list) or not isinstance(counts, dict):
        raise InputError(f"{bad}: it needs a 'shards' list and a 'counts' object")
    n_shards, n_total = counts.get("shards"), cfg.get("n")
    if not (is_seed(n_shards) and n_shards >= 1 and is_seed(n_total) and n_total >= 1):
        raise InputError(f"{bad}: its shard count and flight count must be positive integers")
    seen = set()
    for entry in shards:
        if not (isinstance(entry, dict) and is_seed(entry.get("index")) and is_seed(entry.get("n"))
                and isinstance(entry.get("sha256"), str) and isinstance(entry.get("file"), str)):
            raise InputError(f"{bad}: each shard entry needs an integer index and n, a file name and a sha256")
        i = entry["index"]
        if i >= n_shards or i in seen or entry["file"] != shard_name(i) or entry["n"] < 1:
            raise InputError(f"{bad}: shard entry {i} (file {entry['file'][:40]!r}, n {entry['n']}) is out of place")
        seen.add(i)
    flights = sum(e["n"] for e in shards)
    if counts.get("shards_done") != len(shards) or counts.get("flights_done") != flights or flights > n_total:
        raise InputError(f"{bad}: its counts do not match its shard list")
    if obj.get("complete") is not (len(shards) == n_shards) or (obj["complete"] and flights != n_total):
        raise InputError(f"{bad}: 'complete' does not match its shard list ({len(shards)} of {n_shards} shards, "
                         f"{flights} of {n_total} flights)")


def manifest(config_dict: dict, shards: dict[int, dict], n_shards: int) -> dict:
    """The manifest for the finished shards ``{index: {"file", "sha256", "n"}}``."""
    done = [shards[i] | {"index": i} for i in sorted(shards)]
    return {
        "format": config_dict["format"],
        "configuration": config_dict,
        "counts": {"flights": config_dict["n"], "shards": n_shards, "shards_done": len(done),
                   "flights_done": int(sum(s["n"] for s in done))},
        "complete": len(done) == n_shards,
        "shards": done,
    }


def write_manifest(folder: Path, obj: dict) -> None:
    write_json(Path(folder) / MANIFEST, obj)


def verified_shards(folder: Path, existing: dict) -> dict[int, dict]:
    """Shards listed in a manifest whose file is a regular file with the recorded sha256."""
    good = {}
    for entry in existing.get("shards", []):
        path = Path(folder) / entry["file"]
        if path.is_file() and not path.is_symlink() and sha256_file(path) == entry["sha256"]:
            good[int(entry["index"])] = {k: entry[k] for k in ("file", "sha256", "n")}
    return good


LOCK = ".collect.lock"


@contextlib.contextmanager
def exclusive(folder: Path):
    """Hold the folder's collect lock (an flock on ``.collect.lock``, released by the kernel when the
    process ends, even by kill -9) for the block; a second collect into the folder is refused at once,
    naming the process that holds it (written into the lock file, emptied on release)."""
    import fcntl

    path = Path(folder) / LOCK
    try:  # never through a symbolic link (a planted link would have its target truncated)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        raise InputError(f"cannot open the collect lock {str(path)!r} ({exc.strerror or exc}); "
                         "it must be a regular file or absent") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_nlink != 1:  # a hard link: another file's bytes
            raise InputError(f"the collect lock {str(path)!r} is not a regular file of its own; remove it or use another folder")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "another process"
            raise InputError(f"{str(folder)!r} is being collected into by {holder}; wait for it or use another folder") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"process {os.getpid()} on {socket.gethostname()}, since {time.strftime('%Y-%m-%d %H:%M:%S')}".encode(), 0)
        try:
            yield
        finally:
            os.ftruncate(fd, 0)  # a finished folder holds the same bytes whoever collected it
    finally:
        os.close(fd)  # closing releases the lock


def remove_stale_temporaries(folder: Path) -> None:
    """Remove what an interrupted run left half-written: shard and manifest temporaries (a kill
    while the manifest is rewritten leaves ``.manifest.json.*.tmp``)."""
    for pattern in (".shard_*.npy.*.tmp", f".{MANIFEST}.*.tmp"):
        for tmp in Path(folder).glob(pattern):
            tmp.unlink(missing_ok=True)


def record_dtype(configuration: dict) -> np.dtype:
    """One record per flight, as a manifest's configuration (``CollectConfig.to_dict()``) implies:
    the layout the collector writes and the reader expects (see :class:`Dataset`)."""
    try:
        m, nc = int(configuration["segments"]), int(configuration["degree"]) + 1
        n_rho = len(configuration["rho_bars"])
    except (KeyError, TypeError, ValueError):
        raise InputError("the dataset manifest's configuration is malformed") from None
    fields = [("index", "<i8"), ("vector", "<f8", (4 * m * nc,)), ("durations", "<f8", (m,)), ("keyframes", "<f8", (m + 1, 4)),
              ("labels", "<f8", (n_rho,)), ("position_error", "<f8"), ("saturated_fraction", "<f8"), ("crashed", "?")]
    if "references" in configuration:
        fields.append(("reference", "i1"))
    if "gradients" in configuration:
        fields.append(("gradients", "<f8", (n_rho, 4 * m * nc)))
    return np.dtype(fields)


class Dataset:
    """A collected dataset, read without executing code.

    Attributes (n flights): ``vectors`` (n, 4 m (deg+1)) decision vectors ordered as
    ``Plan.vector()``; ``durations`` (n, m) s; ``keyframes`` (n, m+1, 4) x, y, z (m), yaw (rad);
    ``labels`` (n, len(rho_bars)); ``position_error`` (n,) m^2 s; ``saturated_fraction`` (n,);
    ``crashed`` (n,) bool; ``index`` (n,) flight indices; ``gradients`` (n, len(rho_bars), n_c) each
    label's gradient projected onto the null space of A c = b, or None where not collected.
    ``configuration`` is the manifest's.
    """

    def __init__(self, path, verify: bool = True):
        self.path = Path(path)
        m = read_manifest(self.path)
        if m is None:
            raise InputError(f"{str(self.path)!r} holds no dataset ({MANIFEST} not found)")
        if not m.get("complete"):
            c = m.get("counts", {})
            raise InputError(f"dataset {str(self.path)!r} is incomplete ({c.get('shards_done')} of {c.get('shards')} shards); rerun the same collect command")
        self.manifest = m
        self.configuration = m["configuration"]
        parts = []
        expected = record_dtype(self.configuration)
        for entry in m["shards"]:
            p = self.path / entry["file"]
            if not os.path.lexists(p):
                raise InputError(f"dataset shard {entry['file']} is missing")
            raw = read_bytes(p, "dataset shard", SHARD_HEADER_BYTES + entry["n"] * expected.itemsize)
            if verify and hashlib.sha256(raw).hexdigest() != entry["sha256"]:
                raise InputError(f"dataset shard {entry['file']} does not match its sha256 in the manifest")
            try:
                part = np.load(_io.BytesIO(raw), allow_pickle=False)
            except (ValueError, OSError, EOFError) as exc:
                raise InputError(f"cannot read dataset shard {entry['file']}: {exc}") from None
            if part.dtype != expected or part.shape != (entry["n"],):
                raise InputError(f"dataset shard {entry['file']} holds records of another layout or number "
                                 "than its manifest describes")
            parts.append(part)
        data = np.concatenate(parts)
        field = lambda name: np.ascontiguousarray(data[name])  # noqa: E731  (plain arrays, not record views)
        self.index = field("index")
        self.vectors = field("vector")
        self.durations = field("durations")
        self.keyframes = field("keyframes")
        self.labels = field("labels")
        self.position_error = field("position_error")
        self.saturated_fraction = field("saturated_fraction")
        self.crashed = field("crashed")
        self.rho_bars = tuple(self.configuration["rho_bars"])
        self.gradients = field("gradients") if "gradients" in data.dtype.names else None
        numbers = [self.vectors, self.durations, self.keyframes, self.labels, self.position_error, self.saturated_fraction]
        if not all(np.isfinite(a).all() for a in numbers + ([self.gradients] if self.gradients is not None else [])):
            raise InputError(f"dataset {str(self.path)!r} holds a non-finite number (collect never writes one)")
        if (self.labels < 0).any() or (self.position_error < 0).any() or not (self.durations > 0).all():
            raise InputError(f"dataset {str(self.path)!r} holds a negative label or a non-positive duration")

    def __len__(self) -> int:
        return len(self.index)

    @property
    def sha256(self) -> str:
        """Digest of the dataset: sha256 over its shards' digests, in order."""
        return hashlib.sha256("".join(s["sha256"] for s in self.manifest["shards"]).encode()).hexdigest()

    def cost(self, rho_bar: float) -> np.ndarray:
        """Labels cost(rho_bar), (n,)."""
        return self.labels[:, self._rho(rho_bar)]

    def cost_gradient(self, rho_bar: float) -> np.ndarray:
        """(n, n_c) the gradients of cost(rho_bar) projected onto null(A); an error where not collected."""
        if self.gradients is None:
            raise InputError(f"dataset {str(self.path)!r} holds no gradients (collect with --gradients)")
        return self.gradients[:, self._rho(rho_bar)]

    def _rho(self, rho_bar: float) -> int:
        from ..sim.rollout import rho_index

        try:
            return rho_index(self.rho_bars, rho_bar)
        except ValueError as exc:
            raise InputError(str(exc)) from None


def statistics(ds: Dataset) -> dict:
    """Crash and saturation fractions and label quantiles per rho_bar."""
    q = [0.0, 0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99, 1.0]
    return {
        "flights": len(ds),
        "crashed_fraction": float(ds.crashed.mean()),
        "saturating_flights_fraction": float((ds.saturated_fraction > 0).mean()),
        "saturated_samples_fraction_mean": float(ds.saturated_fraction.mean()),
        "quantile_levels": q,
        "label_quantiles": {f"{r:g}": np.quantile(ds.cost(r), q).tolist() for r in ds.rho_bars},
        "position_error_quantiles": np.quantile(ds.position_error, q).tolist(),
    }


def write_report(ds: Dataset) -> dict:
    """stats.json and labels_hist.png in the dataset folder."""
    # a Figure of its own, not pyplot's: a library call must not switch the caller's backend (in a
    # notebook that would hide every later figure)
    from matplotlib.figure import Figure

    stats = statistics(ds)
    write_json(ds.path / "stats.json", stats)
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    for r in ds.rho_bars:
        ax.hist(np.log10(np.maximum(ds.cost(r), 1e-12)), bins=80, histtype="step", label=f"rho_bar = {r:g}")
    ax.set_xlabel("log10 cost(rho_bar)")
    ax.set_ylabel("flights")
    ax.set_title(f"{len(ds)} flights, {stats['crashed_fraction']:.2%} crashed, "
                 f"{stats['saturating_flights_fraction']:.1%} saturating")
    ax.legend()
    save_figure(fig, ds.path / "labels_hist.png", dpi=110, bbox_inches="tight")
    return stats

