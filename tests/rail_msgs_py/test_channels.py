"""Channel names of AxleBoxAcceleration records (rail_msgs/msg/AxleBoxAcceleration.msg)."""
import pytest

from rail_msgs_py.channels import side_channels, stream_channels, wheelset_channels


def test_one_sensor_per_wheelset_names_follow_the_message_definition():
    assert stream_channels(2) == ('wheelset_1/vertical', 'wheelset_1/lateral',
                                  'wheelset_2/vertical', 'wheelset_2/lateral')
    assert wheelset_channels(4) == stream_channels(4, axle_box_sides=False)


def test_one_sensor_per_axle_box_names_go_left_before_right_and_vertical_before_lateral():
    assert stream_channels(2, axle_box_sides=True) == (
        'wheelset_1/left/vertical', 'wheelset_1/left/lateral',
        'wheelset_1/right/vertical', 'wheelset_1/right/lateral',
        'wheelset_2/left/vertical', 'wheelset_2/left/lateral',
        'wheelset_2/right/vertical', 'wheelset_2/right/lateral')
    assert side_channels(2, ('normal_force',)) == (
        'wheelset_1/left/normal_force', 'wheelset_1/right/normal_force',
        'wheelset_2/left/normal_force', 'wheelset_2/right/normal_force')


def test_the_features_parser_reads_both_layouts_into_the_same_wheelsets():
    from rail_features.pipeline import parse_channels

    plain = parse_channels(stream_channels(4))
    sided = parse_channels(stream_channels(4, axle_box_sides=True))
    assert plain.wheelsets == sided.wheelsets == (1, 2, 3, 4)
    assert plain.vertical == ((0,), (2,), (4,), (6,))
    assert sided.vertical == ((0, 2), (4, 6), (8, 10), (12, 14))
    assert sided.lateral == ((1, 3), (5, 7), (9, 11), (13, 15))


@pytest.mark.parametrize('bad', [0, -1, 1.5, '4x'])
def test_a_wheelset_count_below_one_or_not_whole_is_refused(bad):
    with pytest.raises((ValueError, TypeError), match='n_wheelsets'):
        stream_channels(bad)
