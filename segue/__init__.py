"""segue: Semantic Guided Exploration (SeGuE) for mobile robots.

Layers (a lower one never imports a higher one):
  segue._core / segue.core   C++ core (view masks, pose scoring, fusion, occupancy) and its facade
  segue.grid, segue.config   grid conventions, Config dataclass helpers, registries
  segue.perception           feature extractors (dinov2, simulated) and the ADE20K head
  segue.mapping              semantic map, projection, metrics, map files
  segue.exploration          samplers, scores, strategies (segue, noscore, frontier, rrg-nbv)
  segue.sim                  headless simulator and move_base-like navigation
  segue.episode, segue.eval  in-process wiring and the paper's evaluation
  segue.ros                  the only place that imports rospy
"""

__version__ = "0.1.0"

# The compiled core (segue._core) lives in the build's devel (or install) space, the Python
# sources in the checkout. When the checkout's `segue` is imported first (running from the
# repository root), extend the package path with every other `segue` folder on sys.path so that
# segue._core is still found.
from pkgutil import extend_path as _extend_path

__path__ = _extend_path(__path__, __name__)
del _extend_path
