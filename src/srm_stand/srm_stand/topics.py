"""Every topic of the srm-stand node graph: name, message type and QoS (docs/topics.md).

One table for the nodes (their publishers and subscriptions), the recorder (which subscribes
to all of them up front, before any publisher exists), the Foxglove bridge, the launcher
(start-up barrier and end-to-end accounting) and the run report. This module never imports
rclpy (nor numpy: the launcher imports it); :func:`srm_stand.base_node.qos_profile` turns a
:class:`Topic` into a ``QoSProfile``. The stand names equal those of :mod:`srm_stand.bag_io`
(the canonical bag layout), which a test checks.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    'ANALYSIS_EVENTS',
    'ANALYSIS_MEAN_PRESSURE',
    'ANALYSIS_RESPONSE',
    'ANALYSIS_SPECTRUM',
    'ANALYSIS_STATUS',
    'ANALYSIS_TOPICS',
    'CLOCK',
    'DIAGNOSTICS',
    'FLIGHT_PATH',
    'FLIGHT_STATE',
    'FLIGHT_SUMMARY',
    'FLIGHT_TOPICS',
    'FOXGLOVE_TOPICS',
    'PROBE',
    'READY',
    'REPLAY_STATUS',
    'STAND_FIRING',
    'STAND_PRESSURE',
    'STAND_PRESSURE_BLOCK',
    'STAND_THRUST',
    'STAND_THRUST_BLOCK',
    'STAND_TOPICS',
    'TOPICS',
    'Topic',
    'topic',
]


@dataclass(frozen=True)
class Topic:
    """One topic: name, type (``pkg/msg/Name``), QoS and the node that publishes it.

    Attributes
    ----------
    name : str
        Absolute topic name.
    type : str
        ROS 2 message type, ``package/msg/Name``.
    reliable : bool
        RELIABLE (True) or BEST_EFFORT reliability.
    transient_local : bool
        TRANSIENT_LOCAL (latched) durability, else VOLATILE.
    depth : int
        Keep-last history depth of the publisher.
    publisher : str
        Launcher name of the node publishing it (``replay``, ``analysis``, ``flight``).
    """

    name: str
    type: str
    reliable: bool = True
    transient_local: bool = False
    depth: int = 100
    publisher: str = ''


# -- stand (replay node, or a live DAQ publishing the same topics) ----------------------------
STAND_PRESSURE_BLOCK = Topic('/stand/pressure/block', 'srm_interfaces/msg/SampleBlock', publisher='replay')
STAND_THRUST_BLOCK = Topic('/stand/thrust/block', 'srm_interfaces/msg/SampleBlock', publisher='replay')
STAND_PRESSURE = Topic('/stand/pressure', 'sensor_msgs/msg/FluidPressure', depth=1000, publisher='replay')
STAND_THRUST = Topic('/stand/thrust', 'geometry_msgs/msg/WrenchStamped', depth=1000, publisher='replay')
STAND_FIRING = Topic('/stand/firing', 'srm_interfaces/msg/FiringInfo', transient_local=True, depth=1,
                     publisher='replay')
CLOCK = Topic('/clock', 'rosgraph_msgs/msg/Clock', depth=100, publisher='replay')
# depth 10: two statuses published within one acknowledgement round trip (a state change and the
# periodic one) must both reach the recorder; a late subscriber gets the last 10 (the newest last)
REPLAY_STATUS = Topic('/stand/replay/status', 'srm_interfaces/msg/ReplayStatus', transient_local=True,
                      depth=10, publisher='replay')

# -- analysis node ------------------------------------------------------------------------------
ANALYSIS_SPECTRUM = Topic('/analysis/spectrum', 'srm_interfaces/msg/Spectrum', publisher='analysis')
ANALYSIS_STATUS = Topic('/analysis/status', 'srm_interfaces/msg/InstabilityStatus', publisher='analysis')
ANALYSIS_EVENTS = Topic('/analysis/events', 'srm_interfaces/msg/InstabilityEvent', transient_local=True,
                        publisher='analysis')
ANALYSIS_MEAN_PRESSURE = Topic('/analysis/mean_pressure', 'sensor_msgs/msg/FluidPressure',
                               publisher='analysis')
ANALYSIS_RESPONSE = Topic('/analysis/response', 'srm_interfaces/msg/ResponsePrediction',
                          publisher='analysis')
DIAGNOSTICS = Topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', publisher='analysis')

# -- flight node --------------------------------------------------------------------------------
FLIGHT_STATE = Topic('/flight/state', 'srm_interfaces/msg/FlightState', publisher='flight')
FLIGHT_PATH = Topic('/flight/path', 'nav_msgs/msg/Path', depth=10, publisher='flight')
FLIGHT_SUMMARY = Topic('/flight/summary', 'srm_interfaces/msg/FlightSummary', transient_local=True, depth=1,
                       publisher='flight')

# -- graph bookkeeping (hidden: not recorded, not served) ----------------------------------------
#: Readiness reports of the nodes (start-up barrier), JSON in std_msgs/String, one latched sample per node.
READY = Topic('/_srm/ready', 'std_msgs/msg/String', transient_local=True, depth=1)
#: Data-path probes of the start-up barrier: the replay (or acquisition) node publishes its name here
#: while it waits; every node lists the senders it heard in its readiness report, so a report
#: proves that a message of the sender really reached that node (TCP/TLS connection up), not only
#: that discovery matched the endpoints.
PROBE = Topic('/_srm/probe', 'std_msgs/msg/String', depth=10)

STAND_TOPICS: tuple[Topic, ...] = (STAND_PRESSURE_BLOCK, STAND_THRUST_BLOCK, STAND_PRESSURE, STAND_THRUST,
                                   STAND_FIRING, CLOCK, REPLAY_STATUS)
ANALYSIS_TOPICS: tuple[Topic, ...] = (ANALYSIS_SPECTRUM, ANALYSIS_STATUS, ANALYSIS_EVENTS,
                                      ANALYSIS_MEAN_PRESSURE, ANALYSIS_RESPONSE, DIAGNOSTICS)
FLIGHT_TOPICS: tuple[Topic, ...] = (FLIGHT_STATE, FLIGHT_SUMMARY, FLIGHT_PATH)
#: name -> topic, every topic of docs/topics.md
TOPICS: dict[str, Topic] = {t.name: t for t in (*STAND_TOPICS, *ANALYSIS_TOPICS, *FLIGHT_TOPICS)}
#: Topics the Foxglove bridge serves by default (all of ours but /clock).
FOXGLOVE_TOPICS: tuple[str, ...] = tuple(
    t.name for t in (STAND_PRESSURE_BLOCK, STAND_THRUST_BLOCK, STAND_PRESSURE, STAND_THRUST, STAND_FIRING,
                     REPLAY_STATUS, *ANALYSIS_TOPICS[:-1], *FLIGHT_TOPICS, DIAGNOSTICS))


def topic(name: str) -> Topic:
    """The :class:`Topic` called ``name``; KeyError naming it if it is not one of ours."""
    try:
        return TOPICS[name]
    except KeyError:
        raise KeyError(f'{name} is not a topic of the srm-stand graph (docs/topics.md)') from None
