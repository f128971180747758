"""Every bad input to `aspring fit` gives one line `error: ...`, exit code 2, no
traceback (through the app's own `main()`, as a user runs it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adaptive_spring.cli import main

DATA = Path(__file__).parent / "data" / "gazebo"
GOOD = DATA / "Without_spring_baseline.csv"


def run(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(["fit", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, out, err


def sim_csv(
    path: Path, *, n: int = 600, period: float = 100.0, amp: float = 0.2, extra: str = ""
) -> Path:
    i = np.arange(n)
    alpha = -0.7 + amp * np.sin(2 * np.pi * i / period)
    tau = -9 * (alpha + 2.2)
    lines = ["t,alpha,tau_motor"] + [
        f"{0.01 * j:.2f},{a:.10g},{t:.10g}" for j, a, t in zip(i, alpha, tau, strict=True)
    ]
    path.write_text("\n".join(lines) + "\n" + extra)
    return path


def edit(path: Path, src: Path, line: int, new: str) -> Path:
    rows = src.read_text().splitlines()
    rows[line - 1] = new
    path.write_text("\n".join(rows) + "\n")
    return path


def cases(tmp: Path) -> dict[str, tuple[list, str]]:
    good = sim_csv(tmp / "good.csv")
    return {
        "missing file": ([tmp / "nope.csv"], "no such file"),
        "empty file": ([_w(tmp / "empty.csv", "")], "empty file"),
        "header only": ([_w(tmp / "hdr.csv", "t,alpha,tau_motor\n")], "no data rows"),
        "unknown column": ([GOOD, "--angle-col", "knee"], "unknown angle column 'knee'"),
        "unknown torque column": ([GOOD, "--torque-col", "tq"], "unknown torque column"),
        "no angle column": (
            [_w(tmp / "noang.csv", "t,x,tau\n0,1,2\n0.01,1,2\n")],
            "no angle column found",
        ),
        "no torque column": (
            [_w(tmp / "notq.csv", "t,alpha,y\n0,1,2\n0.01,1,2\n")],
            "no torque column found",
        ),
        "non-numeric cell": (
            [edit(tmp / "nn.csv", good, 50, "0.48,abc,1.0")],
            "line 50: non-numeric value 'abc' in column 'alpha'",
        ),
        "NaN cell": (
            [edit(tmp / "nan.csv", good, 40, "0.38,nan,1.0")],
            "line 40: nan in column 'alpha'",
        ),
        "empty cell": (
            [edit(tmp / "ec.csv", good, 30, "0.28,,1.0")],
            "line 30: empty cell in column 'alpha'",
        ),
        "empty row": ([edit(tmp / "er.csv", good, 20, "")], "line 20: empty row"),
        "short row": ([edit(tmp / "sr.csv", good, 25, "0.23,1.0")], "line 25: 2 fields"),
        "time not increasing": (
            [edit(tmp / "ti.csv", good, 12, "0.05,-0.7,13.5")],
            "line 12: time 0.05 in column 't' does not increase",
        ),
        "time not uniform": (
            [edit(tmp / "tu.csv", good, 12, "0.1003,-0.7,13.5")],
            "non-uniform time",
        ),
        "no time, no dt": ([_w(tmp / "nt.csv", "alpha,tau\n1,2\n2,3\n3,4\n")], "no time column"),
        "dt disagrees": ([good, "--dt", "0.02"], "disagrees"),
        "fewer than 2 cycles": ([sim_csv(tmp / "short.csv", n=150)], "fewer than 2 whole cycles"),
        "angle hardly moves": ([sim_csv(tmp / "flat.csv", amp=1e-5)], "angle hardly moves"),
        "angle hardly moves in window": (
            [_flat_window(tmp), "--window", "0:300"],
            "angle hardly moves",
        ),
        "window outside data": ([GOOD, "--window", "334:5000"], "outside the data"),
        "window reversed": ([GOOD, "--window", "900:300"], "outside the data"),
        "window malformed": ([GOOD, "--window", "a:b"], "START and END must be integers"),
        "with-window outside": (
            [GOOD, "--with", GOOD, "--with-window", "0:99999"],
            "outside the data",
        ),
        "with-window without --with": ([GOOD, "--with-window", "0:500"], "needs --with"),
        "with log missing": ([GOOD, "--with", tmp / "gone.csv"], "no such file"),
        "bad model": ([GOOD, "--model", "magic"], "--model 'magic'"),
        "negative k": ([GOOD, "--k", "-1"], "--k must be a stiffness >= 0"),
        "k above k-max": ([GOOD, "--k", "9", "--k-max", "5"], "exceeds --k-max"),
        "bad k-max": ([GOOD, "--k-max", "0"], "--k-max must be a positive"),
        "bad ref-range": ([GOOD, "--ref-range", "1:0"], "need finite A <= B"),
        "ref-range not numbers": ([GOOD, "--ref-range", "x"], "expected A:B"),
        "bad motor constant": (
            [GOOD, "--model", "electrical", "--resistance", "-1"],
            "motor constant R",
        ),
        "bad K": ([GOOD, "--K", "0"], "--K must be a positive"),
        "option not a number": ([GOOD, "--k", "abc"], "Invalid value for '--k'"),
        "unknown option": ([GOOD, "--frobnicate"], "frobnicate"),
        "plot unwritable": ([GOOD, "--plot", tmp / "no" / "dir" / "x.png"], "cannot write"),
    }


def _w(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _flat_window(tmp: Path) -> Path:
    i = np.arange(600)
    alpha = np.where(i < 300, -0.7, -0.7 + 0.2 * np.sin(2 * np.pi * i / 100))
    rows = ["t,alpha,tau_motor"] + [
        f"{0.01 * j:.2f},{a:.10g},1.0" for j, a in zip(i, alpha, strict=True)
    ]
    return _w(tmp / "flatwin.csv", "\n".join(rows) + "\n")


def test_every_bad_input_is_one_line(tmp_path: Path, capsys) -> None:
    failures = []
    for name, (args, needle) in cases(tmp_path).items():
        rc, out, err = run(capsys, *args)
        lines = err.strip().splitlines()
        ok = (
            rc == 2
            and len(lines) == 1
            and lines[0].startswith("error: ")
            and needle in lines[0]
            and "Traceback" not in err
            and out == ""
        )
        if not ok:
            failures.append(f"{name}: rc={rc} err={err!r} out={out[:80]!r}")
    assert not failures, "\n".join(failures)


def test_good_inputs_still_work(tmp_path: Path, capsys) -> None:
    # Trailing blank lines are fine; a time column and a matching --dt are fine.
    good = sim_csv(tmp_path / "g.csv", extra="\n\n")
    rc, out, err = run(capsys, good, "--dt", "0.01")
    assert rc == 0 and err == "" and "k*" in out


def test_subprocess_error_has_no_traceback(tmp_path: Path) -> None:
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "adaptive_spring", "fit", str(tmp_path / "missing.csv")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and proc.stderr.startswith("error: ")
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("window", ["334:937", ":937", "334:"])
def test_window_forms(capsys, window: str) -> None:
    rc, out, err = run(capsys, GOOD, "--window", window, "--json")
    assert rc == 0, err
