"""End to end: ``smartbeam reproduce --quick`` and the other subcommands."""

from __future__ import annotations

import json
import os
import re
import signal
import stat
import subprocess
import sys
from html.parser import HTMLParser

import pytest
from PIL import Image

from smartbeam_rs.cli import main
from smartbeam_rs.report.document import TABLE_COLUMNS, format_cell
from smartbeam_rs.reproduce import PAPER_CONTROLLER

EXPECTED_FIGURES = [
    "fig03_wind_load.png",
    "fig04_displacement_lqr_observer.png",
    "fig05_rotation_lqr_observer.png",
    "fig06_voltage_lqr_observer.png",
    "fig10_weights_bode.png",
    "fig11_sigma_weighted.png",
    "fig12_sigma_disturbance_to_error.png",
    "fig13_sigma_noise_to_error.png",
    "fig14_sigma_disturbance_to_control.png",
    "fig15_displacement_hinf_full_order.png",
    "fig16_rotation_hinf_full_order.png",
    "fig17_voltage_hinf_full_order.png",
    "fig18_free_end_fixed_order.png",
    "fig19_voltage_fixed_order.png",
    "free_end_constant.png",
    "free_end_sinusoidal.png",
    "free_end_wind.png",
    "modes.png",
]


class _TableCells(HTMLParser):
    """Collects the cell texts of ``<table id="comparison">``, row by row."""

    def __init__(self):
        super().__init__()
        self.rows: list[list[str]] = []
        self._inside = False
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "table" and ("id", "comparison") in attrs:
            self._inside = True
        elif self._inside and tag == "tr":
            self.rows.append([])
        elif self._inside and tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag == "table":
            self._inside = False
        elif self._inside and tag in ("td", "th") and self._cell is not None:
            self.rows[-1].append("".join(self._cell))
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "out"
    assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    return out


def test_every_promised_file_exists_and_pngs_are_images(quick_run):
    names = {p.name for p in quick_run.iterdir()}
    assert {"comparison.md", "report.html", "results.json"} <= names
    for figure in EXPECTED_FIGURES:
        assert figure in names
        with Image.open(quick_run / figure) as image:
            image.verify()
            assert image.format == "PNG"
    assert not [p for p in quick_run.parent.iterdir() if p.name.startswith(".")]  # no staging left


def test_report_table_equals_json(quick_run):
    results = json.loads((quick_run / "results.json").read_text())
    rows = results["rows"]
    assert len(rows) == 12  # three designs and the paper's own controller × three loads
    assert {row["controller"] for row in rows} == {d["controller"] for d in results["designs"]}
    expected = [[format_cell(row.get(key), fmt) for key, _, fmt in TABLE_COLUMNS] for row in rows]
    parser = _TableCells()
    parser.feed((quick_run / "report.html").read_text())
    header, *body = parser.rows
    assert header == [h for _, h, _ in TABLE_COLUMNS]
    assert body == expected
    markdown = (quick_run / "comparison.md").read_text()
    for cells in expected:
        assert "| " + " | ".join(cells) + " |" in markdown


def test_designs_are_certified_and_sized_like_the_paper(quick_run):
    results = json.loads((quick_run / "results.json").read_text())
    orders = [d["order"] for d in results["designs"]]
    assert orders == [12, 36, 2, 2]  # LQR + observer, hinfsyn, hifoo, the paper's §7.3 controller
    assert results["designs"][3]["controller"] == PAPER_CONTROLLER
    assert results["designs"][3]["design_time_s"] is None
    for design in results["designs"]:
        assert 0 < design["closed_loop_norm"] < float("inf")
    full = results["designs"][1]
    assert full["closed_loop_norm"] <= full["gamma"] * (1 + 1e-3)
    assert all(row["max_voltage_v"] <= 500.0 for row in results["rows"])
    assert set(results["stage_times_s"]) >= {"beam model and plant", "total"}


def test_occupied_output_folder_is_refused_and_untouched(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["reproduce", "--quick", "--out", str(out)]) == 2
    assert "not empty; pass --force" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[beam]\nthickness = -0.01\n", "config: beam.thickness"),
        ("[beam]\ncolour = 'red'\n", "unknown key 'beam.colour'"),
        ("[simulation]\ndt = 'small'\n", "'simulation.dt' must be float"),
        # issue 16: a MemoryError traceback
        (
            "[simulation]\nt_final = 1e4\n",
            r"config: simulation.t_final: 10000 s at simulation.dt = 1e-05 s .* TB",
        ),
        (
            "[loads]\nsine_frequency = 1e5\n",
            "config: loads.sine_frequency: 100000 Hz is at or above the Nyquist",
        ),
        (
            "[loads]\nwind_turbulence_intensity = 1e200\n",
            "config: loads.wind_turbulence_intensity: the spectrum",
        ),
        (
            "[loads]\nwind_mean_speed = 1e200\n",
            "config: loads.wind_mean_speed: 1e\\+200 m/s is too large",
        ),
        (
            "[beam]\nn_elements = 5000\n",
            "config: beam.n_elements: a nodal plant allows at most 1000 elements",
        ),
        ("[noise]\nrelative = inf\n", "config: 'noise.relative' must be finite"),
    ],
)
def test_config_errors_are_reported_before_any_work_and_nothing_is_written(tmp_path, capsys, text, message):
    config = tmp_path / "bad.toml"
    config.write_text(text)
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--config", str(config), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err), err
    assert "LQR" not in err  # refused before the designs
    assert not out.exists()


def test_modes_subcommand(capsys):
    assert main(["modes"]) == 0
    text = capsys.readouterr().out
    assert "4 elements" in text and "166.84" in text


