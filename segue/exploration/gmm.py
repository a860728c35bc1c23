"""A Gaussian mixture over planar poses (x, y, yaw), fitted by weighted EM.

Each component is the product of a 2D Gaussian over the position (full covariance) and an
independent von Mises distribution over the yaw, so the yaw is handled as an angle: its mean is
the circular mean ``atan2(sum w sin, sum w cos)``, its concentration ``kappa`` comes from the mean
resultant length R (Fisher's 1993 approximation of A1^-1), and samples are wrapped to [-pi, pi).
A cluster of yaws around +-pi therefore has its mean at pi, not at 0 as a linear fit would give.

Weighted EM: sample i carries weight w_i >= 0 (the importance sampler passes the pose scores);
the E-step computes responsibilities r_ik as usual, and the M-step uses w_i * r_ik in place of
r_ik. Covariances get ``min_std_m**2`` added to the diagonal so that a component that collapses
on one sample stays a proper distribution.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import i0e, logsumexp

from segue.transforms import wrap_angle

_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class PoseMixture:
    """K components: weights (K,), means_xy (K, 2) [m], covs_xy (K, 2, 2) [m^2],
    mean_yaw (K,) [rad], kappa (K,) (von Mises concentration, 0 = uniform yaw)."""

    weights: np.ndarray
    means_xy: np.ndarray
    covs_xy: np.ndarray
    mean_yaw: np.ndarray
    kappa: np.ndarray

    @property
    def n_components(self) -> int:
        return len(self.weights)

    @property
    def means(self) -> np.ndarray:
        """Component means as poses (K, 3): (x, y, circular-mean yaw)."""
        return np.column_stack([self.means_xy, self.mean_yaw])

    def component_log_pdf(self, poses: np.ndarray) -> np.ndarray:
        """log(pi_k p_k(pose_i)), shape (N, K)."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        d = poses[:, None, :2] - self.means_xy[None, :, :]  # (N, K, 2)
        a = self.covs_xy[:, 0, 0]
        b = self.covs_xy[:, 0, 1]
        c = self.covs_xy[:, 1, 1]
        det = a * c - b * b
        maha = (c * d[..., 0] ** 2 - 2.0 * b * d[..., 0] * d[..., 1] + a * d[..., 1] ** 2) / det
        log_gauss = -0.5 * (maha + np.log(det)) - _LOG_2PI
        k = self.kappa
        log_vm = k * (np.cos(poses[:, 2:3] - self.mean_yaw[None, :]) - 1.0) - (
            _LOG_2PI + np.log(i0e(k)))
        return np.log(np.maximum(self.weights, 1e-300))[None, :] + log_gauss + log_vm

    def log_pdf(self, poses: np.ndarray) -> np.ndarray:
        """Mixture log density at poses (N, 3); shape (N,)."""
        return logsumexp(self.component_log_pdf(poses), axis=1)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` poses (n, 3) drawn from the mixture, yaw wrapped to [-pi, pi)."""
        if n <= 0:
            return np.zeros((0, 3))
        w = self.weights / self.weights.sum()
        comp = rng.choice(self.n_components, size=n, p=w)
        out = np.empty((n, 3))
        for k in range(self.n_components):
            idx = np.nonzero(comp == k)[0]
            if len(idx) == 0:
                continue
            L = np.linalg.cholesky(self.covs_xy[k])
            out[idx, :2] = self.means_xy[k] + rng.standard_normal((len(idx), 2)) @ L.T
            out[idx, 2] = rng.vonmises(self.mean_yaw[k], self.kappa[k], size=len(idx))
        out[:, 2] = wrap_angle(out[:, 2])
        return out


def kappa_from_resultant(R: np.ndarray | float, max_kappa: float = 200.0) -> np.ndarray:
    """von Mises concentration with mean resultant length R (Fisher 1993, A1 inverse)."""
    R = np.clip(np.asarray(R, dtype=np.float64), 0.0, 1.0 - 1e-9)
    low = 2.0 * R + R**3 + 5.0 * R**5 / 6.0
    mid = -0.4 + 1.39 * R + 0.43 / (1.0 - R)
    Rh = np.maximum(R, 0.85)  # the high branch is only used for R >= 0.85
    high = 1.0 / (Rh**3 - 4.0 * Rh**2 + 3.0 * Rh)
    k = np.where(R < 0.53, low, np.where(R < 0.85, mid, high))
    return np.clip(k, 0.0, max_kappa)


def fit_pose_mixture(
    poses: np.ndarray,
    weights: np.ndarray | None,
    n_components: int,
    rng: np.random.Generator,
    max_iter: int = 50,
    tol: float = 1e-4,
    min_std_m: float = 0.05,
    max_kappa: float = 200.0,
) -> PoseMixture:
    """Fit a :class:`PoseMixture` to poses (N, 3) with sample weights (N,) >= 0 by weighted EM.

    Components are seeded by weighted k-means++ on the positions. Samples with zero weight do not
    influence the fit; if every weight is zero (or ``weights`` is None) all count equally. The
    number of components is reduced to the number of distinct positively weighted samples when
    there are fewer.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    n = len(poses)
    if n == 0:
        raise ValueError("fit_pose_mixture: no poses")
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if len(w) != n:
        raise ValueError(f"fit_pose_mixture: {len(w)} weights for {n} poses")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("fit_pose_mixture: weights must be finite and >= 0")
    if w.sum() <= 0:
        w = np.ones(n)
    keep = w > 0
    poses, w = poses[keep], w[keep] / w[keep].sum()
    distinct = len(np.unique(np.round(poses[:, :2], 9), axis=0))
    K = max(1, min(int(n_components), distinct))
    xy, yaw = poses[:, :2], poses[:, 2]

    centers = _kmeanspp(xy, w, K, rng)
    d2 = np.sum((xy[:, None, :] - centers[None, :, :]) ** 2, axis=2)
    resp = np.zeros((len(xy), K))
    resp[np.arange(len(xy)), np.argmin(d2, axis=1)] = 1.0

    mix = _m_step(xy, yaw, w, resp, min_std_m, max_kappa)
    prev = -np.inf
    for _ in range(max_iter):
        comp = mix.component_log_pdf(poses)
        log_norm = logsumexp(comp, axis=1)
        resp = np.exp(comp - log_norm[:, None])
        ll = float(np.sum(w * log_norm))
        mix = _m_step(xy, yaw, w, resp, min_std_m, max_kappa)
        if abs(ll - prev) < tol * max(1.0, abs(ll)):
            break
        prev = ll
    return mix


def _kmeanspp(xy: np.ndarray, w: np.ndarray, K: int, rng: np.random.Generator) -> np.ndarray:
    centers = [xy[rng.choice(len(xy), p=w)]]
    for _ in range(1, K):
        d2 = np.min(np.sum((xy[:, None, :] - np.asarray(centers)[None]) ** 2, axis=2), axis=1)
        p = w * d2
        if p.sum() <= 0:
            break
        centers.append(xy[rng.choice(len(xy), p=p / p.sum())])
    return np.asarray(centers)


def _m_step(xy: np.ndarray, yaw: np.ndarray, w: np.ndarray, resp: np.ndarray, min_std_m: float,
            max_kappa: float) -> PoseMixture:
    wr = w[:, None] * resp  # (N, K)
    nk = wr.sum(axis=0)
    alive = nk > 1e-12
    wr, nk = wr[:, alive], nk[alive]
    K = len(nk)
    means = (wr.T @ xy) / nk[:, None]
    covs = np.empty((K, 2, 2))
    reg = (min_std_m**2) * np.eye(2)
    for k in range(K):
        d = xy - means[k]
        covs[k] = (wr[:, k, None] * d).T @ d / nk[k] + reg
    c = (wr.T @ np.cos(yaw)) / nk
    s = (wr.T @ np.sin(yaw)) / nk
    mean_yaw = np.arctan2(s, c)
    kappa = kappa_from_resultant(np.hypot(c, s), max_kappa)
    return PoseMixture(nk / nk.sum(), means, covs, mean_yaw, kappa)
