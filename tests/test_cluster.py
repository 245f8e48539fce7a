"""Studies on a real Dask cluster (``pip install smartbeam_rs[cluster]``): a
``distributed.LocalCluster`` of two worker processes runs ``monte_carlo`` and
``placement_study`` through ``client.get_executor()`` and gets the serial results bit for bit, and
``hifoo`` races its starts there and finds the serial controller bit for bit, and
``sample_rate_study`` gets the serial table."""

from __future__ import annotations

import numpy as np
import pytest

import smartbeam_rs as sb

distributed = pytest.importorskip("distributed")


def test_monte_carlo_placement_study_and_hifoo_on_a_local_cluster():
    beam = sb.Beam.paper()
    design = sb.hinfsyn(sb.generalized_plant(beam.assemble().plant()))
    unc = sb.Uncertainty({"youngs_modulus": 0.1, "density": 0.1})
    small = sb.Beam(n_elements=4)
    tiny = sb.generalized_plant(sb.Beam(n_elements=2).assemble().plant())
    fe = beam.assemble()
    plant, wind = fe.plant(), sb.loads.wind(fe, duration=0.05, dt=1e-4)

    def studies(executor):
        mc = sb.monte_carlo(beam, design, unc, n=6, seed=2, chunk_size=2, executor=executor)
        placement = sb.placement_study(small, n_pairs=1, n_modes=4, chunk_size=1, executor=executor)
        fixed = sb.hifoo(tiny, order=1, seed=3, starts=2, executor=executor)
        with pytest.warns(UserWarning, match="above the Nyquist frequency"):
            rates = sb.sample_rate_study(plant, design, rates=(5e3, 2e4), load=wind, executor=executor)
        return mc, placement, fixed, rates

    serial = studies(None)
    with (
        distributed.LocalCluster(
            processes=True, n_workers=2, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        assert len(client.scheduler_info()["workers"]) == 2
        remote = studies(client.get_executor())
    for field in ("stable", "spectral_abscissa", "norms", "peak_frequencies", "coordinates"):
        np.testing.assert_array_equal(getattr(remote[0], field), getattr(serial[0], field), err_msg=field)
    key = [(s.elements, s.gamma, s.closed_loop_norm, s.certified) for s in serial[1].layouts]
    assert [(s.elements, s.gamma, s.closed_loop_norm, s.certified) for s in remote[1].layouts] == key
    assert len(key) == 4 and all(k[3] for k in key)
    fixed, local = remote[2], serial[2]
    for name in "ABCD":
        np.testing.assert_array_equal(getattr(fixed.controller, name), getattr(local.controller, name), name)
    assert fixed.history == local.history and fixed.info["starts"] == local.info["starts"]
    assert fixed.info["evaluations"] == local.info["evaluations"]
    assert fixed.closed_loop_norm == local.closed_loop_norm
    assert remote[3].to_markdown() == serial[3].to_markdown()
    for field in ("stable", "spectral_radius", "norm", "reduction", "max_voltage"):
        np.testing.assert_array_equal(getattr(remote[3], field), getattr(serial[3], field), err_msg=field)
