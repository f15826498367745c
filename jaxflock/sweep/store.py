"""Results on disk: DIR/manifest.json, DIR/parts/*.parquet (one per finished chunk) and
DIR/results.parquet (all parts, consolidated, sorted by scenario_id).

Crash safety: every file is written under a temporary name in the same folder and moved into
place with ``os.replace`` (atomic on POSIX), so a killed run leaves either a whole part or none,
never half a row. The parts are the source of truth: resuming reads the scenario ids they hold
and runs only the others, so no row is lost or written twice. ``results.parquet`` is rebuilt from
the parts (also atomically) at the end of a run and from time to time during it.

One run at a time: a ``ResultStore`` holds an OS lock (``fcntl.flock``) on DIR/.lock for its
lifetime, released on close, exit or death; a second run on the same folder is refused with the
holder's pid, host and start time. Parts and the manifest are fsynced before their rename. A
part that cannot be read back (truncated, empty, not Parquet) is detected on resume, set aside
as ``parts/damaged-*`` (renamed, never deleted) and its scenarios are computed again.
"""
from __future__ import annotations

import glob
import json
import os
import socket
import sys
import time
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from jaxflock.fsio import atomic_write, atomic_write_text
from jaxflock.errors import ParameterError

__all__ = ["ResultStore", "ManifestMismatch", "FolderLocked", "lock_folder"]

MANIFEST = "manifest.json"
RESULTS = "results.parquet"
PARTS = "parts"
LOCK = ".lock"


class FolderLocked(ParameterError):
    """Another run holds the output folder (the CLI exits 2)."""


def lock_folder(out: str):
    """Take the OS lock of ``out`` (an open file object; closing it releases the lock) or raise
    FolderLocked naming the holder."""
    import fcntl

    path = os.path.join(out, LOCK)
    fh = open(path, "a+")
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.seek(0)
        holder = fh.read().strip() or "another process"
        fh.close()
        raise FolderLocked(f"{out} is in use by another run ({holder}); wait for it to finish "
                           "or use a new --out folder") from None
    fh.seek(0)
    fh.truncate()
    fh.write(f"pid {os.getpid()} on {socket.gethostname()} since "
             f"{time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}\n")
    fh.flush()
    return fh


class ManifestMismatch(ParameterError):
    """DIR holds results of another spec (the CLI exits 2)."""


#: Parquet metadata key of a part: the spec hash of the sweep that wrote it.
PART_SPEC_KEY = b"jaxflock.spec_hash"


def _atomic_write_table(path: str, df: pd.DataFrame, fsync: bool = True,
                        metadata: dict[bytes, bytes] | None = None) -> None:
    """Write under a temporary name, then ``os.replace``: a killed process leaves the old file
    or the new one, never part of one. ``fsync`` also guards against power loss."""
    def write(tmp):
        table = pa.Table.from_pandas(df, preserve_index=False)
        if metadata:
            table = table.replace_schema_metadata({**(table.schema.metadata or {}), **metadata})
        pq.write_table(table, tmp)

    atomic_write(path, write, fsync=fsync)


