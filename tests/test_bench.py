"""``dpefe bench --quick`` runs every section to its end on the library as it stands (its figures are not
checked here: speed is measured, never asserted), and the peers section holds pymdp 1.x's JAX agents beside ours
with a finite number in every figure and the line saying whether the two action distributions agree at T = 1."""

from __future__ import annotations

import importlib.util
import math
import re

from dpefe._bench.main import SECTIONS

from dpefe._src.cli import main

NUMBER = re.compile(r"-?\d[\d,]*(?:\.\d+)?(?:e[+-]?\d+)?x?")


def numbers(line: str) -> list[float]:
    """The numbers of a table row (``1,234.5``, ``12.3x``, ``2.2e-16``; a median and its ``[min-max]``)."""
    return [float(n.rstrip("x").replace(",", "")) for n in NUMBER.findall(line)]


def test_the_quick_bench_runs_every_section(capsys):
    assert main(["bench", "--quick"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n== ") >= len(SECTIONS)  # at least one table per section
    assert "bench done in" in out
    if importlib.util.find_spec("jax") is not None and importlib.util.find_spec("pymdp") is not None:
        _check_jax_table(out)


def _check_jax_table(out: str) -> None:
    assert "(numpy API)" in out
    jax_table = out[out.index("JAX agents") :].split("\n== ")[0]
    rows = [line for line in jax_table.splitlines() if line.startswith(("steps/s", "decision"))]
    steps = [r for r in rows if r.startswith("steps/s")]
    decisions = [r for r in rows if r.startswith("decision")]
    assert len(steps) >= 2 and len(decisions) == 4  # pymdp against CAIFAgent at T = 1, aif-t1; T = 1..4
    for row in rows:
        assert "nan" not in row and "inf" not in row
        values = numbers(row.split(",", 1)[1])  # past the label "steps/s, 100 runs" or "decision, ms"
        assert len(values) >= 3 and all(math.isfinite(v) for v in values), row
    assert re.search(r"P\(u\) (agree to|differ by) \d\.\de[+-]\d+", decisions[0])
