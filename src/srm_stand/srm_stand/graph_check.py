"""Start-up barrier and end-to-end accounting of the node graph (no rclpy here).

Every node of the graph reports, on the hidden latched topic ``/_srm/ready``
(:data:`srm_stand.topics.READY`), how many endpoints each of its publishers and
subscriptions is matched with (:func:`srm_stand.base_node.GraphNode.readiness`). The
replay (:mod:`srm_stand.replay_node`) starts playing only when :func:`barrier_missing` finds
nothing missing: every node it waits for has reported, every publisher in the graph is
matched with every node of the graph that subscribes to its topic (plus the extra
subscribers the user asked for), every such subscription is matched with every publisher of
its topic, the recorder (when there is one) is subscribed to every published topic, and
every node that subscribes to a topic of the replay has received one of the replay's
data-path probes (``/_srm/probe``; the report's ``heard`` list). Matched counts come from
discovery, which in the lab mode travels through the discovery server; the probe proves that
a message of the replay's participant really reached the subscriber's (with ``--tls`` the
TCP + TLS connection between the two hosts is set up only after discovery matched them).
Each report carries its graph's id (``SRM_GRAPH_ID``, set by the launcher for every node
it starts, :func:`graph_id`): the barrier counts the reports of its own launcher's nodes and
of the nodes named in ``graph_wait_nodes`` (another launcher's, in the lab-network mode), so any
other node in the same ROS domain (a second ``srm run``, or a graph still shutting down) is
named in a warning instead of being waited for (``GraphNode.own_graph_report``).
A node that is still going to subscribe (the recorder's named topics, subscribed when their
publisher is discovered) reports those topics with 0 matched publishers.

At the end the launcher merges the per-node counts (published, consumed) with the recorded
counts into one table (:func:`account`), and every difference is a problem that makes
``srm run`` / ``srm demo`` exit non-zero.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from srm_stand.network import ENV_TLS

__all__ = ['GRAPH_ID_ENV', 'Row', 'account', 'barrier_missing', 'barrier_timeout_message', 'check_remaps',
           'format_table', 'graph_id', 'hidden', 'parse_remaps_args', 'parse_report']

#: rclpy's own topics: not part of the graph's accounting
INTERNAL_TOPICS = ('/rosout', '/parameter_events')


def hidden(topic: str) -> bool:
    """True for hidden topics (a name part starting with ``_``) and rclpy's own topics."""
    return topic in INTERNAL_TOPICS or any(part.startswith('_') for part in topic.split('/'))


#: environment variable holding the id of the graph a node belongs to ('' = started alone)
GRAPH_ID_ENV = 'SRM_GRAPH_ID'


def graph_id() -> str:
    """Id of this process's graph (``$SRM_GRAPH_ID``, set by the launcher), '' for a node started alone."""
    return os.environ.get(GRAPH_ID_ENV, '')


def parse_report(text: str) -> dict[str, Any]:
    """A readiness report (JSON ``{"node", "graph", "pubs", "subs"}``); ValueError if malformed."""
    data = json.loads(text)
    if not isinstance(data, dict) or not isinstance(data.get('node'), str):
        raise ValueError('readiness report without a node name')
    data.setdefault('graph', '')
    data.setdefault('pubs', {})
    data.setdefault('subs', {})
    return data


