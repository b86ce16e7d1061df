"""SAC with an actor / learner split: gradient steps run in a learner thread while the robot
executes the next steps, so no control period waits for training.  ROS-free: the same class
trains on the in-process backend and on the ROS graph.

Schedule, with F = train_freq environment steps and G = gradient_steps per round:

* sequential SB3 SAC: collect round r (F steps) with the weights after training round r-1,
  then train round r (G gradient steps) while the robot waits;
* ``OverlappedSAC``: when round r has been collected, training round r starts in the learner
  thread and round r+1 is collected at once, with the weights after training round r-1.

Hand-over: when the actor has collected a round it joins the learner thread (which by then has
normally finished its round long before) and copies the learner's actor weights into its own
copy of the policy.  The lag is therefore bounded and fixed: the actor always acts with the
weights of exactly one training round earlier than sequential SAC would (G gradient steps,
F environment steps behind).  The actor waits only when one round of gradient steps takes
longer than F control periods.  The learner samples from the replay buffer while the actor
adds to it (a lock keeps each transition whole), so its round may already see some
transitions of the round being collected.

Unlike the sequential mode this is not deterministic: which of the newest transitions a
gradient step samples, and the order in which the two threads draw from torch's random
generator, depend on timing.
"""
from __future__ import annotations

import contextlib
import copy
import threading

from stable_baselines3 import SAC

from sct_learner.buffers import LockedReplayBuffer


def buffer_lock(buffer):
    """The lock of a LockedReplayBuffer, or a no-op context for any other buffer."""
    return getattr(buffer, 'lock', None) or contextlib.nullcontext()


class _Records:
    """Stands in for SB3's logger in the learner thread; replayed into it at the hand-over, so
    the two threads never touch the logger at the same time."""

    def __init__(self):
        self.items = []

    def record(self, key, value, exclude=None):
        self.items.append((key, value, exclude))


class OverlappedSAC(SAC):
    """SB3 SAC whose training rounds overlap the collection of the next round (module doc).

    ``handovers`` counts the weight hand-overs; ``acting_policy`` is the policy the actor acts
    with (the learner's own until the first round starts).  Call ``join_learner()`` before
    reading or saving the model while it learns (``training`` does so before a checkpoint).
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault('replay_buffer_class', LockedReplayBuffer)
        self._learner = None
        self._learner_error = None
        self._records = None
        self._acting = None
        self.handovers = 0
        super().__init__(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return super()._excluded_save_params() + [
            '_learner', '_learner_error', '_records', '_acting', 'handovers']

    @property
    def logger(self):
        if self._learner is not None and threading.current_thread() is self._learner:
            return self._records
        return self._logger

    @property
    def acting_policy(self):
        return self._acting if self._acting is not None else self.policy

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        return self.acting_policy.predict(observation, state, episode_start, deterministic)

    def _setup_model(self) -> None:
        super()._setup_model()
        self._lock_buffer()

    def load_replay_buffer(self, path, truncate_last_traj=True):
        super().load_replay_buffer(path, truncate_last_traj)
        self._lock_buffer()

    def _lock_buffer(self):
        """A buffer of a run or checkpoint of sequential SAC gets the lock."""
        buf = self.replay_buffer
        if buf is not None and not isinstance(buf, LockedReplayBuffer):
            LockedReplayBuffer.adopt(buf)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """Called by SB3 after each collected round: hand over the previous round's weights,
        then start this round's gradient steps in the learner thread and return at once."""
        self.join_learner()
        if self._acting is None:
            self._acting = copy.deepcopy(self.policy)
        else:
            self._hand_over()
        self._records = _Records()
        self._learner = threading.Thread(target=self._train_round, name='sac_learner',
                                         args=(gradient_steps, batch_size), daemon=True)
        self._learner.start()

    def _hand_over(self):
        self._acting.actor.load_state_dict(self.policy.actor.state_dict())
        self.handovers += 1

    def _train_round(self, gradient_steps: int, batch_size: int):
        try:
            SAC.train(self, gradient_steps, batch_size)
        except BaseException as exc:  # re-raised in the actor's thread by join_learner
            self._learner_error = exc

    def join_learner(self):
        """Wait for the running training round, if any; log its figures; raise its error."""
        thread = self._learner
        if thread is None:
            return
        thread.join()
        self._learner = None
        for key, value, exclude in self._records.items:
            self._logger.record(key, value, exclude=exclude)
        self._records = None
        error, self._learner_error = self._learner_error, None
        if error is not None:
            raise RuntimeError('a training round of the learner thread failed') from error

    def learn(self, *args, **kwargs):
        """SB3's learn; at its end the last round finishes and the actor gets its weights."""
        try:
            return super().learn(*args, **kwargs)
        finally:
            self.join_learner()
            if self._acting is not None:
                self._hand_over()


def join_learner(model):
    """Let a model's running training round finish (a no-op for sequential SAC)."""
    if isinstance(model, OverlappedSAC):
        model.join_learner()
