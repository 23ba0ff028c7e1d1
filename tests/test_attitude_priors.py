"""``python -m benchmarks.studies.attitude_priors``: the attitude priors' worth over draws."""

from __future__ import annotations

from benchmarks import metrics
from benchmarks.studies import attitude_priors


def test_the_attitude_priors_shrink_every_posterior_and_the_draws_are_scored():
    res = attitude_priors.draws("ci-at-clean", 2)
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


def test_the_rendered_single_strip_cannot_do_without_its_attitudes(matched_tiny, monkeypatch):
    """Mode a on the tiny rendered strip: with the attitude priors the draw adjusts; without
    them nothing holds the roll about the flight line and the AT says so."""
    import pytest

    from estimators.at import bundle
    from estimators.at.problem import ATError

    real, seen = bundle.adjust, []

    def adjust(block, cfg):
        weighted_out = bool((block.eo_sigma[:, 3:] > 1.0).all())
        res = real(block, cfg)  # raises for the positions-only block
        seen.append((weighted_out, res.eo_cov is not None))
        return res

    monkeypatch.setattr(bundle, "adjust", adjust)
    with pytest.raises(ATError, match="positive definite|singular|diverged|converge"):
        attitude_priors.draws_rendered(matched_tiny[0], 1)
    assert seen == [(False, True)]  # the block with its attitudes adjusted, with a covariance
