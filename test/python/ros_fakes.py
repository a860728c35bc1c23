"""TEST DOUBLES for pytests of the rospy node classes (not product code): no ROS master.

``install(monkeypatch)`` replaces rospy's Publisher, Subscriber, Service, ServiceProxy, Timer,
on_shutdown, signal_shutdown, get_param and wait_for_service, message_filters' Subscriber,
tf2_ros' TransformListener and the master lookup of tf2_ros' Buffer with recording fakes, and
starts ROS time (``FakeRos.set_time``), so a node class can be built and its callbacks called
directly. Messages are the real genpy classes.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import message_filters
import rosgraph.masterapi
import rospy
import rospy.rostime
import tf2_ros


class FakePublisher:
    def __init__(self, registry, name, data_class=None, *args, **kwargs) -> None:
        self.name = name
        self.data_class = data_class
        self.msgs: list = []
        registry.setdefault(name, []).append(self)

    def publish(self, msg) -> None:
        self.msgs.append(msg)

    def get_num_connections(self) -> int:
        return 1  # every "only while someone subscribes" output is exercised

    def unregister(self) -> None:
        pass


class FakeSubscriber:
    def __init__(self, registry, name, data_class=None, callback=None, *args, **kwargs) -> None:
        self.name = name
        self.callback = callback
        registry.setdefault(name, []).append(self)
        self.impl = None

    def unregister(self) -> None:
        pass

    def registerCallback(self, cb, *args):  # message_filters.SimpleFilter API  # noqa: N802
        self.callback = cb


class FakeService:
    def __init__(self, registry, name, service_class=None, handler=None, *args, **kwargs) -> None:
        self.name = name
        self.handler = handler
        registry[name] = self

    def shutdown(self, reason: str = "") -> None:
        pass


class FakeTimer:
    def __init__(self, registry, period, callback, *args, **kwargs) -> None:
        self.period = period
        self.callback = callback
        registry.append(self)

    def shutdown(self) -> None:
        pass


@dataclass
class FakeRos:
    publishers: dict = field(default_factory=dict)
    subscribers: dict = field(default_factory=dict)
    services: dict = field(default_factory=dict)
    timers: list = field(default_factory=list)
    shutdown_hooks: list = field(default_factory=list)
    shutdown_reasons: list = field(default_factory=list)
    params: dict = field(default_factory=dict)
    #: service name -> callable answering ServiceProxy calls (missing: ServiceException)
    service_handlers: dict = field(default_factory=dict)

    def set_time(self, t_s: float) -> None:
        rospy.rostime._set_rostime(rospy.Time.from_sec(t_s))

    def published(self, name: str) -> list:
        return [m for p in self.publishers.get(name, []) for m in p.msgs]


def install(monkeypatch) -> FakeRos:
    ros = FakeRos()
    monkeypatch.setattr(rospy, "Publisher",
                        lambda name, *a, **k: FakePublisher(ros.publishers, name, *a, **k))
    monkeypatch.setattr(rospy, "Subscriber",
                        lambda name, *a, **k: FakeSubscriber(ros.subscribers, name, *a, **k))
    monkeypatch.setattr(message_filters, "Subscriber",
                        lambda name, *a, **k: FakeSubscriber(ros.subscribers, name, *a, **k))
    monkeypatch.setattr(rospy, "Service",
                        lambda name, *a, **k: FakeService(ros.services, name, *a, **k))
    monkeypatch.setattr(rospy, "Timer", lambda period, cb, *a, **k: FakeTimer(ros.timers, period,
                                                                               cb, *a, **k))
    monkeypatch.setattr(rospy, "on_shutdown", ros.shutdown_hooks.append)
    monkeypatch.setattr(rospy, "signal_shutdown", ros.shutdown_reasons.append)
    monkeypatch.setattr(rospy, "get_param", lambda name, default=None: ros.params.get(name,
                                                                                       default))

    def wait_for_service(name, timeout=None):
        if name not in ros.service_handlers:
            raise rospy.ROSException(f"timeout exceeded while waiting for service {name}")

    monkeypatch.setattr(rospy, "wait_for_service", wait_for_service)

    class Proxy:
        def __init__(self, name, *a, **k) -> None:
            self.name = name

        def __call__(self, *args, **kwargs):
            h = ros.service_handlers.get(self.name)
            if h is None:
                raise rospy.ServiceException(f"service [{self.name}] unavailable")
            return h(*args, **kwargs)

    monkeypatch.setattr(rospy, "ServiceProxy", Proxy)
    monkeypatch.setattr(tf2_ros, "TransformListener", lambda *a, **k: None)

    class NoMaster:  # tf2_ros.Buffer asks the master whether ~tf2_frames exists
        def __init__(self, *a, **k) -> None:
            pass

        def lookupService(self, *a, **k):  # noqa: N802
            raise rosgraph.masterapi.Error("no master in this test")

    monkeypatch.setattr(rosgraph.masterapi, "Master", NoMaster)
    # ROS time: set by the test (restored afterwards)
    monkeypatch.setattr(rospy.rostime, "_rostime_initialized", True)
    monkeypatch.setattr(rospy.rostime, "_rostime_current", rospy.Time(0))
    return ros
