"""The GCP-free bundle block adjustment (paper A, eqs. 7-13).

:func:`adjust` takes a :class:`~.problem.Block` and returns an
:class:`~.problem.ATResult`:

1. Initial values (section 3.3): EO from GPS/IMU, each ground point by intersecting
   its rays. Points seen once, points whose rays meet at less than
   ``min_ray_angle_deg`` and points behind a camera are left out and reported.
2. Iterations: Gauss-Newton on eq. (7) (image observations plus the EO as direct
   observations with ``K_e = I``), the points eliminated by the Schur complement
   (:mod:`.normal`). A step that does not decrease the cost is retried with Marquardt
   damping (diagonal times ``1 + lambda``, lambda x10 until it does, /10 after
   success). Converged when every EO correction is below ``tol_position_m`` and
   ``tol_angle_rad``, or the cost changes by less than ``tol_cost`` (relative); then the
   points are refined to their optimum with the EO held (Gauss-Newton per point until none
   moves by more than 1e-6 m: the trials' two steps per point leave them short under
   Huber's weights).
3. Robustness: image observations are reweighted with Huber's function (threshold
   ``huber_k`` sigmas) at every iteration; after a round, observations whose residual
   exceeds ``reject_k`` sigmas are rejected and the round is repeated.
4. Statistics: the image sigma is re-estimated as a variance component (Foerstner:
   ``sigma^2 = v^T P v / r`` over the image group, with the group's redundancy
   ``r_i = r - r_e`` and ``r_e = sum(6 - tr(Q_ee,ii P_e,i))``); a-posteriori sigma0,
   redundancy, posterior covariances ``sigma0^2 Q`` of EO and points.

Blocks in several unconnected parts are adjusted together (each part is held by its
own GPS/IMU observations) and the number of parts is reported.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from threadpoolctl import threadpool_limits

from . import cofactor, normal, observations, schur
from .collinearity import depth, jacobians, project
from .intersection import direct_georeferencing
from .problem import AUTO_COVARIANCE_MAX_IMAGES, ATConfig, ATError, ATResult, Block


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _prior_residual(block: Block, eo: np.ndarray) -> np.ndarray:
    r = block.eo_prior - eo
    r[:, 3:] = _wrap(r[:, 3:])
    return r


def _robust(t: np.ndarray, cfg: ATConfig) -> tuple[np.ndarray, np.ndarray]:
    """Huber ``2 rho(t)`` (equals t^2 inside) and the IRLS weight ``psi(t) / t``, in numpy (the
    compiled loops of :mod:`.observations` apply the same function; the tests compare them)."""
    if cfg.robust == "none":
        return t * t, np.ones_like(t)
    k = cfg.huber_k
    inside = t <= k
    rho2 = np.where(inside, t * t, 2.0 * k * t - k * k)
    return rho2, np.where(inside, 1.0, k / np.maximum(t, 1e-300))


def _huber_k(cfg: ATConfig) -> float:
    """Huber's threshold for the compiled loops of :mod:`.observations` (0: least squares)."""
    return cfg.huber_k if cfg.robust == "huber" else 0.0


