"""A person's command for the SCT (ROS-free): keyboard and joystick mappings.

The person commands what the policy commands: one value in [-1, 1] per input of the template
(a1, a2, a3 for pouring: x, y, z of the thermos tip in Translational and Tilt; in Pour a3 moves
up and down and [a1 a2] tilts, projected on the direction to the mug).  The command goes through
the same SCT engine, constraints and safety filter as the policy's actions.

Keyboard (``KeyTeleop``): a key per direction of each input, the command of a held key is the
current speed (0.1-1.0).  A terminal reports no key releases, only a held key's repeats, so an
input stays on for ``key_hold`` seconds after its key's last press or repeat (longer than the
terminal's first repeat delay, about 0.5 s) and then falls back to 0: holding a key moves, letting
go stops.  The opposite key, space or a speed change take effect at once.

    d / a   a1 + / -        w / s   a2 + / -        r / f   a3 + / -
    (6 inputs: l / j a4, i / k a5, o / u a6)
    1 ... 9, 0   speed 0.1 ... 0.9, 1.0     + / -   speed up / down by 0.1
    space   stop (every input to 0)         t       take over from the policy / hand back
    q       quit

Joystick (``JoyMapping``): input i is ``scale[i] * axes[axis[i]]`` with a dead zone, clipped to
[-1, 1]; a press of ``takeover_button`` (its rising edge) takes over or hands back.  A Joy
message older than ``timeout`` counts as released (the command falls to 0), so a driver that
dies never leaves the robot moving.
"""
from __future__ import annotations

import dataclasses
from typing import Optional, Sequence

import numpy as np

#: (key for +, key for -) of each input, in input order.
AXIS_KEYS = (('d', 'a'), ('w', 's'), ('r', 'f'), ('l', 'j'), ('i', 'k'), ('o', 'u'))
TAKEOVER_KEY = 't'
STOP_KEY = ' '
QUIT_KEY = 'q'
SPEED_KEYS = {str(d): d / 10.0 for d in range(1, 10)} | {'0': 1.0}


def keys_help(n_inputs: int) -> str:
    pairs = '  '.join(f'{p}/{m} a{i + 1}' for i, (p, m) in enumerate(AXIS_KEYS[:n_inputs]))
    return f'{pairs}  1-9,0 speed  +/- faster/slower  space stop  t take over/hand back  q quit'


def _check_inputs(n_inputs: int) -> int:
    if not 1 <= int(n_inputs) <= len(AXIS_KEYS):
        raise ValueError(f'inputs must be between 1 and {len(AXIS_KEYS)}, got {n_inputs}')
    return int(n_inputs)


class KeyTeleop:
    """Keyboard state: the command from the keys held, speed and takeover; times in seconds."""

    def __init__(self, n_inputs: int = 3, speed: float = 0.5, key_hold: float = 0.7,
                 engaged: bool = False):
        self.n = _check_inputs(n_inputs)
        if not 0.0 < speed <= 1.0:
            raise ValueError(f'speed must be in (0, 1], got {speed}')
        if not key_hold > 0.0:
            raise ValueError(f'key_hold must be positive, got {key_hold}')
        self.speed = float(speed)
        self.key_hold = float(key_hold)
        self.engaged = bool(engaged)
        self.quit = False
        self._until = np.full(self.n, -np.inf)    # input i is held until this time
        self._sign = np.zeros(self.n)
        self._keys = {}
        for i, (plus, minus) in enumerate(AXIS_KEYS[:self.n]):
            self._keys[plus] = (i, 1.0)
            self._keys[minus] = (i, -1.0)

    def on_key(self, key: str, now: float) -> str:
        """Apply one key; returns what it did, in words (for the screen)."""
        if key in self._keys:
            i, sign = self._keys[key]
            self._sign[i] = sign
            self._until[i] = now + self.key_hold
            return f'a{i + 1} {"+" if sign > 0 else "-"}'
        if key in SPEED_KEYS:
            self.speed = SPEED_KEYS[key]
            return f'speed {self.speed:.1f}'
        if key in ('+', '='):
            self.speed = min(1.0, round(self.speed + 0.1, 1))
            return f'speed {self.speed:.1f}'
        if key == '-':
            self.speed = max(0.1, round(self.speed - 0.1, 1))
            return f'speed {self.speed:.1f}'
        if key == STOP_KEY:
            self._until[:] = -np.inf
            return 'stop'
        if key == TAKEOVER_KEY:
            self.engaged = not self.engaged
            return 'you drive' if self.engaged else 'handed back to the policy'
        if key == QUIT_KEY:
            self.quit = True
            return 'quit'
        return f'key {key!r} does nothing ({keys_help(self.n)})'

    def command(self, now: float) -> np.ndarray:
        """The command at time `now`: speed times the direction of each held input."""
        held = self._until > now
        return np.where(held, self._sign * self.speed, 0.0)


