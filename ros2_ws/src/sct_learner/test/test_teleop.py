"""The person's command (sct_learner.teleop): keys held, speed, takeover, Joy axes (ROS-free)."""
import numpy as np
import pytest

from sct_learner.teleop import JoyMapping, JoyTeleop, KeyTeleop


def test_a_held_key_moves_its_input_at_the_speed_and_stops_after_key_hold():
    keys = KeyTeleop(3, speed=0.5, key_hold=0.7)
    assert keys.command(0.0).tolist() == [0.0, 0.0, 0.0]
    keys.on_key('d', 1.0)
    assert keys.command(1.1).tolist() == [0.5, 0.0, 0.0]
    keys.on_key('d', 1.5)            # a repeat keeps it on
    assert keys.command(2.1).tolist() == [0.5, 0.0, 0.0]
    assert keys.command(2.3).tolist() == [0.0, 0.0, 0.0]   # released: 0.7 s after the repeat
    keys.on_key('w', 3.0)
    keys.on_key('f', 3.0)
    assert keys.command(3.1).tolist() == [0.0, 0.5, -0.5]
    keys.on_key('s', 3.2)            # the opposite key wins at once
    assert keys.command(3.3).tolist() == [0.0, -0.5, -0.5]
    keys.on_key(' ', 3.4)
    assert keys.command(3.5).tolist() == [0.0, 0.0, 0.0]


def test_speed_keys_and_takeover():
    keys = KeyTeleop(3)
    keys.on_key('0', 0.0)
    keys.on_key('a', 0.0)
    assert keys.command(0.1).tolist() == [-1.0, 0.0, 0.0]
    keys.on_key('+', 0.1)
    assert keys.speed == 1.0
    for _ in range(12):
        keys.on_key('-', 0.2)
    assert keys.speed == pytest.approx(0.1)
    keys.on_key('3', 0.2)
    assert keys.command(0.3).tolist() == [-0.3, 0.0, 0.0]
    assert not keys.engaged
    assert keys.on_key('t', 0.4) == 'you drive' and keys.engaged
    assert keys.on_key('t', 0.5) == 'handed back to the policy' and not keys.engaged
    assert 'does nothing' in keys.on_key('x', 0.6)
    keys.on_key('q', 0.7)
    assert keys.quit


def test_six_inputs_have_keys_and_bad_settings_are_refused():
    keys = KeyTeleop(6, speed=1.0)
    keys.on_key('o', 0.0)
    keys.on_key('j', 0.0)
    assert keys.command(0.1).tolist() == [0, 0, 0, -1.0, 0, 1.0]
    with pytest.raises(ValueError, match='inputs must be between 1 and 6, got 7'):
        KeyTeleop(7)
    with pytest.raises(ValueError, match='speed must be in'):
        KeyTeleop(3, speed=1.5)


def test_joy_axes_map_with_scale_and_deadzone_and_the_button_toggles_on_its_press():
    mapping = JoyMapping(axes=(1, 0, 3), scale=(1.0, -1.0, 2.0), deadzone=0.1,
                         takeover_button=2, timeout=0.5)
    joy = JoyTeleop(mapping)
    joy.on_joy([0.3, 0.05, 0.0, 0.8], [0, 0, 0], 10.0)
    assert joy.command(10.1).tolist() == [0.0, -0.3, 1.0]
    assert joy.command(10.6).tolist() == [0.0, 0.0, 0.0]    # stale: released
    assert joy.on_joy([0, 0, 0, 0], [0, 0, 1], 11.0) == 'you drive'
    assert joy.on_joy([0, 0, 0, 0], [0, 0, 1], 11.1) == ''   # held: no second toggle
    assert joy.engaged
    joy.on_joy([0, 0, 0, 0], [0, 0, 0], 11.2)
    assert joy.on_joy([0, 0, 0, 0], [0, 0, 1], 11.3) == 'handed back to the policy'
    with pytest.raises(ValueError, match='has 2 axes; joy_axes \\[1, 0, 3\\] needs axis 3'):
        joy.on_joy([0.0, 0.0], [], 12.0)


def test_the_inverse_mapping_gives_back_the_command():
    mapping = JoyMapping(axes=(2, 0, 1), scale=(1.0, -1.0, 0.5), deadzone=0.0)
    command = np.array([0.4, -0.7, 0.25])
    assert mapping.command(mapping.axes_for(command)) == pytest.approx(command)


@pytest.mark.parametrize('kwargs,message', [
    (dict(axes=(0, 1), scale=(1.0,)), 'joy_scale has 1 entries for 2 joy_axes'),
    (dict(axes=(0, -1, 2)), 'joy_axes must be axis indices >= 0'),
    (dict(deadzone=1.0), 'joy_deadzone must be in'),
    (dict(timeout=0.0), 'joy_timeout must be positive'),
    (dict(takeover_button=-3), 'joy_takeover_button must be a button index or -1, got -3'),
])
def test_bad_joy_settings_name_the_value(kwargs, message):
    with pytest.raises(ValueError, match=message):
        JoyMapping(**kwargs)
