"""What the IMU's attitude priors are worth to the GCP-free AT, over Monte-Carlo draws.

    python -m benchmarks.studies.attitude_priors [SCENARIO] [--draws 10] [--dataset DIR]

Paper A's injected-noise block (mode b: the scenario's flight, its terrain, 1 px image noise,
the GPS/IMU EO drawn from its sensor sigmas) or, with ``--dataset DIR`` (a matched dataset, as
``uavbench run`` leaves it), its rendered tie points (mode a: the AT's thinned block, each draw a
new GPS/IMU EO as the run's draws are), adjusted twice per draw: as the product does (GPS
positions and IMU attitudes as priors) and with the attitude priors weighted out (their sigma
1e6 rad: COLMAP's model, ``benchmarks.peers.colmap_ba.positions_only``). Prints, per EO axis,
the RMSE over all draws' images (truth known), the posterior sigma (RMS) and their ratio, for
both, with the machine's load. A single draw's difference between the two is then seen
against the spread the draws give.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def _both(blocks, cfg, eo_true, progress=None) -> dict:
    """Adjust each block with its attitude priors and without; per EO axis the RMSE over every
    block's images, the RMS posterior sigma and each block's RMSE (m / deg)."""
    from benchmarks import metrics
    from benchmarks.peers.colmap_ba import positions_only
    from estimators.at.bundle import adjust

    errs = {"with_attitude": [], "positions_only": []}
    post = {"with_attitude": [], "positions_only": []}
    for k, blk in enumerate(blocks):
        for case, b in (("with_attitude", blk), ("positions_only", positions_only(blk))):
            res = adjust(b, cfg)
            errs[case].append(metrics.eo_errors(res.eo, eo_true))  # (m, 6): m and deg
            sd = np.sqrt(np.diagonal(res.eo_cov, axis1=1, axis2=2))
            post[case].append(np.column_stack([sd[:, :3], np.degrees(sd[:, 3:])]))
        if progress:
            progress(f"draw {k + 1}")
    out = {}
    for case in errs:
        E, P = np.stack(errs[case]), np.stack(post[case])  # (n, m, 6)
        out[case] = {
            a: {
                "rmse": float(np.sqrt(np.mean(E[:, :, i] ** 2))),
                "posterior": float(np.sqrt(np.mean(P[:, :, i] ** 2))),
                "per_draw": [float(v) for v in np.sqrt(np.mean(E[:, :, i] ** 2, axis=1))],
            }
            for i, a in enumerate(metrics.EO_AXES)
        }
    return out


def draws(name: str, n: int, progress=None) -> dict:
    """Mode b (injected noise) of scenario ``name`` over ``n`` draws: :func:`_both`'s table."""
    from estimators.at.problem import ATConfig
    from estimators.at.synthetic import injected_block
    from scenegen import scenario
    from scenegen.flight.gps_imu import eo_errors, sensor_rng
    from scenegen.geometry.axes import opk_from_C_wc
    from scenegen.plan import make_plan
    from scenegen.world.relief import height_points

    s = scenario.load(name)
    plan = make_plan(s)
    eo_true = np.column_stack([plan.pos_w, opk_from_C_wc(plan.C_wc)])
    se = s.sensors
    sig_pos, sig_ang = se.eo_position_sigma_m, np.radians(se.eo_attitude_sigma_deg)
    sig = np.tile([sig_pos] * 3 + [sig_ang] * 3, (len(eo_true), 1))
    cam = plan.camera
    cfg = ATConfig()

    def block(k):
        dpos, dang = eo_errors(s.seed, plan.flight.exposure_t, sig_pos, sig_ang, se.eo_correlation_s, k)
        blk, _ = injected_block(
            [f"{i:06d}" for i in range(len(eo_true))], plan.flight.strip, eo_true,
            eo_true + np.column_stack([dpos, dang]), sig, cam.focal_m, cam.pixel_pitch_m,
            (cam.width_px, cam.height_px), lambda x, y: height_points(plan.terrain, x, y),
            sensor_rng(s.seed, "image-noise", k), cfg.sigma_image_px,
        )  # fmt: skip
        return blk

    return _both((block(k) for k in range(n)), cfg, eo_true, progress)


def draws_rendered(root, n: int, progress=None) -> dict:
    """Mode a (the rendered tie points of the matched dataset ``root``) over ``n`` GPS/IMU draws
    (draw k as ``uavbench run``'s draw k): :func:`_both`'s table."""
    from dataclasses import replace

    from benchmarks.at import mode_a_block, prior_draw, true_eo
    from estimators.at.problem import ATConfig
    from scenegen.io import dataset as ds

    d = ds.Dataset(root)
    cfg = ATConfig()
    _, block, _, _, _ = mode_a_block(d, cfg)
    eo_true = true_eo(d)
    blocks = (replace(block, eo_prior=prior_draw(d, eo_true, k)[0]) for k in range(n))
    return _both(blocks, replace(cfg, thin_per_cell=0), eo_true, progress)  # the block is thinned


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default="paper-a-200m-2x500")
    ap.add_argument("--draws", type=int, default=10)
    ap.add_argument("--dataset", help="a matched dataset: its rendered tie points (mode a) instead of mode b")
    a = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()}")
    say = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    if a.dataset:
        res, what = draws_rendered(a.dataset, a.draws, say), f"{a.dataset}, mode a"
    else:
        res, what = draws(a.scenario, a.draws, say), f"{a.scenario}, mode b"
    print(f"{what}, {a.draws} draws: RMSE over every draw's images / posterior sigma (RMS) / ratio")
    for case, axes in res.items():
        row = ", ".join(
            f"{ax} {v['rmse']:.4g} / {v['posterior']:.4g} / {v['rmse'] / v['posterior']:.2f}" for ax, v in axes.items()
        )
        print(f"  {case}: {row}")
        print(f"    phi per draw (deg): {' '.join(f'{x:.4f}' for x in axes['phi']['per_draw'])}")
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
