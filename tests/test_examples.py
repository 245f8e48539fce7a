"""The example configurations in examples/ stay true: the paper's file is the default case,
and a user's own beam runs from its file to a complete report."""

from __future__ import annotations

import json
from pathlib import Path

from smartbeam_rs.cli import main
from smartbeam_rs.config import DEFAULTS, load_config

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_the_paper_example_is_the_default_case():
    assert load_config(EXAMPLES / "paper.toml") == DEFAULTS


def test_the_aluminium_example_designs_and_reports(tmp_path, capsys):
    # The example as written, with a short horizon for the test (quick mode keeps the file's),
    # and the fixed-order search's budget raised from quick mode's 10 s, so that whether it
    # finds a stabilising controller does not depend on the machine's load (it stops when it
    # converges, well inside the budget on an idle machine).
    text = (EXAMPLES / "aluminium.toml").read_text(encoding="utf-8")
    assert "t_final = 1.0" in text and "[hifoo]" not in text
    config = tmp_path / "aluminium.toml"
    text = text.replace("t_final = 1.0", "t_final = 0.05") + "\n[hifoo]\nmax_time = 120.0\n"
    config.write_text(text, encoding="utf-8")
    out = tmp_path / "report"
    assert main(["design", "--config", str(config), "--quick", "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    results = json.loads((out / "results.json").read_text())
    assert str(config) in results["title"]
    assert results["config"]["beam"]["patches"] == [0, 1]
    designs = {d["controller"]: d for d in results["designs"]}
    assert list(designs) == ["LQR + observer", "H∞ full order", "H∞ order 2 (HIFOO-style)"]
    full = designs["H∞ full order"]
    assert full["closed_loop_norm"] <= full["gamma"] * (1 + 1e-3)
    assert designs["H∞ order 2 (HIFOO-style)"]["order"] == 2
    rows = {(r["controller"], r["load"]): r for r in results["rows"]}
    assert {load for _, load in rows} == {"sinusoidal", "wind", "impulse"}
    assert rows["H∞ full order", "impulse"]["rms_reduction_pct"] > 0
    assert all(r["max_voltage_v"] <= 500.0 for r in rows.values())
    assert (out / "modes.png").stat().st_size > 0 and (out / "report.html").stat().st_size > 0
    # The digital section studies every design; a discrete design that cannot be found in the
    # quick budget is said in the report, not raised.
    assert set(results["digital"]) >= set(designs)
    digital = (out / "digital.md").read_text()
    assert "## Digital implementation" in digital
    if len(results["digital"]) == len(designs):
        assert "no discrete order-2 design at 5 kHz" in digital


def test_the_paper_example_designs_and_reports(tmp_path):
    out = tmp_path / "paper"
    assert main(["design", "--config", str(EXAMPLES / "paper.toml"), "--quick", "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    orders = [d["order"] for d in results["designs"]]
    assert orders == [12, 36, 2, 2]  # LQR + observer, hinfsyn, hifoo, the paper's §7.3 controller
    full = results["designs"][1]
    assert full["closed_loop_norm"] <= full["gamma"] * (1 + 1e-3)
    assert {r["load"] for r in results["rows"]} == {"constant", "sinusoidal", "wind"}
