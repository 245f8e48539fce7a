"""Run configuration and all-or-nothing output folders."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs.config import DEFAULTS, load_config
from smartbeam_rs.output import atomic_output_dir, check_output_dir, write_text_atomic
from smartbeam_rs.reproduce import beam_arguments


def write(tmp_path, text: str):
    path = tmp_path / "run.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_defaults_are_the_paper_case():
    config = load_config()
    assert config == DEFAULTS and config is not DEFAULTS
    assert sb.Beam(**beam_arguments(config)) == sb.Beam.paper()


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


@pytest.mark.parametrize(
    ("text", "message"),
    [
        # issue 16: each of these passed the check and failed later under another name
        ("[simulation]\ndt = nan\n", "'simulation.dt' must be finite, got nan"),
        ("[simulation]\nt_final = inf\n", "'simulation.t_final' must be finite, got inf"),
        ("[loads]\nwind_mean_speed = 0.0\n", "'loads.wind_mean_speed' must be > 0.0"),
        ("[noise]\nseed = -1\n", "'noise.seed' must be >= 0"),
        ("[hifoo]\nseed = -3\n", "'hifoo.seed' must be >= 0"),
        ("[loads]\nwind_seed = -1\n", "'loads.wind_seed' must be >= 0"),
        ("[lqr]\nmax_voltage = -inf\n", "'lqr.max_voltage' must be finite"),
        ("[simulation]\nv_max = nan\n", "'simulation.v_max' must be finite"),
    ],
)
def test_config_values_are_checked_as_the_objects_check_them(tmp_path, text, message):
    with pytest.raises(sb.InputError, match=f"^config: {message}"):
        load_config(write(tmp_path, text))


def test_every_simulation_method_is_allowed(tmp_path):
    for method in ("zoh", "rk4", "continuous"):
        path = tmp_path / f"{method}.toml"
        path.write_text(f"[simulation]\nmethod = '{method}'\n", encoding="utf-8")
        assert load_config(path)["simulation"]["method"] == method


def test_an_infinite_actuator_limit_is_allowed(tmp_path):
    assert load_config(write(tmp_path, "[simulation]\nv_max = inf\n"))["simulation"]["v_max"] == float("inf")


def test_config_must_be_utf8_and_may_start_with_a_byte_order_mark(tmp_path):
    path = tmp_path / "run.toml"
    path.write_bytes("[beam]\n# Länge in m\nlength = 0.5\n".encode("latin-1"))
    with pytest.raises(
        sb.InputError, match=r"^config: .*run.toml is not UTF-8 text \(byte 0xe4 at offset 10\)"
    ):
        load_config(path)
    path.write_bytes("\ufeff[beam]\nlength = 0.5\n".encode())
    assert load_config(path)["beam"]["length"] == 0.5


def test_a_config_built_in_code_is_checked_like_a_file():
    from smartbeam_rs.config import check_config

    config = load_config()
    assert check_config(config) is config
    config["simulation"]["dt"], config["hifoo"]["starts"] = np.float32(1e-4), np.int64(2)  # NumPy scalars
    assert check_config(config) is config
    config["noise"]["seed"] = 2**64
    with pytest.raises(sb.InputError, match=r"^config: 'noise.seed' must be below 2\*\*64"):
        check_config(config)
    del config["noise"]["seed"]
    with pytest.raises(sb.InputError, match="^config: missing key 'noise.seed'"):
        check_config(config)
    with pytest.raises(sb.InputError, match="^config: expected a dict"):
        check_config([])


def test_output_dir_must_be_creatable_and_writable(tmp_path):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(
        sb.InputError, match="^--out: cannot create .*afile/sub/deeper: .*afile is not a folder"
    ):
        check_output_dir(tmp_path / "afile" / "sub" / "deeper", force=False)
    if Path("/proc/self").is_dir():  # a file system nobody can create folders in, root included
        with pytest.raises(
            sb.InputError, match="^--out: cannot create /proc/smartbeam-out: /proc is not writable"
        ):
            check_output_dir("/proc/smartbeam-out", force=False)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if not os.access(locked, os.W_OK):  # (root may write anywhere)
            with pytest.raises(sb.InputError, match="is not writable"):
                check_output_dir(locked / "out", force=False)
    finally:
        locked.chmod(0o700)
    assert check_output_dir(tmp_path / "new" / "out", force=False) == tmp_path / "new" / "out"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "locked"]  # the probe left nothing


def test_output_files_get_the_umask_permissions(tmp_path):
    previous = os.umask(0o022)
    try:
        with atomic_output_dir(tmp_path / "out") as staging:
            write_text_atomic(staging / "report.md", "text")
    finally:
        os.umask(previous)
    assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == 0o755
    assert stat.S_IMODE((tmp_path / "out" / "report.md").stat().st_mode) == 0o644
