"""Result files of a sweep, all written into a staging folder that replaces
``results/<name>/`` as a whole (``io.ResultDir``; ``RESULT_FILES`` says which entries
of an existing folder belong to the results, the others are carried over).

- ``table.csv``: one row per scenario, columns ``sweep.TABLE_COLUMNS``.
- ``table.md`` (also printed) and ``table.tex``: the paper's Table 1 layout plus mean
  powers, the predicted ratio and the refined spring.
- ``logs/<label>_{baseline,spring,refined}.csv``: the 100 Hz logs
  (``experiment.LOG_COLUMNS``), readable by ``aspring fit``; ``logs/<label>_*.json``
  beside each holds its summary and conventions.
- ``fig_torque_angle.png`` (the paper's Fig. 2: knee torque against knee angle with
  and without the spring), ``fig_torque_cycle.png`` (torque over one cycle),
  ``fig_energy.png`` (energy bars).
- ``metadata.json``: config and its hash, package versions, git commit, model hash,
  conventions, timing.
"""

from __future__ import annotations

import io
import json
import math
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np

from adaptive_spring import plots
from adaptive_spring.config import SweepConfig
from adaptive_spring.errors import AspringError, InputError, clip
from adaptive_spring.experiment import LOG_COLUMNS, RunResult, conventions
from adaptive_spring.io import atomic_write, read_text
from adaptive_spring.model import model_hash, model_path
from adaptive_spring.plotworker import PlotWorker
from adaptive_spring.sweep import TABLE_COLUMNS, ScenarioOutcome

CHECK_COLUMNS = ("ratio", "k", "alpha0")
KEY_COLUMNS = ("m", "T", "A", "h0")
RESULT_FILES = ("table.csv", "table.md", "table.tex", "metadata.json", "logs")


def is_result_file(name: str) -> bool:
    """Whether an entry of a results folder is a sweep's own (replaced by the next sweep);
    other entries, such as a committed ``reference.csv``, are kept."""
    return name in RESULT_FILES or (name.startswith("fig_") and name.endswith(".png"))


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(float(v))
    return str(v)


def table_csv(rows: list[dict]) -> str:
    lines = [",".join(TABLE_COLUMNS)]
    for r in rows:
        lines.append(",".join(_csv_cell(_fmt(r[c])) for c in TABLE_COLUMNS))
    return "\n".join(lines) + "\n"


def _csv_cell(s: str) -> str:
    return '"' + s.replace('"', '""') + '"' if ("," in s or '"' in s) else s


def _pct(v: float, digits: int = 3) -> str:
    return "-" if math.isnan(v) else f"{100 * v:.{digits}f}%"


def _num(v: float, digits: int) -> str:
    return "-" if isinstance(v, float) and math.isnan(v) else f"{v:.{digits}f}"


MD_HEADER = (
    "| scenario | m (kg) | T (s) | A (m) | h0 (m) | E0 (J) | Ea (J) | k* (N·m/rad) | alpha0* (rad) "
    "| Ea/E0 | pred. | P0 (W) | Pa (W) | k refined | alpha0 refined | Ea/E0 refined | status |"
)


def table_md(rows: list[dict]) -> str:
    out = [MD_HEADER, "|" + "|".join("---" for _ in range(MD_HEADER.count("|") - 1)) + "|"]
    for r in rows:
        out.append(
            f"| {r['label']} | {r['m']:g} | {r['T']:g} | {r['A']:g} | {r['h0']:g} "
            f"| {_num(r['E0'], 1)} | {_num(r['Ea'], 2)} | {_num(r['k'], 3)} "
            f"| {_num(r['alpha0'], 3)} | {_pct(r['ratio'])} | {_pct(r['ratio_pred'])} "
            f"| {_num(r['P0'], 2)} | {_num(r['Pa'], 3)} | {_num(r['k_refined'], 3)} "
            f"| {_num(r['alpha0_refined'], 3)} | {_pct(r['ratio_refined'])} | {r['status']} |"
        )
    return "\n".join(out) + "\n"


