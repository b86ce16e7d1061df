"""Replay buffers of the learner (ROS-free): who chose each stored action, and a lock for the
overlapped actor / learner split.

``sct_learner.training.MarkedReplayBuffer`` is the same class (checkpoints written before the
class moved here name it there).
"""
from __future__ import annotations

import threading

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer


class MarkedReplayBuffer(ReplayBuffer):
    """SB3's replay buffer, with who chose each stored action: ``person[i]`` is True for a
    transition a person drove (a demonstration or an intervention step).

    During an intervention the robot executes the person's command, not the policy's sample:
    a step whose info carries ``executed_action`` (SctGymEnv) stores that action.

    ``person_fraction`` of every minibatch is drawn from the person's transitions while there
    are any (the rest uniformly from the whole buffer), as HIL-SERL samples its demonstration
    and online buffers half and half: a few demonstrations would otherwise be a vanishing
    share of the batches once the policy's own transitions pile up.
    """

    def __init__(self, *args, person_fraction: float = 0.0, **kwargs):
        super().__init__(*args, **kwargs)
        if not 0.0 <= person_fraction <= 1.0:
            raise ValueError(f'person_fraction must be in [0, 1], got {person_fraction}')
        self.person_fraction = float(person_fraction)
        self.person = np.zeros(self.buffer_size, dtype=bool)
        self._person_index = (None, None)   # ((pos, full), indices of the person's ones)

    def sample(self, batch_size: int, env=None):
        n = self.buffer_size if self.full else self.pos
        k = int(round(self.person_fraction * batch_size))
        if k == 0 or n == 0:
            return super().sample(batch_size, env=env)
        key = (self.pos, self.full)
        if self._person_index[0] != key:   # the buffer changed (an add, or a rewind)
            self._person_index = (key, np.flatnonzero(self.person[:n]))
        people = self._person_index[1]
        if len(people) == 0:
            return super().sample(batch_size, env=env)
        # SB3's own sampling draws from numpy's global generator, which SB3 seeds per run.
        inds = np.concatenate([people[np.random.randint(0, len(people), size=k)],
                               np.random.randint(0, n, size=batch_size - k)])
        return self._get_samples(inds, env=env)

    def add(self, obs, next_obs, action, reward, done, infos):
        info = infos[0] if infos else {}
        if 'executed_action' in info:
            action = np.asarray(info['executed_action'], dtype=np.float32).reshape(
                np.shape(action))
        self.person[self.pos] = bool(info.get('person', False))
        super().add(obs, next_obs, action, reward, done, infos)

    def person_count(self) -> int:
        """Stored transitions a person drove."""
        n = self.buffer_size if self.full else self.pos
        return int(self.person[:n].sum())


class LockedReplayBuffer(MarkedReplayBuffer):
    """A MarkedReplayBuffer whose add and sample hold a lock, for one writer and one sampling
    thread (sct_learner.overlapped)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.lock = threading.Lock()

    def __getstate__(self):
        state = self.__dict__.copy()
        state.pop('lock', None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.lock = threading.Lock()

    def add(self, *args, **kwargs):
        with self.lock:
            super().add(*args, **kwargs)

    def sample(self, *args, **kwargs):
        with self.lock:
            return super().sample(*args, **kwargs)

    @classmethod
    def adopt(cls, buf: ReplayBuffer) -> 'LockedReplayBuffer':
        """Turn a ReplayBuffer or MarkedReplayBuffer (of a sequential run or checkpoint) into a
        LockedReplayBuffer in place; a plain one gets no person's transitions."""
        if type(buf) not in (ReplayBuffer, MarkedReplayBuffer):
            raise ValueError(f'overlap needs a ReplayBuffer or MarkedReplayBuffer, got '
                             f'{type(buf).__name__}')
        if not hasattr(buf, 'person'):
            buf.person = np.zeros(buf.buffer_size, dtype=bool)
            buf.person_fraction = 0.0
            buf._person_index = (None, None)
        buf.__class__ = cls
        buf.lock = threading.Lock()
        return buf
