"""Hand-computable pieces for the metric tests (test_metrics.py, test_eval.py)."""
import numpy as np

from segue.perception.heads import LinearHead


def one_hot_head():
    """Feature x in R^2 -> logits (x0, x1, 0, ..., 0): easy to compute by hand."""
    w = np.zeros((150, 2), np.float32)
    w[0, 0] = 1.0
    w[1, 1] = 1.0
    return LinearHead(w, np.zeros(150, np.float32))


def entropy_of(logits):
    z = np.asarray(logits, float) - max(logits)
    p = np.exp(z) / np.exp(z).sum()
    return float(-(p * np.log(p)).sum())
