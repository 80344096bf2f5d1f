"""Campaign results: `results.csv` (one row per flight), the summary, the terminal table.

CSV columns: law, sample, seed, every parameter of the space (relative ones as fractions,
0.2 = +20 %), every metric column (`gcs.sweep.metrics`), wall_s (per flight; for the batched
engine the chunk's wall time divided by its flights). Floats are written at repr precision, so
the file reads back bit for bit.

Summary per law: flights, completion rate, RMS error against the truth median / p95 / max
(over all flights: a failed flight counts with its error; these are the robustness figures,
the table's and the figures' too), the same over completed flights, the RMS error against the
estimate the law saw (`err_est_rms_m`, same percentiles), and the medians of the other columns.
"""

from __future__ import annotations

import csv
import io
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from gcs.sweep.metrics import metric_columns

Row = dict[str, Any]
ERRORS_NOTE = (
    "err_truth_*: true position - reference (the robustness figures: summary percentiles, "
    "table, figures, worst flights); err_est_*: the estimate the law saw (noisy, delayed) - "
    "reference"
)
KEY_COLUMNS = ("law", "sample", "seed")


def csv_columns(param_names: Sequence[str]) -> list[str]:
    return [*KEY_COLUMNS, *param_names, *metric_columns(), "wall_s"]


def write_csv(rows: Sequence[Row], param_names: Sequence[str], path: Path) -> None:
    cols = csv_columns(param_names)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c, "")) for c in cols])


