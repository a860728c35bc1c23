"""The one rosparam loader: a node's private parameters -> its Config dataclass.

Every rospy node of segue describes its parameters as one frozen dataclass (nesting the
algorithm Configs it runs, e.g. ``SimNodeConfig.navigation: NavigationConfig``); the rosparam
names are the field names, nested configs are sub-namespaces (``~navigation/planner/...``), and
the dataclass field defaults are the only defaults. A private parameter that no field reads is an
error naming the valid ones (a typo never falls back to a default silently)::

    config = load_private_config(SimNodeConfig)      # reads ~ of the running node
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeVar

import rospy

from segue.config import ConfigError, from_dict

T = TypeVar("T")


def load_config(cls: type[T], values: Mapping[str, Any] | None, where: str = "") -> T:
    """Build ``cls`` from a parameter mapping (as returned by ``rospy.get_param(ns)``).

    No parameter server is needed: tests pass plain dicts. Raises :class:`ConfigError` naming the
    namespace and the field for unknown names, wrong types or bad values.
    """
    if values is not None and not isinstance(values, Mapping):
        raise ConfigError(f"{where}: expected a parameter namespace, got {values!r}")
    return from_dict(cls, dict(values or {}), where)


def load_private_config(cls: type[T]) -> T:
    """Build ``cls`` from the running node's private namespace ``~``."""
    name = rospy.get_name()
    values = rospy.get_param("~", {})
    return load_config(cls, values, name)


def exit_after_shutdown(code: int = 0) -> None:
    """End the process once rospy has shut down, without waiting for rospy's own threads.

    rospy's queued publishers run one non-daemon thread per subscriber connection; one blocked
    on a peer that stopped reading keeps the interpreter from exiting, and roslaunch escalates
    to SIGKILL after 15 s (seen with the sim node's image topics). Shutdown hooks have run by the
    time ``rospy.spin()`` returns, so nothing is lost by leaving at once.
    """
    import os
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