def table_tex(rows: list[dict], *, caption: str) -> str:
    out = [
        r"\begin{table}[hbt]",
        r"\centering",
        r"\begin{tabular}{|c|c|c|c|c|c|c|c|c|c|}",
        r"\hline",
        r"$m$ & $T$ & $A$ & $h_0$ & $E_0$ & $E_a$ & $\mu^*$ & $\alpha_0^*$ & $E_a/E_0$ "
        r"& pred. \\",
        r"\hline",
    ]
    for r in rows:
        out.append(
            f"{r['m']:g} & {r['T']:g} & {r['A']:g} & {r['h0']:g} & {_num(r['E0'], 1)} & "
            f"{_num(r['Ea'], 2)} & {_num(r['k'], 2)} & {_num(r['alpha0'], 2)} & "
            f"{_pct(r['ratio'], 2)} & {_pct(r['ratio_pred'], 2)} \\\\".replace("%", r"\%")
        )
        out.append(r"\hline")
    out += [r"\end{tabular}", rf"\caption{{{caption}}}", r"\end{table}"]
    return "\n".join(out) + "\n"


def log_csv(run: RunResult) -> str:
    buf = io.StringIO()
    data = np.column_stack([run.log[c] for c in LOG_COLUMNS])
    np.savetxt(buf, data, delimiter=",", fmt="%.10g", header=",".join(LOG_COLUMNS), comments="")
    return buf.getvalue()


def write_run(run: RunResult, path: Path) -> None:
    """Write a run's log CSV and its JSON summary beside it (``.json``)."""
    atomic_write(path, log_csv(run))
    atomic_write(path.with_suffix(".json"), json.dumps(run.summary(), indent=2) + "\n")


def git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
            cwd=Path(__file__).resolve().parent,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("aspring", "mujoco", "numpy", "pydantic", "typer", "pyyaml",
                "matplotlib", "pymavlink"):  # fmt: skip
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def metadata(cfg: SweepConfig, outcomes: list[ScenarioOutcome], *, wall_s: float) -> dict:
    first = outcomes[0].baseline.scenario
    return {
        "name": cfg.name,
        "config_file": cfg.source,
        "config": cfg.raw,
        "config_sha256": cfg.hash,
        "versions": versions(),
        "git_commit": git_commit(),
        "model_file": str(model_path()),
        "model_sha256": model_hash(),
        "conventions": conventions(first),
        "scenarios": [
            {
                "label": o.label,
                **o.baseline.scenario.to_dict(),
                "warmup_s": o.baseline.scenario.warmup,
            }
            for o in outcomes
        ],
        "refine": cfg.refine,
        "wall_s": wall_s,
        "command": sys.argv,
    }


def write_results(
    cfg: SweepConfig, outcomes: list[ScenarioOutcome], out_dir: Path, *, wall_s: float,
    plotter: PlotWorker | None = None,
) -> list[Path]:  # fmt: skip
    """Write every result file into ``out_dir`` (a ``ResultDir`` staging folder, in the
    CLI); returns their paths. ``plotter`` (a started ``PlotWorker``) draws the PNGs
    while this process writes the rest."""
    out_dir = Path(out_dir)
    rows = [o.row for o in outcomes]
    written = []
    logs = out_dir / "logs"
    for o in outcomes:
        for kind in ("baseline", "spring", "refined"):
            run = o.baseline if kind == "baseline" else getattr(o, kind)
            if run is not None:
                path = logs / f"{o.label}_{kind}.csv"
                write_run(run, path)
                written.append(path)
    figures = []
    if plotter is not None:
        figures = [out_dir / f for f in plots.FIGURE_FILES if f in plotter.names]
        rest = tuple(f for f in plots.FIGURE_FILES if f not in plotter.names)
        figures += plots.submit(plotter, outcomes, out_dir, figures=rest)
    caption = (
        f"aspring sweep {cfg.name}: Joule energy (K = {outcomes[0].baseline.scenario.K}) over "
        "whole cycles of a 10 s log at 100 Hz, MuJoCo twin."
    )
    for name, text in (
        ("table.md", table_md(rows)),
        ("table.tex", table_tex(rows, caption=caption)),
        ("metadata.json", json.dumps(metadata(cfg, outcomes, wall_s=wall_s), indent=2) + "\n"),
        ("table.csv", table_csv(rows)),
    ):
        if name == "table.csv" and plotter is not None:
            try:
                plotter.wait()
            except RuntimeError as e:
                raise AspringError(str(e)) from None
            written += figures
        atomic_write(out_dir / name, text)
        written.append(out_dir / name)
    return written


