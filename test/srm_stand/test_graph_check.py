"""Start-up barrier, accounting and remap checks of the live graph (plain logic, no ROS)."""

from __future__ import annotations

import json

import pytest

from srm_stand.graph_check import (
    GRAPH_ID_ENV,
    account,
    barrier_missing,
    barrier_timeout_message,
    check_remaps,
    format_table,
    graph_id,
    hidden,
    parse_remaps_args,
    parse_report,
)


def _rep(pubs: dict[str, int] | None = None, subs: dict[str, int] | None = None) -> dict:
    return {'pubs': pubs or {}, 'subs': subs or {}}


def test_barrier_waits_for_every_node_and_match() -> None:
    reports = {'replay_node': _rep({'/stand/pressure/block': 2, '/stand/thrust': 1})}
    missing = barrier_missing(reports, ['recorder', 'analysis_node', 'flight'], recorder='recorder')
    assert missing == ['recorder not up', 'analysis_node not up', 'flight not up']


def test_barrier_names_the_unmatched_subscription_and_publisher() -> None:
    reports = {
        'replay_node': _rep({'/stand/pressure/block': 2, '/stand/thrust': 1}),
        'recorder': _rep(subs={'/stand/pressure/block': 1, '/stand/thrust': 1, '/flight/state': 0}),
        'analysis_node': _rep(subs={'/stand/pressure/block': 1}),
        'flight': _rep({'/flight/state': 0}, {'/stand/thrust': 0}),
    }
    missing = barrier_missing(reports, ['recorder', 'analysis_node', 'flight'], recorder='recorder')
    assert 'flight: /flight/state matched 0 of 1 subscribers (recorder)' in missing
    assert 'replay_node: /stand/thrust matched 1 of 2 subscribers (recorder, flight)' in missing
    assert 'flight: /stand/thrust matched 0 of 1 publishers' in missing
    assert 'recorder: /flight/state matched 0 of 1 publishers' in missing
    assert len(missing) == 4


def test_barrier_passes_when_all_is_matched_and_ignores_topics_nobody_publishes() -> None:
    reports = {
        'replay_node': _rep({'/stand/pressure/block': 2}),
        # the recorder subscribes up front to topics that nobody in this graph publishes
        'recorder': _rep(subs={'/stand/pressure/block': 1, '/flight/state': 0}),
        'analysis_node': _rep(subs={'/stand/pressure/block': 1}),
    }
    assert barrier_missing(reports, ['recorder', 'analysis_node'], recorder='recorder') == []


def test_barrier_recorder_must_subscribe_to_every_published_topic() -> None:
    reports = {'replay_node': _rep({'/chatter': 0}), 'recorder': _rep(subs={'/flight/state': 0})}
    missing = barrier_missing(reports, ['recorder'], recorder='recorder')
    assert missing == ['recorder: not subscribed to /chatter']


def test_barrier_extra_subscribers() -> None:
    reports = {'replay_node': _rep({'/stand/pressure': 1}), 'recorder': _rep(subs={'/stand/pressure': 1})}
    assert barrier_missing(reports, [], extra={'/stand/pressure': 1}) == [
        'replay_node: /stand/pressure matched 1 of 2 subscribers (recorder, 1 extra)']
    assert barrier_missing(reports, [], extra={'/nope': 2}) == [
        '/nope: not published (asked to wait for 2 subscriber(s))']


def test_barrier_waits_for_the_data_path_probe_of_every_subscriber() -> None:
    """Matched by discovery is not enough: each subscriber of the prober's topics must have
    heard one of its probes (with --tls the TCP connection comes after the match)."""
    reports = {
        'replay_node': {**_rep({'/stand/pressure/block': 2}), 'heard': []},
        'recorder': {**_rep(subs={'/stand/pressure/block': 1}), 'heard': ['replay_node']},
        'recorder_ctl': {**_rep(subs={'/stand/pressure/block': 1, '/flight/state': 0}), 'heard': []},
        # a node subscribing to nothing of the replay's needs no probe
        'viewer': {**_rep(subs={'/flight/state': 0}), 'heard': []},
    }
    waits = ['recorder', 'recorder_ctl', 'viewer']
    assert barrier_missing(reports, waits, prober='replay_node') == [
        'recorder_ctl: no data-path probe from replay_node received yet (subscribes to '
        '/stand/pressure/block: connection not up)']
    assert barrier_missing(reports, waits) == []  # without a prober: matched counts only
    reports['recorder_ctl']['heard'] = ['replay_node']
    assert barrier_missing(reports, waits, prober='replay_node') == []


def test_barrier_exempts_reports_without_a_heard_list() -> None:
    reports = {'replay_node': _rep({'/chatter': 1}), 'other': _rep(subs={'/chatter': 1})}
    assert barrier_missing(reports, ['other'], prober='replay_node') == []


def test_barrier_waits_for_a_topic_a_node_will_subscribe_to() -> None:
    """A recorder reports its named topics before it has subscribed (0 matched publishers)."""
    reports = {'replay_node': _rep({'/stand/pressure/block': 1}),
               'recorder': _rep(subs={'/stand/pressure/block': 1}),
               'recorder_ctl': _rep(subs={'/stand/pressure/block': 0})}
    assert barrier_missing(reports, ['recorder', 'recorder_ctl']) == [
        'replay_node: /stand/pressure/block matched 1 of 2 subscribers (recorder, recorder_ctl)',
        'recorder_ctl: /stand/pressure/block matched 0 of 1 publishers']


