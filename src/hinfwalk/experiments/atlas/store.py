"""The atlas's Parquet files: one row per run, written as results arrive, and the summaries.

Layout of an output folder::

    runs/part-*.parquet     one row per requested case (RUN_SCHEMA); each file is written atomically
                            (temporary file + os.replace) as soon as its task finishes (the rows of
                            the task's cases: a scan, probes or basin points run together, or one case)
    max_magnitude.parquet   one row per (design, family) (MAX_SCHEMA)
    basins.parquet          one row per basin point and design
    atlas.json              spec, code version, timings, counts
    atlas.md, figures/      the report

Resume: on start, every row of ``runs/`` is read; a case whose digest is
there is not run again (its stored outcome is used). A sweep killed at any
moment loses only the runs in flight (the cases of the tasks running):
finished ones are already in a partition file, and a partition file is
either complete or absent. At the end
of a sweep the partitions are merged into one file (written first, then the
merged ones removed; a reader drops duplicate ``row_key`` rows, so a crash in
between is harmless).

Reading the rows elsewhere (pyarrow, polars or pandas; files starting with
``.`` are temporary and ignored)::

    import pyarrow.dataset as ds;  ds.dataset("out/atlas/runs").to_table()
    import polars as pl;           pl.read_parquet("out/atlas/runs/*.parquet")
    import pandas as pd;           pd.read_parquet("out/atlas/runs")
    pd.read_parquet("out/atlas/max_magnitude.parquet")
"""

from __future__ import annotations

import datetime as _dt
import itertools
import json
import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ..._io import atomic_output

__all__ = ["RUN_SCHEMA", "MAX_SCHEMA", "BASIN_SCHEMA", "RunStore", "write_table", "read_table"]

RUN_SCHEMA = pa.schema(
    [
        ("row_key", pa.string()),
        ("case_digest", pa.string()),
        ("spec", pa.string()),
        ("kind", pa.string()),  # baseline, search, probe, basin
        ("design", pa.string()),
        ("family", pa.string()),  # family name; basin name for basins; "" for baselines
        ("magnitude", pa.float64()),  # the family's unit
        ("unit", pa.string()),
        ("x", pa.string()),  # basin coordinates (JSON values)
        ("y", pa.string()),
        ("survived", pa.bool_()),
        ("status", pa.string()),
        ("steps", pa.int32()),
        ("steps_required", pa.int32()),
        ("fall_reason", pa.string()),
        ("max_poincare_deviation", pa.float64()),  # rad/s
        ("final_poincare_deviation", pa.float64()),  # rad/s
        ("time_10_steps", pa.float64()),  # s (simulated)
        ("end_time", pa.float64()),  # s (simulated)
        ("min_normal_force", pa.float64()),  # N
        ("max_friction_ratio", pa.float64()),
        ("max_torque", pa.float64()),  # N m
        ("task_time", pa.float64()),  # s (wall)
        ("synthesis_time", pa.float64()),
        ("compile_time", pa.float64()),
        ("sim_time", pa.float64()),
        ("cpu_time", pa.float64()),  # CPU s of the task (worker process + the compiler it ran)
        ("compiled", pa.bool_()),  # the task compiled new simulator code (a cache miss)
        ("batch", pa.int32()),  # runs advanced together with this one (one run_batch call); 1: a run of its own
        ("task_runs", pa.int32()),  # cases of its task (task, CPU, compile and synthesis times are shared equally)
        ("simulator_reused", pa.bool_()),  # its simulator existed before (no symbolic build, no code generation)
        ("worker", pa.string()),
        ("engine", pa.string()),  # "c" (compiled simulator code) or "vm" (CasADi virtual machine; same numbers)
        ("code_version", pa.string()),
        ("reused", pa.bool_()),  # the outcome of an earlier run with the same digest
        ("finished_at", pa.timestamp("ms", tz="UTC")),
        ("scenario", pa.string()),  # the validated scenario (JSON)
    ]
)

MAX_SCHEMA = pa.schema(
    [
        ("spec", pa.string()),
        ("design", pa.string()),
        ("design_label", pa.string()),
        ("family", pa.string()),
        ("family_label", pa.string()),
        ("unit", pa.string()),
        ("direction", pa.string()),
        ("lo", pa.float64()),
        ("hi", pa.float64()),
        ("resolution", pa.float64()),
        ("baseline_survived", pa.bool_()),
        ("max_magnitude", pa.float64()),
        ("capped", pa.bool_()),
        ("first_failure", pa.float64()),
        ("scan_points", pa.int32()),  # magnitudes of the coarse scan before the bisection (the far end included)
        ("scan_step", pa.float64()),
        (
            "survived_beyond",
            pa.list_(pa.float64()),
        ),  # scanned magnitudes beyond the first failure that were survived (not monotone)
        ("fall_reason", pa.string()),
        ("fall_steps", pa.int32()),
        ("evaluations", pa.int32()),
        ("max_poincare_deviation_at_max", pa.float64()),
        ("time_10_steps_at_max", pa.float64()),
        ("probe_magnitudes", pa.list_(pa.float64())),
        ("probe_survived", pa.list_(pa.bool_())),
        ("probe_max_poincare_deviation", pa.list_(pa.float64())),
        ("probe_time_10_steps", pa.list_(pa.float64())),
        ("paper_claim", pa.float64()),
        ("claim_met", pa.bool_()),
        ("grid", pa.string()),
        ("grid_x", pa.string()),
        ("grid_y", pa.string()),
        ("note", pa.string()),
    ]
)