class Problem:
    """The active part of a block, with compact point indices."""

    def __init__(self, block: Block, active: np.ndarray):
        self.block = block
        self.obs = np.flatnonzero(active)
        pts, self.point = np.unique(block.point[self.obs], return_inverse=True)
        self.points = pts  # block point index of each compact point
        self.image = block.image[self.obs]
        self.xy = block.xy_m[self.obs]
        self.m = block.images
        self.p = len(pts)
        self.prior_w = 1.0 / block.eo_sigma**2
        self._pattern = None
        self.control = None  # (compact index, X, weight) of the ground control points
        if block.point_prior is not None:
            g = np.flatnonzero(np.all(np.isfinite(block.point_prior[pts]), axis=1))
            if len(g):
                self.control = (g, block.point_prior[pts[g]], 1.0 / block.point_prior_sigma[pts[g]] ** 2)

    @property
    def pattern(self):
        """The Schur complement's pairs of observations (:func:`.schur.pattern`), built once."""
        if self._pattern is None:
            self._pattern = schur.pattern(self.image, self.point, self.m)
        return self._pattern

    def residuals(self, eo, X):
        return self.xy - project(eo, X[self.point], self.block.c_m, self.image)

    def cost(self, eo, X, sig, cfg) -> float:
        img = observations.image_cost(eo, X, self.image, self.point, self.xy, self.block.c_m, sig, _huber_k(cfg))
        return img + float(np.sum(self.prior_w * _prior_residual(self.block, eo) ** 2)) + self.control_cost(X)

    def control_cost(self, X) -> float:
        """The ground control's weighted squared residuals (0 without control)."""
        if self.control is None:
            return 0.0
        i, Xg, w = self.control
        return float(np.sum(w * (Xg - X[i]) ** 2))

    def redundancy_scaled(self, eo, X, v, ne: normal.Normal, w) -> np.ndarray:
        """``|v| / sqrt(r)`` per observation (m), ``r`` its redundancy number with respect to
        its own ground point: ``R = I - w J_p N_pp^-1 J_p^T`` (2 x 2, per coordinate). A point seen
        in two images absorbs most of a gross error; scaling by the redundancy brings it back.
        """
        _, _, Jp = jacobians(eo, X[self.point], self.block.c_m, self.image)
        Ninv = np.linalg.inv(ne.N_pp)[self.point]
        h = np.sum((Jp @ Ninv) * Jp, axis=2) * w[:, None]  # diag of w J_p N_pp^-1 J_p^T
        r = np.clip(1.0 - h, 0.05, 1.0)
        return np.sqrt(np.sum(v * v / r, axis=1))

    def refine_points(self, eo, X, sig, cfg, iterations: int = 1) -> np.ndarray:
        """A few Gauss-Newton steps on every point alone, the EO held (3 x 3 per point)."""
        cam = observations.camera(eo)
        for _ in range(iterations):
            X = observations.point_step(
                cam, X, self.image, self.point, self.xy, self.block.c_m, sig, _huber_k(cfg), prior=self.control
            )
        return X

    def refine_points_to(self, eo, X, sig, cfg, tol_m: float = 1e-6, max_iterations: int = 50) -> np.ndarray:
        """:meth:`refine_points` until no point moves by more than ``tol_m`` (or
        ``max_iterations``; each step a Gauss-Newton step of the reweighted problem). A point
        that has stopped moving leaves the steps: most stop after one or two, a few take tens."""
        X = np.array(X, dtype=float)
        active = np.ones(self.p, bool)
        k = _huber_k(cfg)
        cam = observations.camera(eo)
        for _ in range(max_iterations):
            Xa = observations.point_step(
                cam, X, self.image, self.point, self.xy, self.block.c_m, sig, k, solve=active, prior=self.control
            )
            moved = np.abs(Xa - X).max(axis=1) > tol_m
            X = Xa
            active &= moved
            if not active.any():
                break
        return X

    def degenerate_points(self, eo, X, cfg) -> np.ndarray:
        """Points (compact index) behind a camera or outside the depth band of an image."""
        bad_obs = _outside_depth_band(eo, self.image, X[self.point], self.m, cfg.depth_band)
        bad = np.zeros(self.p, bool)
        bad[self.point[bad_obs]] = True
        return bad

    def normal(self, eo, X, sig, cfg) -> tuple[normal.Normal, np.ndarray]:
        """Eq. (8) at ``eo``, ``X`` and the observations' weights (Huber's IRLS weight / sig^2)."""
        N_ee, b_e, N_pp, b_p, N_ep, w = observations.normal_equations(
            eo, X, self.image, self.point, self.xy, self.block.c_m, sig, _huber_k(cfg), self.m, self.p
        )
        N_ee[:, np.arange(6), np.arange(6)] += self.prior_w
        b_e += self.prior_w * _prior_residual(self.block, eo)
        if self.control is not None:  # ground control: a position prior on its points
            i, Xg, wg = self.control
            N_pp[i[:, None], [0, 1, 2], [0, 1, 2]] += wg
            b_p[i] += wg * (Xg - X[i])
        return normal.Normal(N_ee, N_ep, N_pp, b_e, b_p, self.image, self.point), w