def test_parse_report() -> None:
    r = parse_report(json.dumps({'node': 'flight', 'pubs': {'/flight/state': 1}}))
    assert r == {'node': 'flight', 'graph': '', 'pubs': {'/flight/state': 1}, 'subs': {}}
    assert parse_report(json.dumps({'node': 'flight', 'graph': 'a1'}))['graph'] == 'a1'
    with pytest.raises(ValueError, match='readiness report without a node name'):
        parse_report('{"pubs": {}}')


def test_graph_id_comes_from_the_launchers_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(GRAPH_ID_ENV, raising=False)
    assert graph_id() == ''
    monkeypatch.setenv(GRAPH_ID_ENV, '5f3a9c')
    assert graph_id() == '5f3a9c'


def test_hidden_topics() -> None:
    assert hidden('/_srm/ready') and hidden('/rosout') and hidden('/parameter_events')
    assert not hidden('/stand/pressure') and not hidden('/a_b/c')


def test_account_finds_every_loss() -> None:
    published = {'replay': {'/stand/thrust': 1826, '/clock': 180, '/_srm/ready': 3},
                 'flight': {'/flight/state': 39}}
    recorded = {'/stand/thrust': 1826, '/clock': 178, '/flight/state': 2, '/rosout': 20, '/other': 5}
    consumed = {'flight': {'/stand/thrust': 1800}}
    rows = {r.topic: r for r in account(published, recorded, consumed)}
    assert set(rows) == {'/stand/thrust', '/clock', '/flight/state', '/other'}
    assert rows['/clock'].problems == ['/clock: published 180, recorded 178 (2 lost)']
    assert rows['/flight/state'].problems == ['/flight/state: published 39, recorded 2 (37 lost)']
    assert rows['/stand/thrust'].problems == ['/stand/thrust: published 1826, flight consumed 1800']
    assert rows['/other'].problems == []  # published outside the graph: not ours to account
    lines = format_table(list(rows.values()))
    assert lines[0].split() == ['topic', 'published', 'recorded', 'consumed']
    assert any(ln.startswith('/clock') and ln.endswith('LOST') for ln in lines)


def test_account_more_recorded_than_published_is_an_error() -> None:
    rows = account({'replay': {'/stand/firing': 1}}, {'/stand/firing': 2}, {})
    assert rows[0].problems == ['/stand/firing: published 1, recorded 2 (more than published)']


def test_account_without_recorder_checks_consumption_only() -> None:
    block = '/stand/pressure/block'
    rows = account({'replay': {block: 100}}, None, {'analysis': {block: 100}})
    assert rows[0].problems == [] and rows[0].recorded is None


def test_parse_remaps_args() -> None:
    args = ['-p', 'a:=1', '-r', '/x:=/y', '--remap', 'z:=/w', '-r', '__node:=n', '-r', 'replay_node:/a:=/b']
    assert parse_remaps_args(args) == [('/x', '/y'), ('z', '/w')]


KNOWN = {'/clock': 'rosgraph_msgs/msg/Clock', '/stand/pressure/block': 'srm_interfaces/msg/SampleBlock',
         '/stand/thrust/block': 'srm_interfaces/msg/SampleBlock',
         '/stand/pressure': 'sensor_msgs/msg/FluidPressure'}


@pytest.mark.parametrize(('remaps', 'match'), [
    ([('/stand/pressure/block', '/clock')],
     'remap /stand/pressure/block:=/clock: /clock is already a topic of type rosgraph_msgs/msg/Clock'),
    ([('/stand/pressure/block', '/stand/thrust/block')],
     'remap onto /stand/thrust/block: /stand/pressure/block, /stand/thrust/block would be merged'),
    ([('/stand/pressure/block', '/new'), ('/stand/thrust/block', '/new')],
     'remap onto /new: /stand/pressure/block, /stand/thrust/block would be merged'),
])
def test_check_remaps_errors(remaps: list[tuple[str, str]], match: str) -> None:
    errors, warnings = check_remaps(remaps, KNOWN)
    assert len(errors) == 1 and errors[0].startswith(match) and warnings == []


def test_check_remaps_fine_and_warnings() -> None:
    # a swap is fine: both keep a topic of their own
    assert check_remaps([('/stand/pressure/block', '/stand/thrust/block'),
                         ('/stand/thrust/block', '/stand/pressure/block')], KNOWN) == ([], [])
    assert check_remaps([('stand/pressure', '/p')], KNOWN) == ([], [])
    errors, warnings = check_remaps([('/not/there', '/x')], KNOWN)
    assert errors == [] and warnings == ['remap /not/there:=/x: no topic /not/there in the bag or the graph; '
                                         'the remap does nothing']


def test_barrier_timeout_message_hints_at_the_tls_defect_only_over_tls_and_for_a_node_not_up() -> None:
    missing = ['recorder not up', 'flight: /stand/thrust matched 0 of 1 publishers']
    plain = barrier_timeout_message(30.0, missing, env={})
    assert plain == ('start-up barrier: not ready after 30 s: recorder not up; '
                     'flight: /stand/thrust matched 0 of 1 publishers')
    tls = barrier_timeout_message(30.0, missing, env={'SRM_TLS': '/lab/ks'})
    assert tls.startswith(plain)
    assert tls.endswith('(over TCP + TLS a node is now and then never discovered, a known Fast DDS defect: '
                        'run the same command again; docs/network.md)')
    # every node up, a matching problem: no hint (that is not the defect)
    assert barrier_timeout_message(2.5, missing[1:], env={'SRM_TLS': '/lab/ks'}) == (
        'start-up barrier: not ready after 2.5 s: flight: /stand/thrust matched 0 of 1 publishers')