def test_output_permissions_follow_the_umask(quick_run):
    # issue 16: the folder was 0700 and the md/html/json files 0600 (mkdtemp/mkstemp), the PNGs 0644
    umask = os.umask(0o022)
    os.umask(umask)
    assert stat.S_IMODE(quick_run.stat().st_mode) == 0o777 & ~umask
    for name in ("comparison.md", "report.html", "results.json", EXPECTED_FIGURES[0]):
        assert stat.S_IMODE((quick_run / name).stat().st_mode) == 0o666 & ~umask, name


def test_an_unusable_output_folder_is_refused_before_any_work(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    # issue 16: a traceback after the whole pipeline ran
    assert main(["reproduce", "--quick", "--out", str(tmp_path / "afile" / "sub")]) == 2
    err = capsys.readouterr().err
    assert "--out: cannot create" in err and "is not a folder" in err and "beam model" not in err


#: A faster --quick run (shorter simulations).
FAST = "[simulation]\nt_final = 0.005\n"


def _reproduce_in_subprocess(tmp_path, prelude: str = ""):
    config = tmp_path / "fast.toml"
    config.write_text(FAST)
    out = tmp_path / "out"
    script = (
        f"{prelude}\nfrom smartbeam_rs.cli import main\n"
        f"arguments = ['reproduce', '--quick', '--config', {str(config)!r}, '--out', {str(out)!r}]\n"
        "raise SystemExit(main(arguments))"
    )
    process = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    return process, out


def test_sigterm_while_writing_cleans_up_like_ctrl_c(tmp_path):
    # issue 16: SIGTERM left a hidden .OUT.partial-* folder. The run signals itself once a
    # file is in the staging folder (the figures replaced by one stand-in), so the signal
    # arrives inside it every time.
    prelude = (
        "import os, signal\n"
        "from smartbeam_rs import reproduce\n"
        "def write_then_terminate(folder, *args, **kwargs):\n"
        "    (folder / 'fig03_wind_load.png').write_bytes(b'partial')\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    return []\n"
        "reproduce.write_figures = write_then_terminate\n"
    )
    process, _ = _reproduce_in_subprocess(tmp_path, prelude)
    _, err = process.communicate(timeout=600)
    assert process.returncode == 143, err
    assert "terminated; nothing was written" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fast.toml"]


def test_sigterm_from_outside_stops_the_run_and_writes_nothing(tmp_path):
    process, _ = _reproduce_in_subprocess(tmp_path)
    for line in process.stderr:  # the stage lines
        if "full-order H∞ synthesis" in line:
            process.send_signal(signal.SIGTERM)
            break
    _, err = process.communicate(timeout=600)
    left = sorted(p.name for p in tmp_path.iterdir())
    if process.returncode == 143:
        assert "terminated; nothing was written" in err
        assert left == ["fast.toml"], err
    else:  # all or nothing: had the run finished first, it would have written everything
        assert process.returncode == 0, err
        assert left == ["fast.toml", "out"]


def test_digital_implementation_section(quick_run):
    """Every design at the six sample rates (Tustin, one-sample delay) and the discrete
    fixed-order design at 5 kHz, in digital.md, comparison.md, results.json and a figure."""
    results = json.loads((quick_run / "results.json").read_text())
    digital = results["digital"]
    names = [d["controller"] for d in results["designs"]]
    assert list(digital)[: len(names)] == names
    for name in names:
        assert [row["rates"] for row in digital[name]] == [1e3, 2e3, 5e3, 1e4, 2e4, 5e4]
        for row in digital[name]:
            assert row["stable"] == (row["spectral_radius"] < 1)
    (discrete,) = digital[list(digital)[-1]]
    assert discrete["rates"] == 5e3 and discrete["stable"] and discrete["reduction"] > 0
    text = (quick_run / "digital.md").read_text()
    assert text.startswith("## Digital implementation") and text in (quick_run / "comparison.md").read_text()
    assert text.count("| 50 |") == len(names)
    with Image.open(quick_run / "sample_rates.png") as image:
        image.verify()


def test_robustness_section(quick_run):
    """Every design under ±25 % on the moduli and densities and 0.5–2 % damping: Monte Carlo and
    the worst case in robustness.md, comparison.md, results.json and figures (--quick leaves the
    stability margin out: tests/test_robustness_cli.py runs it)."""
    results = json.loads((quick_run / "results.json").read_text())
    robustness = results["robustness"]
    names = [d["controller"] for d in results["designs"]]
    assert list(robustness["designs"]) == names
    assert set(robustness["box"]) == {
        "youngs_modulus", "density", "piezo_youngs_modulus", "piezo_density", "damping"
    }  # fmt: skip
    assert robustness["box"]["damping"] == [0.005, 0.01, 0.02]
    for name in names:
        design = robustness["designs"][name]
        mc = design["monte_carlo"]
        assert mc["samples"] == robustness["samples"] == 50
        assert mc["norm"]["min"] <= mc["norm"]["p50"] <= mc["norm"]["max"]
        wc = design["worst_case"]
        assert wc["value"] == "inf" or wc["value"] >= max(mc["norm"]["max"], wc["nominal"]) * (1 - 1e-6)
    text = (quick_run / "robustness.md").read_text()
    assert text.startswith("## Robustness under parametric uncertainty")
    assert text in (quick_run / "comparison.md").read_text()
    assert all(f"### {name}" in text for name in names)
    for name in ("robustness_parameters.png", "robustness_lqr_observer_norms.png"):
        with Image.open(quick_run / name) as image:
            image.verify()