@dataclasses.dataclass
class JoyMapping:
    """Joystick axes to the SCT command (see the module docstring)."""

    axes: Sequence[int] = (0, 1, 2)
    """Joy axis index of each input."""
    scale: Sequence[float] = (1.0, 1.0, 1.0)
    """Factor of each input (e.g. -1 to flip a direction, 2 for a device that reaches 0.5)."""
    deadzone: float = 0.05
    """|value| below this reads 0."""
    takeover_button: int = 0
    """Joy button that takes over / hands back (-1: none)."""
    timeout: float = 0.5
    """Seconds after which the last Joy message counts as released."""

    def __post_init__(self):
        self.axes = tuple(int(a) for a in self.axes)
        self.scale = tuple(float(s) for s in self.scale)
        _check_inputs(len(self.axes))
        if len(self.scale) != len(self.axes):
            raise ValueError(f'joy_scale has {len(self.scale)} entries for {len(self.axes)} '
                             f'joy_axes: give one factor per axis')
        bad = [a for a in self.axes if a < 0]
        if bad:
            raise ValueError(f'joy_axes must be axis indices >= 0, got {list(self.axes)}')
        if not 0.0 <= self.deadzone < 1.0:
            raise ValueError(f'joy_deadzone must be in [0, 1), got {self.deadzone}')
        if not self.timeout > 0.0:
            raise ValueError(f'joy_timeout must be positive, got {self.timeout}')
        if self.takeover_button < -1:
            raise ValueError(f'joy_takeover_button must be a button index or -1, got '
                             f'{self.takeover_button}')

    @property
    def n_inputs(self) -> int:
        return len(self.axes)

    def command(self, axes: Sequence[float]) -> np.ndarray:
        """The command for one Joy message's axes; ValueError when an axis is missing."""
        if len(axes) <= max(self.axes):
            raise ValueError(f'the Joy message has {len(axes)} axes; joy_axes '
                             f'{list(self.axes)} needs axis {max(self.axes)}')
        v = np.array([float(axes[a]) for a in self.axes]) * np.array(self.scale)
        v[~np.isfinite(v)] = 0.0
        v[np.abs(v) < self.deadzone] = 0.0
        return np.clip(v, -1.0, 1.0)

    def axes_for(self, command: Sequence[float], n_axes: Optional[int] = None) -> list[float]:
        """Joy axes that give `command` (the inverse mapping, for a scripted device)."""
        n = max(n_axes or 0, max(self.axes) + 1)
        out = [0.0] * n
        for value, axis, factor in zip(command, self.axes, self.scale):
            out[axis] = float(value) / factor if factor else 0.0
        return out


class JoyTeleop:
    """Joystick state: the latest command, its age, and takeover from button presses."""

    def __init__(self, mapping: JoyMapping, engaged: bool = False):
        self.mapping = mapping
        self.engaged = bool(engaged)
        self._command = np.zeros(mapping.n_inputs)
        self._at = -np.inf
        self._pressed = False

    def on_joy(self, axes: Sequence[float], buttons: Sequence[int], now: float) -> str:
        """One Joy message; returns what changed, in words ('' for nothing new)."""
        self._command = self.mapping.command(axes)
        self._at = now
        b = self.mapping.takeover_button
        pressed = 0 <= b < len(buttons) and bool(buttons[b])
        said = ''
        if pressed and not self._pressed:
            self.engaged = not self.engaged
            said = 'you drive' if self.engaged else 'handed back to the policy'
        self._pressed = pressed
        return said

    def command(self, now: float) -> np.ndarray:
        if now - self._at > self.mapping.timeout:
            return np.zeros(self.mapping.n_inputs)
        return self._command.copy()
