"""``python -m benchmarks.studies.attitude_priors``: the attitude priors' worth over draws."""

from __future__ import annotations

from benchmarks import metrics
from benchmarks.studies import attitude_priors


def test_the_attitude_priors_shrink_every_posterior_and_the_draws_are_scored():
    res = attitude_priors.draws("ci-at", 2)
    assert set(res) == {"with_attitude", "positions_only"}
    for case in res.values():
        assert set(case) == set(metrics.EO_AXES)
        for v in case.values():
            assert len(v["per_draw"]) == 2 and v["rmse"] > 0 and v["posterior"] > 0
    # more information can only shrink the posterior: every axis, most of all the angles
    for ax in metrics.EO_AXES:
        assert res["with_attitude"][ax]["posterior"] <= res["positions_only"][ax]["posterior"] * 1.001, ax
    assert res["with_attitude"]["omega"]["posterior"] < 0.9 * res["positions_only"]["omega"]["posterior"]
    # the errors are of the posterior's size (two draws: a loose band)
    for case in res.values():
        for ax in metrics.EO_AXES:
            assert 0.2 < case[ax]["rmse"] / case[ax]["posterior"] < 3.0, ax
