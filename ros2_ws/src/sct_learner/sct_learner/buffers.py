"""Replay buffers of the learner (ROS-free): who chose each stored action, a lock for the
overlapped actor / learner split in a thread, and the slots written for the split in a process.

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
        _adopt(cls, buf)
        buf.lock = threading.Lock()
        return buf


class TrackedReplayBuffer(MarkedReplayBuffer):
    """A MarkedReplayBuffer that remembers which slots were written since they were last
    taken (``take_written``): the learner process keeps a copy of the buffer in step with
    the actor's by receiving only those (sct_learner.overlapped.ProcessOverlappedSAC)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.written = set()

    def add(self, *args, **kwargs):
        self.written.add(self.pos)
        super().add(*args, **kwargs)

    def take_written(self) -> np.ndarray:
        """The slots written since the last call, in increasing order; forgets them."""
        slots, self.written = np.fromiter(sorted(self.written), dtype=np.int64), set()
        return slots

    @classmethod
    def adopt(cls, buf: ReplayBuffer) -> 'TrackedReplayBuffer':
        """Turn a ReplayBuffer or MarkedReplayBuffer into a TrackedReplayBuffer in place,
        with nothing written yet."""
        _adopt(cls, buf)
        buf.written = set()
        return buf


def _adopt(cls, buf: ReplayBuffer):
    if type(buf) is not ReplayBuffer and not isinstance(buf, MarkedReplayBuffer):
        raise ValueError(f'overlap needs a ReplayBuffer or MarkedReplayBuffer, got '
                         f'{type(buf).__name__}')
    if not hasattr(buf, 'person'):
        buf.person = np.zeros(buf.buffer_size, dtype=bool)
        buf.person_fraction = 0.0
        buf._person_index = (None, None)
    buf.__class__ = cls


#: The arrays of a replay buffer that hold its transitions (those a buffer lacks, such as
#: next_observations with optimize_memory_usage, are left out).
TRANSITION_ARRAYS = ('observations', 'next_observations', 'actions', 'rewards', 'dones',
                     'timeouts', 'person')


def buffer_slots(buf: ReplayBuffer, slots) -> dict:
    """The transitions in ``slots`` of a buffer and where it stands, for ``apply_slots``."""
    return {'slots': np.asarray(slots), 'pos': buf.pos, 'full': buf.full,
            **{name: getattr(buf, name)[slots].copy() for name in TRANSITION_ARRAYS
               if getattr(buf, name, None) is not None}}


def apply_slots(buf: ReplayBuffer, update: dict):
    """Write what ``buffer_slots`` took into another buffer of the same size and spaces."""
    slots = update['slots']
    for name in TRANSITION_ARRAYS:
        if name in update and getattr(buf, name, None) is not None:
            getattr(buf, name)[slots] = update[name]
    buf.pos, buf.full = update['pos'], update['full']
    if hasattr(buf, '_person_index'):
        buf._person_index = (None, None)    # slots may have changed under the same (pos, full)
