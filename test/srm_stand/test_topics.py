"""srm_stand.topics: one table of the graph's topics, the same as docs/topics.md and bag_io."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from srm_stand import bag_io, foxglove_bridge, topics

DOC = Path(__file__).resolve().parents[2] / 'docs' / 'topics.md'


def test_stand_names_are_those_of_the_canonical_bag() -> None:
    assert topics.STAND_PRESSURE_BLOCK.name == bag_io.PRESSURE_BLOCK_TOPIC
    assert topics.STAND_THRUST_BLOCK.name == bag_io.THRUST_BLOCK_TOPIC
    assert topics.STAND_FIRING.name == bag_io.FIRING_TOPIC
    assert topics.STAND_PRESSURE_BLOCK.type == bag_io.SAMPLE_BLOCK_TYPE
    assert topics.STAND_FIRING.type == bag_io.FIRING_INFO_TYPE


@pytest.mark.parametrize('t', [*topics.TOPICS.values(), topics.READY, topics.PROBE], ids=lambda t: t.name)
def test_every_topic_is_documented_with_its_type_and_qos(t: topics.Topic) -> None:
    row = next((ln for ln in DOC.read_text().splitlines() if ln.startswith(f'| `{t.name}` |')), None)
    assert row is not None, f'{t.name} not in docs/topics.md'
    cells = [c.strip() for c in row.split('|')[1:-1]]
    assert cells[1] == f'`{t.type}`'
    qos = cells[2]
    assert ('reliable' in qos) == t.reliable
    assert ('transient local' in qos) == t.transient_local
    assert re.search(rf'\b(keep last|depth) {t.depth}\b', qos), (t.name, qos)


def test_the_bridge_serves_every_topic_but_clock() -> None:
    assert sorted(foxglove_bridge.DEFAULT_TOPICS) == sorted(set(topics.TOPICS) - {'/clock'})
    assert foxglove_bridge.TOPIC_TYPES['/flight/path'] == 'nav_msgs/msg/Path'


def test_unknown_topic() -> None:
    with pytest.raises(KeyError, match='/nope is not a topic of the srm-stand graph'):
        topics.topic('/nope')
    assert topics.topic('/flight/summary') is topics.FLIGHT_SUMMARY
