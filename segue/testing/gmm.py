"""Plain per-component densities of a ``segue.exploration.gmm.PoseMixture``: the reference that
its vectorised ``component_log_pdf`` is tested against.

Written the textbook way, one component at a time: the 2D Gaussian through a Cholesky solve, the
von Mises density through ``i0e`` (``I0(k) = i0e(k) exp(k)``, stable for large k).
"""
from __future__ import annotations

import numpy as np
from scipy.special import i0e

from segue.exploration.gmm import PoseMixture

_LOG_2PI = float(np.log(2.0 * np.pi))


def gauss_log_pdf(xy: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """log N(xy; mean, cov) of points (N, 2); shape (N,)."""
    d = xy - mean
    L = np.linalg.cholesky(cov)
    z = np.linalg.solve(L, d.T)
    maha = np.sum(z * z, axis=0)
    log_det = 2.0 * np.sum(np.log(np.diag(L)))
    return -0.5 * (maha + log_det) - _LOG_2PI


def vonmises_log_pdf(theta: np.ndarray, mu: float, kappa: float) -> np.ndarray:
    """log(exp(k cos(t - mu)) / (2 pi I0(k))) of angles (N,)."""
    return kappa * (np.cos(theta - mu) - 1.0) - _LOG_2PI - np.log(i0e(kappa))


def component_log_pdf(mixture: PoseMixture, poses: np.ndarray) -> np.ndarray:
    """log(pi_k p_k(pose_i)), shape (N, K), one component at a time."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    cols = [np.log(mixture.weights[k])
            + gauss_log_pdf(poses[:, :2], mixture.means_xy[k], mixture.covs_xy[k])
            + vonmises_log_pdf(poses[:, 2], float(mixture.mean_yaw[k]), float(mixture.kappa[k]))
            for k in range(mixture.n_components)]
    return np.stack(cols, axis=1).reshape(len(poses), mixture.n_components)
