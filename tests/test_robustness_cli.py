"""``smartbeam robustness`` end to end, and the ``[robustness]`` configuration section."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from PIL import Image

import smartbeam_rs as sb
from smartbeam_rs.cli import main
from smartbeam_rs.config import load_config
from smartbeam_rs.reproduce import PAPER_CONTROLLER

#: A small run: short loads, two uncertain fields, one load simulated per sample,
#: the stability margin (off in --quick) at the least μ effort.
SMALL = """
[simulation]
t_final = 0.005

[loads]
cases = ["impulse"]

[robustness]
uncertainty = { youngs_modulus = 0.25, damping = [0.005, 0.02] }
samples = 12
seed = 3
loads = ["impulse"]
stability_margin = true
mu_points = 2
mu_iterations = 0
"""


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("robustness")
    config = folder / "small.toml"
    config.write_text(SMALL, encoding="utf-8")
    out = folder / "out"
    assert main(["robustness", "--quick", "--config", str(config), "--out", str(out)]) == 0
    return config, out


def test_the_report_its_json_and_figures_are_written(small_run):
    config, out = small_run
    names = {p.name for p in out.iterdir()}
    assert {"robustness.md", "robustness.json", "robustness_parameters.png"} <= names
    results = json.loads((out / "robustness.json").read_text())
    designs = results["robustness"]["designs"]
    assert list(designs) == [d["controller"] for d in results["designs"]]
    assert list(designs) == ["LQR + observer", "H∞ full order", "H∞ order 2 (HIFOO-style)", PAPER_CONTROLLER]
    markdown = (out / "robustness.md").read_text()
    assert str(config) in markdown.splitlines()[0]
    assert "## Robustness under parametric uncertainty" in markdown
    for figure in results["figures"]:
        assert f"({figure})" in markdown
        with Image.open(out / figure) as image:
            image.verify()
            assert image.format == "PNG"
    for name, design in designs.items():
        slug = re.sub(r"_+", "_", re.sub(r"[^a-z0-9]", "_", name.lower().replace("∞", "inf"))).strip("_")
        mc = design["monte_carlo"]
        assert mc["samples"] == 12 and 0 <= mc["stable"] <= 12
        assert f"robustness_{slug}_norms.png" in names
        # the impulse load is simulated on every sample: its reductions' histogram and numbers
        assert f"robustness_{slug}_reduction_impulse.png" in names
        assert set(mc["reduction_pct"]) == {"impulse"}
        wc = design["worst_case"]
        assert wc["value"] == "inf" or wc["value"] >= wc["nominal"] * (1 - 1e-9)
        section = markdown.split(f"### {name}\n")[1].split("### ")[0]
        assert ("its loop is unstable, so k ≤" in section) == (wc["value"] == "inf")
        assert set(wc["beam"]) == {"youngs_modulus", "damping"}
        if "stability_margin" in design:
            sm = design["stability_margin"]
            assert sm["lower"] > 0
            assert sm["upper"] == "inf" or sm["lower"] <= sm["upper"]
            assert f"robustness_{slug}_mu.png" in names
        else:  # a failed analysis is said, not raised
            assert any(name in failure for failure in results["robustness"]["failures"])
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no staging left


def test_a_reported_number_equals_a_direct_monte_carlo(small_run):
    """The paper's controller on the paper beam: the report's Monte Carlo numbers are those of
    sb.monte_carlo called directly (its own beams from the same seed, the default weights, no
    simulation: the stacked Rust path against the report's simulated one)."""
    _, out = small_run
    reported = json.loads((out / "robustness.json").read_text())["robustness"]
    mc_report = reported["designs"][PAPER_CONTROLLER]["monte_carlo"]
    unc = sb.Uncertainty({"youngs_modulus": 0.25, "damping": (0.005, 0.02)})
    mc = sb.monte_carlo(sb.Beam.paper(), sb.paper_controller(), unc, n=12, seed=3)
    assert mc_report["stable"] == int(mc.stable.sum())
    finite = mc.norms[np.isfinite(mc.norms)]
    assert mc_report["norm"]["p50"] == pytest.approx(np.median(finite), rel=1e-9)
    assert mc_report["norm"]["max"] == pytest.approx(finite.max(), rel=1e-9)
    assert mc_report["norm_nominal"] == pytest.approx(mc.nominal.norm, rel=1e-9)
    assert reported["box"]["damping"] == [0.005, 0.01, 0.02]


def test_an_occupied_output_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["robustness", "--quick", "--out", str(out)]) == 2
    assert "not empty; pass --force" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[robustness]\nsample = 10\n", "unknown key 'robustness.sample'"),
        ("[robustness]\nsamples = 0\n", "'robustness.samples' must be >= 1"),
        ("[robustness]\nseed = -1\n", "'robustness.seed' must be >= 0"),
        ("[robustness]\nworst_case = 1\n", "'robustness.worst_case' must be bool"),
        ("[robustness]\nloads = ['gale']\n", "'robustness.loads' must be a list of distinct loads"),
        ("[robustness]\nuncertainty = {}\n", "'robustness.uncertainty' must be a non-empty table"),
        ("[robustness]\nuncertainty = { colour = 0.1 }\n", "robustness.uncertainty: unknown field 'colour'"),
        (
            "[robustness]\nuncertainty = { density = 1.5 }\n",
            "robustness.uncertainty.density: a relative half-width of 1.5 makes the field non-positive",
        ),
        (
            "[robustness]\nuncertainty = { damping = [0.02, 0.01] }\n",
            "robustness.uncertainty.damping: low 0.02 is above high 0.01",
        ),
        ("[robustness]\nmu_points = 1\n", "'robustness.mu_points' must be >= 2"),
    ],
)
def test_bad_robustness_keys_are_named(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(sb.InputError, match=re.escape(message)):
        load_config(path)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        # checked against the beam: a range must contain the beam's own value
        (
            "[robustness]\nuncertainty = { density = [2000.0, 3000.0] }\n",
            "config: robustness.uncertainty.density: the range (2000, 3000) does not contain",
        ),
        (
            "[robustness]\nloads = ['impulse']\n",
            "config: robustness.loads: 'impulse' is not among loads.cases",
        ),
    ],
)
def test_a_box_that_does_not_fit_the_beam_is_refused_before_any_work(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["robustness", "--quick", "--config", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert "LQR" not in err  # refused before the designs
    assert not out.exists()


def test_quick_shrinks_the_robustness_section():
    quick, full = load_config(quick=True)["robustness"], load_config()["robustness"]
    assert quick["samples"] < full["samples"] and quick["worst_case_starts"] < full["worst_case_starts"]
    assert full["stability_margin"] and not quick["stability_margin"]
    assert quick["uncertainty"] == full["uncertainty"]


def test_a_failed_analysis_is_said_in_the_section_and_the_rest_stands():
    """A design whose nominal loop is unstable on the beam (a controller with a state of its own
    that grows): its analysis fails with a line, the other design's is done."""
    import io

    from smartbeam_rs.progress import Stages
    from smartbeam_rs.reproduce import DesignRecord, build_model, build_noise, build_weights
    from smartbeam_rs.robustness_report import robustness_study

    config = load_config(quick=True)
    config["robustness"].update(samples=4, worst_case=False)
    beam, _, plant = build_model(config)
    K = sb.paper_controller()
    growing = sb.Controller([[1.0]], np.zeros((1, K.ny)), np.zeros((K.nu, 1)), np.zeros((K.nu, K.ny)))
    records = [
        DesignRecord("unstable", growing, 1, None, math.inf),
        DesignRecord("the paper's sign", K, 2, None, 375.0),
    ]
    weights = build_weights(plant, config)
    study = robustness_study(
        beam, weights, records, {}, build_noise(config), config, Stages(1, io.StringIO())
    )
    bad, good = study.designs
    assert bad.monte_carlo is None and good.monte_carlo is not None and good.monte_carlo.n == 4
    (failure,) = study.failures
    assert failure.startswith("Robustness: monte carlo of unstable failed: controller: the nominal")
    markdown = study.markdown()
    assert f"- {failure}" in markdown and "| unstable | — |" in markdown
    assert study.results()["designs"]["unstable"] == {"times_s": {"monte carlo": bad.times["monte carlo"]}}


def test_ctrl_c_while_writing_leaves_nothing(tmp_path, monkeypatch, capsys):
    """All or nothing: an interrupt once a figure is in the staging folder removes it (the
    designs replaced by the paper's controller alone, to keep the test short)."""
    from smartbeam_rs import reproduce
    from smartbeam_rs.robustness_report import RobustnessStudy

    def paper_only(plant, config, stages):
        weights = reproduce.build_weights(plant, config)
        P = sb.generalized_plant(plant, weights)
        return weights, P, [reproduce.paper_controller_record(plant, P)]

    def write_then_interrupt(self, folder):
        (folder / "robustness_parameters.png").write_bytes(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(reproduce, "design_controllers", paper_only)
    monkeypatch.setattr(RobustnessStudy, "figures", write_then_interrupt)
    config = tmp_path / "small.toml"
    config.write_text("[robustness]\nsamples = 3\nworst_case = false\n", encoding="utf-8")
    out = tmp_path / "out"
    assert main(["robustness", "--quick", "--config", str(config), "--out", str(out)]) == 130
    assert "interrupted; nothing was written" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.toml"]