def barrier_missing(reports: Mapping[str, Mapping[str, Any]], wait_nodes: Sequence[str], *,
                    recorder: str = '', extra: Mapping[str, int] | None = None,
                    prober: str = '') -> list[str]:
    """What the start-up barrier still waits for (empty = play).

    Parameters
    ----------
    reports : mapping
        Node name -> latest readiness report (``pubs``/``subs``: topic -> matched count).
    wait_nodes : sequence of str
        Nodes that must have reported.
    recorder : str
        Name of the recorder node ('' = none): it must subscribe to every published topic.
    extra : mapping, optional
        Topic -> number of subscribers outside the graph to wait for as well.
    prober : str
        Name of the node that sends data-path probes ('' = none, matched counts only):
        every node subscribing to one of its published topics must list it in ``heard``
        (reports without a ``heard`` list, from nodes that do not take probes, are exempt).

    Returns
    -------
    list of str
        One short phrase per missing item, e.g. ``flight: /stand/thrust matched 0 of 1 publishers``.
    """
    missing = [f'{n} not up' for n in wait_nodes if n not in reports]
    pubs: dict[str, list[str]] = {}
    subs: dict[str, list[str]] = {}
    for node, rep in reports.items():
        for t in rep.get('pubs', {}):
            pubs.setdefault(t, []).append(node)
        for t in rep.get('subs', {}):
            subs.setdefault(t, []).append(node)
    extra = dict(extra or {})
    for t in sorted(pubs):
        for p in pubs[t]:
            need_nodes = [s for s in subs.get(t, []) if s != p]
            need = len(need_nodes) + extra.get(t, 0)
            have = int(reports[p]['pubs'][t])
            if have < need:
                who = ', '.join(need_nodes + ([f'{extra[t]} extra'] if extra.get(t) else []))
                missing.append(f'{p}: {t} matched {have} of {need} subscribers ({who})')
        if recorder and recorder in reports and recorder not in subs.get(t, []):
            missing.append(f'{recorder}: not subscribed to {t}')
    for t in sorted(subs):
        for s in subs[t]:
            need = len([p for p in pubs.get(t, []) if p != s])
            have = int(reports[s]['subs'][t])
            if have < need:
                missing.append(f'{s}: {t} matched {have} of {need} publishers')
    if prober in reports:
        for s in sorted(reports):
            heard = reports[s].get('heard')
            if s == prober or heard is None or prober in heard:
                continue
            shared = sorted(t for t in reports[s].get('subs', {}) if prober in pubs.get(t, []))
            if shared:
                missing.append(f'{s}: no data-path probe from {prober} received yet (subscribes to '
                               f'{shared[0]}{" and more" if len(shared) > 1 else ""}: connection not up)')
    for t, n in sorted(extra.items()):
        if t not in pubs:
            missing.append(f'{t}: not published (asked to wait for {n} subscriber(s))')
    return missing


def barrier_timeout_message(timeout: float, missing: Sequence[str], *,
                            env: Mapping[str, str] | None = None) -> str:
    """The one line of a start-up barrier that gave up after ``timeout`` s on ``missing``.

    In the lab mode with TLS (``SRM_TLS`` set) a node that is not up at all gets a hint: Fast
    DDS 2.14 over TCP + TLS now and then never discovers one node (docs/network.md), and
    running the same command again works.
    """
    text = f'start-up barrier: not ready after {timeout:g} s: ' + '; '.join(missing)
    env = os.environ if env is None else env
    if env.get(ENV_TLS, '').strip() and any(m.endswith(' not up') for m in missing):
        text += (' (over TCP + TLS a node is now and then never discovered, a known Fast DDS defect: '
                 'run the same command again; docs/network.md)')
    return text


@dataclass
class Row:
    """One topic of the accounting table."""

    topic: str
    published: int | None = None
    recorded: int | None = None
    #: consumer node -> messages it took
    consumed: dict[str, int] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)