BASIN_SCHEMA = pa.schema(
    [
        ("spec", pa.string()),
        ("basin", pa.string()),
        ("design", pa.string()),
        ("x_key", pa.string()),
        ("y_key", pa.string()),
        ("x", pa.float64()),
        ("y", pa.float64()),
        ("steps", pa.int32()),
        ("steps_required", pa.int32()),
        ("survived", pa.bool_()),
        ("status", pa.string()),
        ("fall_reason", pa.string()),
        ("max_poincare_deviation", pa.float64()),
    ]
)


def write_table(path: str | os.PathLike, rows: list[dict], schema: pa.Schema) -> Path:
    """Write ``rows`` (dicts with the schema's columns; missing ones are null) as one Parquet file, atomically.

    Parameters
    ----------
    path : str or path-like
        The file to write (replaced if it exists).
    rows : list of dict
        The rows; keys outside the schema are ignored.
    schema : pyarrow.Schema
        The columns and their types.

    Returns
    -------
    Path
        ``path``.
    """
    table = pa.Table.from_pylist([{c: r.get(c) for c in schema.names} for r in rows], schema=schema)
    with atomic_output(path, suffix=".parquet.tmp") as tmp:
        pq.write_table(table, tmp, compression="zstd")
    return Path(path)


def read_table(path: str | os.PathLike) -> list[dict]:
    """The rows of a Parquet file (or a folder of partitions) as dicts.

    Parameters
    ----------
    path : str or path-like
        A Parquet file or a folder of partitions.

    Returns
    -------
    list of dict
    """
    return pq.read_table(path).to_pylist()


class RunStore:
    """The ``runs/`` partitions of one output folder.

    Parameters
    ----------
    folder : path
        The atlas output folder (``runs/`` is created inside it).
    """

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)
        self.runs = self.folder / "runs"
        self.runs.mkdir(parents=True, exist_ok=True)
        self._seq = itertools.count()
        self.by_digest: dict[str, dict] = {}
        self.row_keys: set[str] = set()
        self.n_rows_loaded = 0

    def partitions(self) -> list[Path]:
        """The partition files of ``runs/`` (``part-*.parquet``, hidden temporaries excluded), sorted by name."""
        return sorted(p for p in self.runs.glob("part-*.parquet") if not p.name.startswith("."))

    def load(self) -> int:
        """Read every stored row (resume); returns how many distinct rows there are."""
        rows = self.read_rows()
        for r in rows:
            if r["status"] != "error":  # an error (e.g. a worker lost) is retried on resume, and its row replaced
                self.row_keys.add(r["row_key"])
                self.by_digest.setdefault(r["case_digest"], r)
        self.n_rows_loaded = len(rows)
        return len(rows)

    def read_rows(self) -> list[dict]:
        """Every row of ``runs/`` (duplicates by ``row_key`` dropped; unreadable partitions skipped)."""
        by_key: dict[str, dict] = {}
        for p in self.partitions():
            try:
                rows = pq.read_table(p, schema=RUN_SCHEMA).to_pylist()
            except (OSError, pa.ArrowException):
                continue  # not ours or damaged: its cases are run again
            for r in rows:
                old = by_key.get(r["row_key"])
                if old is None or (old["status"] == "error" and r["status"] != "error"):
                    by_key[r["row_key"]] = r
        return list(by_key.values())

    def append(self, rows: list[dict]) -> Path | None:
        """Write ``rows`` as a new partition (atomic) and index them.

        Rows already in the store (by ``row_key``) are skipped; rows with status ``"error"`` are written but not
        indexed (they run again on resume).

        Parameters
        ----------
        rows : list of dict
            Run rows (the columns of ``RUN_SCHEMA``); ``finished_at`` is set if missing.

        Returns
        -------
        Path or None
            The new partition, or None if every row was already stored.
        """
        rows = [r for r in rows if r["row_key"] not in self.row_keys]
        if not rows:
            return None
        now = _dt.datetime.now(_dt.timezone.utc)
        for r in rows:
            r.setdefault("finished_at", now)
        name = f"part-{now.strftime('%Y%m%dT%H%M%S%f')}-{os.getpid()}-{next(self._seq):06d}.parquet"
        path = write_table(self.runs / name, rows, RUN_SCHEMA)
        for r in rows:
            if r["status"] != "error":
                self.row_keys.add(r["row_key"])
                self.by_digest.setdefault(r["case_digest"], r)
        return path

    def compact(self) -> Path | None:
        """Merge the partitions into one file (written first, then the merged ones removed)."""
        parts = self.partitions()
        if len(parts) <= 1:
            return parts[0] if parts else None
        rows = self.read_rows()
        now = _dt.datetime.now(_dt.timezone.utc)
        path = write_table(
            self.runs / f"part-{now.strftime('%Y%m%dT%H%M%S%f')}-{os.getpid()}-merged.parquet", rows, RUN_SCHEMA
        )
        for p in parts:
            if p != path:
                try:
                    p.unlink()
                except FileNotFoundError:
                    pass
        return path


def jsonable_value(v) -> str | None:
    """Basin coordinates are stored as JSON text (they may be numbers, booleans or strings)."""
    return None if v is None else json.dumps(v)
