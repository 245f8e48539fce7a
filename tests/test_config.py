"""Run configuration and all-or-nothing output folders."""

from __future__ import annotations

import pytest

import smartbeam_rs as sb
from smartbeam_rs.config import DEFAULTS, load_config
from smartbeam_rs.output import atomic_output_dir, check_output_dir


def write(tmp_path, text: str):
    path = tmp_path / "run.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_defaults_are_the_paper_case():
    config = load_config()
    assert config == DEFAULTS and config is not DEFAULTS
    beam = sb.Beam(**config["beam"])
    assert beam == sb.Beam.paper()


def test_overrides_are_applied_and_ints_promote_to_floats(tmp_path):
    path = write(tmp_path, "[beam]\nn_elements = 8\nlength = 1\n[hifoo]\nstarts = 2\n")
    config = load_config(path)
    assert config["beam"]["n_elements"] == 8
    assert config["beam"]["length"] == 1.0 and isinstance(config["beam"]["length"], float)
    assert config["hifoo"]["starts"] == 2
    assert DEFAULTS["beam"]["n_elements"] == 4  # defaults untouched


def test_quick_shortens_the_run():
    quick = load_config(quick=True)
    assert quick["simulation"]["t_final"] < DEFAULTS["simulation"]["t_final"]
    assert quick["hifoo"]["starts"] == 1


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[bem]\nlength = 1.0\n", r"unknown section \[bem\]"),
        ("[beam]\nlenght = 1.0\n", "unknown key 'beam.lenght'"),
        ("[beam]\nn_elements = 'four'\n", "'beam.n_elements' must be int"),
        ("[beam]\nn_elements = 4.5\n", "'beam.n_elements' must be int"),
        ("[simulation]\ndt = -1e-5\n", "'simulation.dt' must be > 0"),
        ("[simulation]\nmethod = 'euler'\n", "'simulation.method' must be one of"),
        ("[hifoo]\norder = -1\n", "'hifoo.order' must be >= 0"),
        ("[noise]\nseed = true\n", "'noise.seed' must be int"),
        ("beam = 3\n", r"\[beam\] must be a table"),
        ("[beam\nx=1", "not valid TOML"),
    ],
)
def test_bad_config_names_the_key(tmp_path, text, message):
    with pytest.raises(sb.InputError, match=message):
        load_config(write(tmp_path, text))


def test_missing_config_file(tmp_path):
    with pytest.raises(sb.InputError, match="cannot read"):
        load_config(tmp_path / "absent.toml")


def test_atomic_output_dir_is_all_or_nothing(tmp_path):
    target = tmp_path / "out"
    with pytest.raises(RuntimeError), atomic_output_dir(target) as staging:
        (staging / "a.txt").write_text("partial")
        raise RuntimeError("interrupted")
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []  # no staging folder left behind

    with atomic_output_dir(target) as staging:
        (staging / "a.txt").write_text("complete")
    assert (target / "a.txt").read_text() == "complete"


def test_occupied_output_dir_needs_force(tmp_path):
    target = tmp_path / "out"
    target.mkdir()
    (target / "keep.txt").write_text("old")
    with pytest.raises(sb.InputError, match="not empty; pass --force"):
        check_output_dir(target, force=False)
    with atomic_output_dir(target, force=True) as staging:
        (staging / "new.txt").write_text("new")
    assert sorted(p.name for p in target.iterdir()) == ["new.txt"]
    (tmp_path / "file").write_text("x")
    with pytest.raises(sb.InputError, match="not a folder"):
        check_output_dir(tmp_path / "file", force=True)