def _line_search(pb: Problem, eo, X, dE, dX, cost: float, sig, cfg, extrapolate: bool):
    """The step length along a (damped) Gauss-Newton step: 1 if it lowers the cost, then
    doubled while the cost keeps falling (up to 16); else halved (down to 1/8). ``None``
    if no length lowers the cost. Points are re-intersected (2 GN steps, EO held) at
    each trial, since a linear step moves them along tangents of their rays.
    """

    def trial(a):
        e = eo + a * dE
        Xa = pb.refine_points(e, X + a * dX, sig, cfg)
        return e, Xa, pb.cost(e, Xa, sig, cfg)

    e1, X1, c1 = trial(1.0)
    if np.isfinite(c1) and c1 <= cost:
        best = (1.0, e1, X1, c1)
        a = 1.0
        while extrapolate and a < 16.0:
            e2, X2, c2 = trial(2 * a)
            if not (np.isfinite(c2) and c2 < best[3]):
                break
            a = 2 * a
            best = (a, e2, X2, c2)
        return best
    for a in (0.5, 0.25, 0.125):
        e2, X2, c2 = trial(a)
        if np.isfinite(c2) and c2 <= cost:
            return a, e2, X2, c2
    return None


@dataclass(frozen=True)
class SolverChoice:
    """How one round solves its reduced normal equations (:func:`.normal.choose_solver`)."""

    solver: str
    order: np.ndarray | None
    band: int
    how: str


@dataclass(frozen=True)
class Iterated:
    """The Gauss-Newton iterations of one trial of a round (:func:`_iterate`)."""

    eo: np.ndarray
    X: np.ndarray
    iterations: int
    converged: bool
    bad: np.ndarray  # points that ran away along their rays (the round restarts without them)
    steps: tuple[dict, ...]  # one record per iteration: cost, damping, largest EO step
    solver: SolverChoice | None


def _iterate(pb: Problem, eo, X, sig, cfg: ATConfig, rnd: int, solver: SolverChoice | None) -> Iterated:
    """Damped Gauss-Newton iterations from ``eo, X`` until the step or the cost's change is
    below the tolerances, a point diverges, or ``max_iterations``; ``solver``: the round's
    choice (None: chosen at the first reduction, for the rest of the round)."""
    steps = []
    cost = pb.cost(eo, X, sig, cfg)
    lam = 0.0
    it = 0
    for it in range(1, cfg.max_iterations + 1):
        ne, _ = pb.normal(eo, X, sig, cfg)
        while True:
            nd = normal.damped(ne, lam)
            red = normal.reduce(nd, pb.pattern)
            if solver is None:
                solver = SolverChoice(*normal.choose_solver(cfg.solver, red, pb.m, pb.block.eo_prior[:, :2]))
            dx = normal.solve_reduced(solver.solver, red, red.b_red, solver.order, solver.band)
            dX = normal.back_substitute(nd, red, dx)
            step = _line_search(pb, eo, X, dx.reshape(-1, 6), dX, cost, sig, cfg, extrapolate=lam == 0.0)
            if step is not None:
                alpha, eo_new, X_new, cost_new = step
                dx = dx * alpha
                break
            lam = 1e-4 if lam == 0.0 else lam * 10.0
            if lam > 1e8:
                raise ATError(f"adjustment diverged: no damped step decreases the cost (round {rnd}, iteration {it})")
        d = dx.reshape(-1, 6)
        dpos, dang = float(np.max(np.abs(d[:, :3]))), float(np.max(np.abs(d[:, 3:])))
        rel = (cost - cost_new) / max(cost, 1e-300)
        steps.append(
            {"round": rnd, "iteration": it, "cost": cost_new, "lambda": lam, "max_dpos_m": dpos, "max_dang_rad": dang}
        )
        eo, X, cost = eo_new, X_new, cost_new
        lam = 0.0 if lam <= 1e-4 else lam / 10.0
        bad = pb.degenerate_points(eo, X, cfg)
        if bad.any():  # a point ran away along its rays (wrong matches): it leaves, the round restarts
            return Iterated(eo, X, it, False, bad, tuple(steps), solver)
        if (dpos < cfg.tol_position_m and dang < cfg.tol_angle_rad) or rel < cfg.tol_cost:
            return Iterated(eo, X, it, True, bad, tuple(steps), solver)
    return Iterated(eo, X, it, False, np.zeros(pb.p, bool), tuple(steps), solver)