class ResultJournal:
    """`results.csv` written while the campaign runs: each chunk's rows appended (and flushed)
    as the chunk finishes, in completion order, then the whole file rewritten in (law,
    sample) order by `finish` (a temporary file renamed over it). An interrupted or killed
    campaign keeps every finished flight in a readable CSV, never a duplicate row."""

    def __init__(self, path: Path, param_names: Sequence[str]) -> None:
        self.path = path
        self.param_names = list(param_names)
        self.cols = csv_columns(param_names)
        self._fh: TextIO | None = path.open("w", newline="", encoding="utf-8")
        self._w = csv.writer(self._fh)
        self._w.writerow(self.cols)
        self._fh.flush()
        self.rows: list[Row] = []

    def add(self, rows: Sequence[Row]) -> None:
        assert self._fh is not None, "journal finished"
        for r in rows:
            self._w.writerow([_cell(r.get(c, "")) for c in self.cols])
        self._fh.flush()
        self.rows.extend(rows)

    def finish(self, laws: Sequence[str]) -> list[Row]:
        """Close, rewrite in (law, sample) order; the rows in that order."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        order = {law: i for i, law in enumerate(laws)}
        rows = sorted(self.rows, key=lambda r: (order.get(r["law"], len(order)), r["sample"]))
        tmp = self.path.with_name(self.path.name + ".tmp")
        write_csv(rows, self.param_names, tmp)
        tmp.replace(self.path)
        return rows


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else repr(v))
    return str(v)


def read_csv(path: Path) -> list[Row]:
    """Rows back from `write_csv` (numbers as float, law as str)."""
    out: list[Row] = []
    with path.open(newline="", encoding="utf-8") as fh:
        for rec in csv.DictReader(fh):
            row: Row = {}
            for k, v in rec.items():
                if k == "law":
                    row[k] = v
                elif k in ("sample", "seed"):
                    row[k] = int(v)
                else:
                    try:
                        row[k] = float(v)
                    except ValueError:
                        row[k] = v
            out.append(row)
    return out


def _stats(x: np.ndarray[Any, Any]) -> dict[str, float | None]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"median": None, "p95": None, "max": None}
    p50, p95 = np.percentile(x, [50.0, 95.0])
    return {"median": float(p50), "p95": float(p95), "max": float(np.max(x))}


def summarize(rows: Sequence[Row], laws: Sequence[str]) -> dict[str, Any]:
    """Per-law distribution figures (see the module docstring)."""
    out: dict[str, Any] = {}
    for law in laws:
        mine = [r for r in rows if r["law"] == law]
        if not mine:
            continue
        ok = np.array([r["completed"] for r in mine]) == 1.0
        rms = np.array([r["err_truth_rms_m"] for r in mine], dtype=float)
        rms_all = np.where(np.isfinite(rms), rms, np.inf)
        entry: dict[str, Any] = {
            "flights": len(mine),
            "completed": int(ok.sum()),
            "completion_rate": float(ok.mean()),
            "err_truth_rms_m": _percentiles_inf(rms_all),
            "err_truth_rms_m_completed": _stats(rms[ok]),
            "err_est_rms_m": _percentiles_inf(_finite_or_inf(mine, "err_est_rms_m")),
        }
        for col in (
            "err_truth_max_m",
            "peak_tilt_deg",
            "thrust_sat_s",
            "err_truth_final_m",
            "err_est_max_m",
            "err_est_final_m",
            "thrust_tv_per_s",
            "attitude_tv_rad_per_s",
            "high_freq_share",
            "tv_torque_per_s",
        ):
            vals = np.array([r.get(col, math.nan) for r in mine], dtype=float)
            finite = vals[np.isfinite(vals)]
            entry[f"{col}_median"] = float(np.median(finite)) if finite.size else None
        out[law] = entry
    return out


def _finite_or_inf(rows: Sequence[Row], col: str) -> np.ndarray[Any, Any]:
    v = np.array([r[col] for r in rows], dtype=float)
    return np.where(np.isfinite(v), v, np.inf)


def _percentiles_inf(x: np.ndarray[Any, Any]) -> dict[str, float | None]:
    """Median / p95 / max where a non-finite error (a diverged flight) counts as infinite."""
    if x.size == 0:
        return {"median": None, "p95": None, "max": None}
    s = np.sort(x)

    def pct(p: float) -> float | None:
        v = float(np.percentile(s, p, method="higher"))
        return v if math.isfinite(v) else None

    return {"median": pct(50.0), "p95": pct(95.0), "max": pct(100.0)}


def _cm(v: float | None) -> str:
    return "diverged" if v is None else f"{100.0 * v:.2f}"


def format_table(summary: dict[str, Any]) -> str:
    """The per-law table printed at the end (and live, while the campaign runs)."""
    head = (
        f"{'law':6s} {'flights':>7s} {'complete':>9s} {'RMS med cm':>11s} {'p95 cm':>9s} "
        f"{'max cm':>9s} {'TV thrust/s':>11s}   (RMS: true position error)"
    )
    lines = [head, "-" * len(head)]
    for law, e in summary.items():
        r = e["err_truth_rms_m"]
        tv = e["thrust_tv_per_s_median"]
        lines.append(
            f"{law:6s} {e['flights']:7d} {100 * e['completion_rate']:8.1f}% "
            f"{_cm(r['median']):>11s} {_cm(r['p95']):>9s} {_cm(r['max']):>9s} "
            f"{'-' if tv is None else f'{tv:.3f}':>11s}"
        )
    return "\n".join(lines)


class ProgressBar:
    """A progress bar with ETA and the running per-law table, on stderr (a TTY redraws it in
    place; anything else gets one line per update, at most every 2 s)."""

    def __init__(self, total: int, laws: Sequence[str], stream: TextIO | None = None) -> None:
        self.total = total
        self.laws = list(laws)
        self.stream = stream if stream is not None else sys.stderr
        self.rows: list[Row] = []
        self.t0 = time.monotonic()
        self.last = 0.0
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._lines = 0

    def __call__(self, _chunk: Any, rows: list[Row]) -> None:
        self.rows.extend(rows)
        now = time.monotonic()
        if len(self.rows) < self.total and now - self.last < (0.2 if self.tty else 2.0):
            return
        self.last = now
        self.draw(now)

    def draw(self, now: float) -> None:
        done = len(self.rows)
        el = now - self.t0
        eta = el / done * (self.total - done) if done else math.nan
        frac = done / self.total if self.total else 1.0
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        rate = 60.0 * done / el if el > 0 else 0.0
        head = f"[{bar}] {done}/{self.total} flights  {rate:.0f}/min  ETA {_hms(eta)}"
        if not self.tty:
            print(head, file=self.stream, flush=True)
            return
        text = head + "\n" + format_table(summarize(self.rows, self.laws))
        buf = io.StringIO()
        if self._lines:
            buf.write(f"\x1b[{self._lines}F\x1b[J")
        buf.write(text + "\n")
        self._lines = text.count("\n") + 1
        self.stream.write(buf.getvalue())
        self.stream.flush()


def _hms(s: float) -> str:
    if not math.isfinite(s):
        return "--:--"
    s = round(s)
    return (
        f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
    )