class ResultStore:
    """One sweep's output folder.

    Args:
      out: the folder (created if missing).
      manifest: what identifies the run (must contain ``spec_hash``); compared with an
        existing manifest on resume.
    """

    def __init__(self, out: str, manifest: dict[str, Any]):
        self.out = os.fspath(out)
        self.parts_dir = os.path.join(self.out, PARTS)
        self.results_path = os.path.join(self.out, RESULTS)
        self.manifest_path = os.path.join(self.out, MANIFEST)
        if os.path.exists(self.out) and not os.path.isdir(self.out):
            raise ParameterError(f"--out {self.out} exists and is not a folder")
        self._lock = None
        os.makedirs(self.out, exist_ok=True)
        self._lock = lock_folder(self.out)
        try:
            self._open(manifest)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Release the folder's lock (also on exit or death of the process)."""
        if getattr(self, "_lock", None) is not None:
            self._lock.close()
            self._lock = None

    def __enter__(self) -> "ResultStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # pragma: no cover - a safety net; run_sweep closes explicitly
        self.close()

    def _open(self, manifest: dict[str, Any]) -> None:
        old = self._read_manifest()
        self._had_manifest = old is not None
        if old is not None and not isinstance(old, dict):
            raise ParameterError(f"{self.manifest_path} must hold a JSON object, got "
                                 f"{type(old).__name__}; use a new --out folder")
        if old is not None and old.get("spec_hash") != manifest["spec_hash"]:
            raise ManifestMismatch(
                f"{self.out} holds results of another spec (spec_hash {old.get('spec_hash', '?')[:12]}"
                f" from {old.get('spec_source', '?')}, this spec {manifest['spec_hash'][:12]}); "
                "use a new --out folder")
        os.makedirs(self.parts_dir, exist_ok=True)
        for stale in glob.glob(os.path.join(self.parts_dir, ".tmp-*")) + \
                glob.glob(os.path.join(self.out, ".tmp-*")):
            os.remove(stale)  # a killed run's unfinished temporary: never a visible part
        if old is None:
            self.manifest = dict(manifest, runs=[])
        else:
            self.manifest = dict(old)
        self.manifest.setdefault("runs", [])

    def _read_manifest(self) -> dict | None:
        if not os.path.exists(self.manifest_path):
            return None
        try:
            with open(self.manifest_path, "rb") as fh:
                return json.loads(fh.read().decode("utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
            raise ParameterError(f"{self.manifest_path} is not valid JSON") from None
        except IsADirectoryError:
            raise ParameterError(f"{self.manifest_path} is a folder, not a file") from None

    def write_manifest(self, **update) -> None:
        self.manifest.update(update)
        atomic_write_text(self.manifest_path,
                          json.dumps(self.manifest, indent=2, sort_keys=True) + "\n")

    def start_run(self, info: dict) -> None:
        self.manifest["runs"] = list(self.manifest.get("runs", [])) + [
            dict(info, started=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))]
        self.write_manifest()

    def part_files(self) -> list[str]:
        return sorted(glob.glob(os.path.join(self.parts_dir, "part-*.parquet")))

    def completed_ids(self) -> set[int]:
        """Scenario ids already on disk. Every part is read back whole; a damaged one is set
        aside (``set_aside``) and its scenarios count as not done."""
        done: set[int] = set()
        owner: dict[int, str] = {}
        mine = str(self.manifest.get("spec_hash", ""))
        for f in self.part_files():
            try:
                table = pq.read_table(f)
                if "scenario_id" not in table.column_names or table.num_rows == 0:
                    raise ValueError("no scenario_id rows")
                ids = table.column("scenario_id").to_pylist()
            except Exception as exc:  # noqa: BLE001 - any unreadable part is damaged
                self.set_aside(f, exc)
                continue
            written_by = (table.schema.metadata or {}).get(PART_SPEC_KEY)
            if written_by is not None and written_by.decode("ascii", "replace") != mine:
                raise ManifestMismatch(
                    f"part {f} was written by another spec (spec_hash "
                    f"{written_by.decode('ascii', 'replace')[:12]}, this spec {mine[:12]}); "
                    "use a new --out folder")
            if written_by is None and not self._had_manifest:
                raise ManifestMismatch(
                    f"part {f} carries no spec hash and {self.manifest_path} is missing: "
                    "which spec wrote it cannot be told; use a new --out folder")
            for i in ids:
                i = int(i)
                if i in owner:
                    raise ParameterError(
                        f"parts {owner[i]} and {f} both hold scenario {i}; move the duplicate "
                        "out of the parts folder")
                owner[i] = f
            done.update(int(i) for i in ids)
        return done

    def set_aside(self, path: str, why: BaseException | str) -> str:
        """Rename a damaged part to parts/damaged-NAME-TIME (never deleted); one line says so."""
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
        base = os.path.basename(path)
        target = os.path.join(self.parts_dir, f"damaged-{base}-{stamp}")
        k = 1
        while os.path.exists(target):
            target = os.path.join(self.parts_dir, f"damaged-{base}-{stamp}-{k}")
            k += 1
        os.replace(path, target)
        reason = " ".join(str(why).split())[:200] or type(why).__name__
        print(f"jaxflock sweep: part {base} is damaged ({reason}); set aside as "
              f"{os.path.basename(target)}, its scenarios run again", file=sys.stderr)
        return target

    def write_part(self, df: pd.DataFrame, bucket: int) -> str:
        """Write one chunk's rows as a part (atomically). Name: bucket and first scenario id."""
        first = int(df["scenario_id"].min())
        path = os.path.join(self.parts_dir, f"part-{bucket:05d}-{first:010d}.parquet")
        if os.path.exists(path):  # cannot happen: parts hold only finished, disjoint ids
            raise RuntimeError(f"part {path} exists already")
        # fsynced before the rename: a power loss cannot leave a renamed but empty part
        _atomic_write_table(path, df, fsync=True, metadata={
            PART_SPEC_KEY: str(self.manifest.get("spec_hash", "")).encode("ascii", "replace")})
        return path

    def read_parts(self) -> pd.DataFrame:
        files = self.part_files()
        if not files:
            return pd.DataFrame()
        df = pd.concat([pq.read_table(f).to_pandas() for f in files], ignore_index=True)
        return df.sort_values("scenario_id", kind="stable").reset_index(drop=True)

    def consolidate(self) -> pd.DataFrame:
        """Rebuild results.parquet from the parts (atomically); returns the table."""
        df = self.read_parts()
        if len(df) and df["scenario_id"].duplicated().any():
            dup = int(df.loc[df["scenario_id"].duplicated(), "scenario_id"].iloc[0])
            raise ParameterError(f"two parts in {self.parts_dir} both hold scenario {dup}; move "
                                 "the duplicate out of the parts folder")
        _atomic_write_table(self.results_path, df)
        return df