def _cofactor_method(cfg: ATConfig, m: int, solver: str) -> tuple[str, str]:
    """How the posterior cofactors are computed (:mod:`.cofactor`): ``"dense"``, ``"band"`` or
    ``""`` (not computed), and why not.

    Up to ``AUTO_COVARIANCE_MAX_IMAGES`` images the dense inverse (as it always was); above, the
    banded factor's selected inverse when the solver is the band (1,143 images, band 68: 2.1 s
    where the dense inverse took 22.6 s, equal to 1.1e-8 of each block's scale); a block too wide
    for the band gets the dense inverse only when asked for (``covariance = "yes"``).
    """
    if cfg.covariance == "no":
        return "", "the AT was told not to compute the posterior covariance (covariance = 'no')"
    if m <= AUTO_COVARIANCE_MAX_IMAGES:
        return "dense", ""
    if solver == "band":
        return "band", ""
    if cfg.covariance == "yes":
        return "dense", ""
    return "", (
        f"the AT gives no posterior covariance for blocks of more than {AUTO_COVARIANCE_MAX_IMAGES:,} images "
        f"whose reduced normal matrix is solved as a sparse matrix ({m:,} images here, solver {solver}: "
        "the band is too wide for its selected inverse; covariance = 'yes' computes the dense inverse)"
    )


def _components(block: Block, active: np.ndarray) -> int:
    img, pt = block.image[active], block.point[active]
    g = sp.csr_matrix((np.ones(len(img)), (img, pt)), shape=(block.images, block.n_points))
    adj = (g @ g.T).tocsr()
    seen = np.bincount(img, minlength=block.images) > 0
    n, labels = connected_components(adj[seen][:, seen], directed=False)
    return int(n)


def _image_median(values: np.ndarray, image: np.ndarray, m: int) -> np.ndarray:
    """The median of the finite ``values`` of each image (NaN where there are none)."""
    ok = np.isfinite(values)
    v, img = values[ok], image[ok]
    order = np.lexsort((v, img))
    v = v[order]
    count = np.bincount(img, minlength=m)
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    out = np.full(m, np.nan)
    has = count > 0
    lo = start[has] + (count[has] - 1) // 2
    hi = start[has] + count[has] // 2
    out[has] = 0.5 * (v[lo] + v[hi])
    return out


def _outside_depth_band(eo, image, X_obs, m: int, band: float) -> np.ndarray:
    """Observations whose point is behind the camera or outside ``band`` times the median
    depth of the image's points (an intersection gone astray)."""
    z = depth(eo, X_obs, image)
    zm = _image_median(np.where(z > 0, z, np.nan), image, m)[image]
    return ~(z > 0) | ~(z < band * zm) | ~(z > zm / band)