def account(published: Mapping[str, Mapping[str, int]], recorded: Mapping[str, int] | None,
            consumed: Mapping[str, Mapping[str, int]]) -> list[Row]:
    """Per-topic accounting: every published message recorded and consumed, else a problem.

    Parameters
    ----------
    published : mapping
        Node -> topic -> messages published.
    recorded : mapping or None
        Topic -> messages in the recording (None: no recorder in the graph).
    consumed : mapping
        Node -> topic -> messages it took (the analysis and flight nodes).

    Returns
    -------
    list of Row
        Sorted by topic; ``Row.problems`` lists what was lost (empty = complete).
    """
    rows: dict[str, Row] = {}
    for counts in published.values():
        for t, n in counts.items():
            if hidden(t):
                continue
            row = rows.setdefault(t, Row(t, 0))
            row.published = (row.published or 0) + int(n)
    for t, n in (recorded or {}).items():
        if hidden(t):
            continue
        rows.setdefault(t, Row(t)).recorded = int(n)
    for node, counts in consumed.items():
        for t, n in counts.items():
            if not hidden(t):
                rows.setdefault(t, Row(t)).consumed[node] = int(n)
    for row in rows.values():
        pub, rec = row.published, row.recorded or 0
        # (a topic recorded but published by no node of ours is someone else's: not accounted)
        if recorded is not None and pub is not None and rec != pub:
            what = f'{pub - rec} lost' if rec < pub else 'more than published'
            row.problems.append(f'{row.topic}: published {pub}, recorded {rec} ({what})')
        for node, n in row.consumed.items():
            if pub is not None and n != pub:
                row.problems.append(f'{row.topic}: published {pub}, {node} consumed {n}')
    return [rows[t] for t in sorted(rows)]


def format_table(rows: Sequence[Row]) -> list[str]:
    """The accounting table as text lines (topic, published, recorded, consumed, status)."""
    def cell(v: int | None) -> str:
        return '-' if v is None else str(v)

    head = ('topic', 'published', 'recorded', 'consumed', '')
    body = [(r.topic, cell(r.published), cell(r.recorded),
             ', '.join(f'{n} {node}' for node, n in sorted(r.consumed.items())) or '-',
             'LOST' if r.problems else 'ok') for r in rows]
    widths = [max(len(x[i]) for x in (head, *body)) for i in range(5)]
    return ['  '.join(c.ljust(w) if i in (0, 3) else c.rjust(w) if i < 4 else c
                      for i, (c, w) in enumerate(zip(line, widths, strict=True))).rstrip()
            for line in (head, *body)]


def parse_remaps_args(ros_args: Sequence[str]) -> list[tuple[str, str]]:
    """The topic remaps (``-r``/``--remap from:=to``) of forwarded ``--ros-args`` (node-specific and
    ``__node``/``__ns`` rules left out)."""
    pairs = []
    args = list(ros_args)
    for i, a in enumerate(args[:-1]):
        if a in ('-r', '--remap'):
            rule = args[i + 1]
            if ':=' not in rule:
                continue
            src, dst = rule.split(':=', 1)
            if src.startswith('__') or ':' in src:  # __node, __ns, or node:from
                continue
            pairs.append((src, dst))
    return pairs


def _abs_name(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def check_remaps(remaps: Sequence[tuple[str, str]], known: Mapping[str, str]) -> tuple[list[str], list[str]]:
    """Errors and warnings of topic remaps applied to every node of the graph.

    Parameters
    ----------
    remaps : sequence of (from, to)
        Topic remaps (:func:`parse_remaps_args`).
    known : mapping
        Topic -> type of every topic the graph will use (the bag's and :mod:`srm_stand.topics`).

    Returns
    -------
    (errors, warnings) : lists of str
        Errors: a remap onto an existing topic of another type, or two topics onto one.
        Warnings: a remap of a topic that is neither in the bag nor in the graph.
    """
    errors: list[str] = []
    warnings: list[str] = []
    moved = {_abs_name(s): _abs_name(d) for s, d in remaps}
    targets: dict[str, list[str]] = {}
    for src, dst in moved.items():
        if src not in known:
            warnings.append(f'remap {src}:={dst}: no topic {src} in the bag or the graph; '
                            'the remap does nothing')
            continue
        targets.setdefault(dst, []).append(src)
    for dst, srcs in sorted(targets.items()):
        stays = dst in known and dst not in moved  # an existing topic that keeps its name
        if stays and known[dst] != known[srcs[0]]:
            errors.append(f'remap {srcs[0]}:={dst}: {dst} is already a topic of type {known[dst]}, '
                          f'{srcs[0]} is {known[srcs[0]]}')
        elif stays or len(srcs) > 1:
            names = ', '.join(srcs + ([dst] if stays else []))
            errors.append(f'remap onto {dst}: {names} would be merged into one topic')
    return errors, warnings
