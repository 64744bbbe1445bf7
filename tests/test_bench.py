"""``dpefe bench --quick`` runs every section to its end on the library as it stands (its figures are not
checked here: speed is measured, never asserted)."""

from __future__ import annotations

from dpefe._bench.main import SECTIONS

from dpefe._src.cli import main


def test_the_quick_bench_runs_every_section(capsys):
    assert main(["bench", "--quick"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n== ") >= len(SECTIONS)  # at least one table per section
    assert "bench done in" in out