def initial_points(block: Block, eo: np.ndarray, usable: np.ndarray, cfg: ATConfig):
    """Intersect every point from its ``usable`` observations with ``eo`` (section 3.3).

    Returns ``X (p, 3)``, a mask of points fit to enter the adjustment and the counts
    of those that are not: seen once, rays meeting at less than ``min_ray_angle_deg``,
    or a depth outside ``depth_band`` times the median depth of one of its images
    (behind the camera included): an intersection of short-base rays with GPS/IMU
    attitude errors can land anywhere, and such a point is deferred until the EO is
    adjusted (then intersected again).
    """
    img, pt, xy = block.image[usable], block.point[usable], block.xy_m[usable]
    p = block.n_points
    X, spread = direct_georeferencing(eo, block.c_m, img, pt, xy, p)
    count = np.bincount(pt, minlength=p)
    seen = count > 0
    single = seen & (count < 2)
    narrow = seen & ~single & ~(spread >= np.radians(cfg.min_ray_angle_deg))
    ok = seen & ~single & ~narrow
    o = ok[pt]
    bad_obs = _outside_depth_band(eo, img[o], X[pt[o]], block.images, cfg.depth_band)
    bad = np.zeros(p, bool)
    bad[pt[o][bad_obs]] = True
    ok &= ~bad
    counts = {
        "points_seen_once": int(single.sum()),
        "points_narrow_rays": int(narrow.sum()),
        "points_outside_depth_band": int(bad.sum()),
    }
    return X, ok, counts


def _check_enough(block: Block, in_adj: np.ndarray, active: np.ndarray, cfg: ATConfig, when: str) -> None:
    if in_adj.sum() < 3 or active.sum() < 6:
        raise ATError(
            f"block: too few tie points {when}: {int(in_adj.sum())} ground points with {int(active.sum())} "
            f"observations are seen in two or more images at a ray angle >= {cfg.min_ray_angle_deg} deg "
            f"(need >= 3 points)"
        )


def adjust(block: Block, cfg: ATConfig = ATConfig(), progress=None) -> ATResult:
    """Adjust ``block``; see the module docstring for the method.

    BLAS runs on one thread here: the solves are many and small, and OpenBLAS's
    threads spinning on them made a 13 s adjustment take minutes on 2 cores.
    """
    with threadpool_limits(limits=1, user_api="blas"):
        try:
            return _adjust(block, cfg, progress)
        except np.linalg.LinAlgError as e:
            raise ATError(
                f"block: singular normal equations ({e}): the observations and priors do not determine it "
                "(a single straight strip without attitude priors rolls freely about its axis)"
            ) from None


