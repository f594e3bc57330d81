"""When ``railmon demo`` stops listening (once the graph has taken in the whole run), and what it
says about blocks that never reached the features node."""
from __future__ import annotations

import pytest

from rail_bringup.cli.demo import pipeline_drained, transport_loss


def _statuses(**over: dict[str, object]) -> dict[str, dict[str, str]]:
    sim = {'blocks_published': 237}
    fe = {'blocks_received': 237, 'blocks_processed': 237, 'blocks_dropped': 0, 'blocks_rejected': 0,
          'queue_depth': 0, 'track_features_published': 2000, 'wheel_revolutions_published': 400}
    det = {'fea1_records': 400, 'fea2_records': 800, 'indices_records': 800, 'wheel_records': 400,
           'windows_missing': 0, 'bad_messages': 0}
    for d, key in ((sim, 'sim'), (fe, 'fe'), (det, 'det')):
        d.update(over.get(key, {}))
    as_text = lambda d: {k: str(v) for k, v in d.items()}  # noqa: E731  (KeyValue values are text)
    return {'simulator: stream': as_text(sim), 'features: pipeline': as_text(fe),
            'detector: input': as_text(det)}


def test_drained_when_every_block_and_feature_message_is_taken_in() -> None:
    assert pipeline_drained(_statuses())


@pytest.mark.parametrize('over', [
    {'fe': {'blocks_received': 120}},                      # blocks still on the way
    {'fe': {'queue_depth': 3, 'blocks_processed': 234}},   # blocks queued in the features node
    {'fe': {'blocks_processed': 236}},                     # one block in the extractor
    {'det': {'fea2_records': 700}},                        # feature messages not yet read
    {'det': {'wheel_records': 399}},                       # a wheel revolution not yet read
    {'sim': {'blocks_published': 0}, 'fe': {'blocks_received': 0}},  # nothing streamed yet
])
def test_not_drained_while_something_is_on_the_way(over: dict) -> None:
    assert not pipeline_drained(_statuses(**over))


def test_dropped_refused_and_lost_inputs_count_as_taken_in() -> None:
    # a node that drops or refuses input says so on /diagnostics; waiting for it would never end
    assert pipeline_drained(_statuses(fe={'blocks_processed': 230, 'blocks_dropped': 5, 'blocks_rejected': 2},
                                      det={'fea2_records': 790, 'windows_missing': 6, 'bad_messages': 4}))


def test_not_drained_before_every_node_has_reported() -> None:
    st = _statuses()
    for name in list(st):
        partial = {k: v for k, v in st.items() if k != name}
        assert not pipeline_drained(partial), name
    st['features: pipeline'].pop('queue_depth')
    assert not pipeline_drained(st)


def test_node_names_can_be_given() -> None:
    st = {k.replace('detector', 'det0'): v for k, v in _statuses().items()}
    assert not pipeline_drained(st)
    assert pipeline_drained(st, detector='det0')


def test_blocks_lost_on_the_way_are_given_up_on_only_when_allowed() -> None:
    st = _statuses(fe={'blocks_received': 217, 'blocks_processed': 217})
    assert not pipeline_drained(st)
    assert pipeline_drained(st, allow_lost=True)
    # but never while blocks are queued or feature messages unread
    assert not pipeline_drained(_statuses(fe={'blocks_received': 217, 'blocks_processed': 210,
                                              'queue_depth': 7}), allow_lost=True)
    assert not pipeline_drained(_statuses(fe={'blocks_received': 217, 'blocks_processed': 217},
                                          det={'fea2_records': 700}), allow_lost=True)


def test_no_loss_says_nothing() -> None:
    assert transport_loss(_statuses(fe={'first_sequence': 0, 'messages_lost': 0})) == ''
    assert transport_loss({}) == ''  # no diagnostics yet: nothing to say


def test_loss_at_the_start_is_told_apart_from_loss_on_the_way() -> None:
    start = transport_loss(_statuses(fe={'blocks_received': 233, 'first_sequence': 4,
                                         'messages_lost': 0}))
    assert 'received 233 of the 237' in start
    assert 'the first 4 never arrived' in start and 'later' not in start
    assert 'the middleware reported none lost' in start
    both = transport_loss(_statuses(fe={'blocks_received': 230, 'first_sequence': 1,
                                        'messages_lost': 6}))
    assert 'the first never arrived' in both
    assert '6 later ones were lost on the way' in both
    assert 'the middleware reported 6 lost' in both