# -- regression check -----------------------------------------------------------------
def read_table(path: Path) -> list[dict]:
    """Read a ``--check`` reference (a table.csv) and check it before any simulation.

    Raises InputError with one line naming the file and the line: not a regular UTF-8
    text file of bounded size, not valid CSV (an unterminated quote, an oversized
    field), no data rows, a missing column, a row with the wrong number of fields, or
    a scenario or checked value that is not a number.
    """
    import csv

    text = read_text(path, what="reference table")
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    lines: list[tuple[int, list[str]]] = []
    try:
        for fields in reader:
            if fields:
                lines.append((reader.line_num, fields))
    except csv.Error as e:
        raise InputError(f"{path}: line {reader.line_num}: not valid CSV: {e}") from None
    if len(lines) < 2:
        raise InputError(f"{path}: reference table has no data rows")
    header = lines[0][1]
    missing = [c for c in (*KEY_COLUMNS, *CHECK_COLUMNS) if c not in header]
    if missing:
        raise InputError(f"{path}: reference lacks column(s) {', '.join(missing)}")
    rows = []
    for num, fields in lines[1:]:
        if len(fields) != len(header):
            raise InputError(
                f"{path}: line {num}: {len(fields)} field(s), the header has {len(header)}"
            )
        row = dict(zip(header, fields, strict=True))
        for c in (*KEY_COLUMNS, *CHECK_COLUMNS):
            try:
                float(row[c])
            except ValueError:
                msg = f"{path}: line {num}: {c} is not a number: {clip(row[c])}"
                raise InputError(msg) from None
        rows.append(row)
    return rows


def _key(r: dict) -> tuple:
    return tuple(round(float(r[c]), 9) for c in KEY_COLUMNS)


def check(rows: list[dict], reference: list[dict], *, rtol: float) -> list[tuple]:
    """Compare ratio, k and alpha0 with a reference table.

    Returns a list of drift records (label, column, reference, current, rel) for every
    value outside ``rtol`` (relative to the reference) and every scenario missing on
    either side.
    """
    drift = []
    current = {_key(r): r for r in rows}
    for ref in reference:
        try:
            key = _key(ref)
        except (KeyError, ValueError):
            raise AspringError(f"reference row {ref!r} has a non-numeric scenario field") from None
        label = ref.get("label") or str(key)
        cur = current.pop(key, None)
        if cur is None:
            drift.append((label, "(row)", "present", "missing", math.inf))
            continue
        for col in CHECK_COLUMNS:
            try:
                rv = float(ref[col])
            except ValueError:
                raise AspringError(f"reference {label}.{col}: not a number: {ref[col]!r}") from None
            cv = float(cur[col])
            rel = abs(cv - rv) / abs(rv) if rv != 0 else abs(cv)
            if not (rel <= rtol) or math.isnan(cv):
                drift.append((label, col, rv, cv, rel))
    for cur in current.values():
        drift.append((cur["label"], "(row)", "missing", "present", math.inf))
    return drift


def drift_table(drift: list) -> str:
    lines = ["| scenario | value | reference | current | rel. change |", "|---|---|---|---|---|"]
    for label, col, rv, cv, rel in drift:
        fr = f"{rv:.6g}" if isinstance(rv, float) else rv
        fc = f"{cv:.6g}" if isinstance(cv, float) else cv
        lines.append(f"| {label} | {col} | {fr} | {fc} | {rel:.3g} |")
    return "\n".join(lines)