def _adjust(block: Block, cfg: ATConfig, progress) -> ATResult:
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    all_obs = np.ones(len(block.image), bool)
    X0, in_adj, counts = initial_points(block, block.eo_prior, all_obs, cfg)
    active = in_adj[block.point]
    _check_enough(block, in_adj, active, cfg, "with the GPS/IMU EO")
    per_image = np.bincount(block.image[active], minlength=block.images)
    dropped = {
        "initially": counts,
        "min_ray_angle_deg": cfg.min_ray_angle_deg,
        "depth_band": cfg.depth_band,
        "images_without_observations_initially": [block.names[i] for i in np.flatnonzero(per_image == 0)],
        "points_readmitted": 0,
        "points_diverged": 0,
        "flagged_in_last_round_kept": 0,
        "tracks_dropped_as_merged": 0,
    }
    timings["prepare"] = time.perf_counter() - t_start

    sig = cfg.sigma_image_px * block.pixel_m
    eo = block.eo_prior.copy()
    X = np.where(np.isfinite(X0), X0, 0.0)
    rejected = np.zeros(len(block.image), bool)
    readmitted = np.zeros(block.n_points, bool)  # deferred points brought back (once each)
    history: list = []
    solver: SolverChoice | None = None
    iterations = 0
    cov_skipped = ""
    l2 = replace(cfg, robust="none")
    rnd = 0
    it_last = 0
    sig_est = float("nan")
    for rnd in range(1, cfg.max_rounds + 1):
        rcfg = (
            l2 if rnd == 1 else cfg
        )  # the first round is least squares: far from the solution every residual is large
        t0 = time.perf_counter()
        it_last = 0
        solver = None  # chosen again in each round
        while True:
            pb = Problem(block, in_adj[block.point] & ~rejected)
            _check_enough(block, in_adj, in_adj[block.point] & ~rejected, cfg, "after dropping diverging points")
            r = _iterate(pb, eo, X[pb.points], sig, rcfg, rnd, solver)
            eo, solver = r.eo, r.solver
            history += r.steps
            X[pb.points] = r.X
            it_last += r.iterations
            if r.bad.any():
                in_adj[pb.points[r.bad]] = False
                dropped["points_diverged"] += int(r.bad.sum())
                continue
            if not r.converged or it_last > 3 * cfg.max_iterations:
                raise ATError(f"adjustment did not converge in {cfg.max_iterations} iterations (round {rnd})")
            # the stop criterion watches the EO; each trial refines the points by two steps only,
            # which with Huber's weights leaves them short of the optimum (measured on ci-at: up
            # to 0.9 mm, 2.5e-7 of the cost, found by GTSAM and Theia): the points are taken to
            # it with the EO held
            X[pb.points] = pb.refine_points_to(eo, X[pb.points], sig, rcfg)
            break
        timings[f"round_{rnd}"] = time.perf_counter() - t0
        iterations += it_last
        Xc = X[pb.points]
        # variance component of the image observations
        ne, w = pb.normal(eo, Xc, sig, rcfg)
        v = pb.residuals(eo, Xc)
        omega_i = float(np.sum(w[:, None] * v * v))
        r_total = 2 * len(pb.obs) - 3 * pb.p + (0 if pb.control is None else 3 * len(pb.control[0]))
        r_i = float(r_total)
        red = normal.reduce(ne, pb.pattern)
        Qd = Qp = None
        method, cov_skipped = _cofactor_method(cfg, block.images, solver.solver)
        if method:
            pat = pb.pattern
            t1 = time.perf_counter()
            Qd, Qp = cofactor.eo_cofactor_blocks(red, pat.block_row, pat.block_col, method, solver.order, solver.band)
            timings["cofactors"] = timings.get("cofactors", 0.0) + time.perf_counter() - t1
            r_i = r_total - float(np.sum(6.0 - np.einsum("mii,mi->m", Qd, pb.prior_w)))
        sig_est = sig * np.sqrt(omega_i / max(r_i, 1.0))
        sig_next = sig_est if cfg.estimate_image_sigma else sig
        # outliers against the (re-estimated) image sigma
        new_rej = np.zeros(len(block.image), bool)
        if cfg.reject_k > 0:
            vn = pb.redundancy_scaled(eo, Xc, v, ne, w)
            out = (vn > cfg.reject_k * sig_next) & (vn > cfg.reject_min_px * block.pixel_m)
            # data snooping: per point only the worst observation goes in one round, except
            # in tracks where many are flagged: two physical points merged by wrong matches,
            # dropped whole
            flagged = np.bincount(pb.point[out], minlength=pb.p)
            length = np.bincount(pb.point, minlength=pb.p)
            merged = (flagged >= 3) & (flagged >= cfg.merged_fraction * length)
            worst = np.full(pb.p, -1.0)
            np.maximum.at(worst, pb.point[out], vn[out])
            out = (out & (vn >= worst[pb.point])) | merged[pb.point]
            new_rej[pb.obs[out]] = True
            dropped["tracks_dropped_as_merged"] += int(merged.sum())
        # deferred points, intersected again with the adjusted EO
        Xn, okn, _ = initial_points(block, eo, ~rejected & ~new_rej & ~in_adj[block.point], cfg)
        # a point comes back once: one that left again (it fell below two observations or ran
        # away) would otherwise come back every round and hold the stop criterion off (seen on
        # paper-a-200m-2x500: rounds 7-10 each readmitted the same point, nothing else changed)
        readmit = okn & ~in_adj & ~readmitted
        if progress is not None:
            progress(
                f"round {rnd}: {it_last} iterations, image sigma {sig_est / block.pixel_m:.3f} px "
                f"(used {sig / block.pixel_m:.3f}), rejected {int(new_rej.sum())}, "
                f"points readmitted {int(readmit.sum())}"
            )
        # done when the image sigma is stable, nothing is readmitted and (almost) nothing more
        # is rejected: a last few flagged observations (<= 1 in 10,000) stay in and are reported
        few = new_rej.sum() <= 1e-4 * len(pb.obs)
        done = rnd > 1 and few and not readmit.any() and abs(sig_next / sig - 1.0) <= 0.05
        dropped["flagged_in_last_round_kept"] = int(new_rej.sum()) if done else 0
        if done or rnd == cfg.max_rounds:
            break
        sig = sig_next
        rejected |= new_rej
        X[readmit] = Xn[readmit]
        in_adj |= readmit
        readmitted |= readmit
        dropped["points_readmitted"] += int(readmit.sum())
        # points that fell below two observations leave the adjustment
        still = np.bincount(block.point[in_adj[block.point] & ~rejected], minlength=block.n_points)
        in_adj &= still >= 2
        _check_enough(block, in_adj, in_adj[block.point] & ~rejected, cfg, "after rejecting outliers")
    components = _components(block, in_adj[block.point] & ~rejected)
    per_image = np.bincount(block.image[in_adj[block.point] & ~rejected], minlength=block.images)
    dropped["images_without_observations"] = [block.names[i] for i in np.flatnonzero(per_image == 0)]
    # final statistics of the last solved problem: the loop left its normal equations,
    # residuals and cofactors (ne, w, v, red, Q_ee) unchanged when it stopped
    t0 = time.perf_counter()
    vpv = float(np.sum(w[:, None] * v * v) + np.sum(pb.prior_w * _prior_residual(block, eo) ** 2))
    vpv += pb.control_cost(Xc)
    sigma0 = float(np.sqrt(vpv / r_total)) if r_total > 0 else float("nan")
    eo_cov = X_cov = None
    if Qd is not None:
        eo_cov = sigma0**2 * Qd
        X_cov = np.full((block.n_points, 3, 3), np.nan)
        X_cov[pb.points] = sigma0**2 * normal.point_covariance(ne, red, Qp, pb.pattern)
    timings["statistics"] = time.perf_counter() - t0
    X_out = np.full((block.n_points, 3), np.nan)
    X_out[pb.points] = Xc
    # residuals of every observation whose point was adjusted
    res = np.full((len(block.image), 2), np.nan)
    has = np.isfinite(X_out[block.point, 0])
    res[has] = block.xy_m[has] - project(eo[block.image[has]], X_out[block.point[has]], block.c_m)
    used = np.zeros(len(block.image), bool)
    used[pb.obs] = True
    point_used = np.zeros(block.n_points, bool)
    point_used[pb.points] = True
    timings["total"] = time.perf_counter() - t_start
    return ATResult(
        eo=eo,
        X_w=X_out,
        X0_w=X0,
        eo_cov=eo_cov,
        X_cov=X_cov,
        residual_m=res,
        used=used,
        rejected=rejected,
        point_used=point_used,
        sigma0=sigma0,
        redundancy=float(r_total),
        sigma_image_px=float(sig / block.pixel_m),
        sigma_image_estimated_px=float(sig_est / block.pixel_m),
        iterations=iterations,
        iterations_last=it_last,
        rounds=rnd,
        history=history,
        dropped=dropped,
        components=components,
        solver=f"{solver.solver} (band {solver.band} images after {solver.how} ordering)",
        timings_s=timings,
        covariance_skipped=cov_skipped,
    )
