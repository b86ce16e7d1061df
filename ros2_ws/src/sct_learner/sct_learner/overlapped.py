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

``ProcessOverlappedSAC`` keeps the schedule and the lag but runs the gradient steps in a
learner *process*: a thread shares the interpreter with the actor, and SB3's Python work per
gradient step holds it, so the thread's rounds mostly take turns with the actor's steps; a
process trains on the second core while the first steps the robot.  The learner process
holds the model (sent when it starts, so that it is loaded before learning starts) and a copy
of the replay buffer; after each round it sends the actor's weights (a few kilobytes, as
arrays), and before each round it receives the buffer slots written since the last one.  Its
round r sees exactly the transitions up to round r, and it draws from its own seeded
generators, so a run is deterministic on one machine, as the sequential one is.
"""
from __future__ import annotations

import contextlib
import copy
import io
import socket
import subprocess
import sys
import threading
from multiprocessing.connection import Connection

import numpy as np
import torch
from stable_baselines3 import SAC

from sct_learner.buffers import LockedReplayBuffer, TrackedReplayBuffer, buffer_slots


#: CPU priorities of the learner process (sct_learner.learner_process.set_priority).
PRIORITIES = ('idle', 'normal')


def check_priority(value, key: str = 'learner_priority'):
    """Raise ValueError naming ``key`` unless ``value`` is one of PRIORITIES."""
    if value not in PRIORITIES:
        raise ValueError(f'{key} must be one of {", ".join(PRIORITIES)}, got {value!r}')


def buffer_lock(buffer):
    """The lock of a LockedReplayBuffer, or a no-op context for any other buffer."""
    return getattr(buffer, 'lock', None) or contextlib.nullcontext()


class Records:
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

    #: The replay buffer class the split needs (a buffer of another run is adopted into it).
    buffer_class = LockedReplayBuffer

    def __init__(self, *args, **kwargs):
        kwargs.setdefault('replay_buffer_class', self.buffer_class)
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
        if buf is not None and not isinstance(buf, self.buffer_class):
            self.buffer_class.adopt(buf)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """Called by SB3 after each collected round: hand over the previous round's weights,
        then start this round's gradient steps in the learner thread and return at once."""
        self.join_learner()
        if self._acting is None:
            self._acting = copy.deepcopy(self.policy)
        else:
            self._hand_over()
        self._records = Records()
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


class ProcessOverlappedSAC(OverlappedSAC):
    """OverlappedSAC whose training rounds run in a learner process (module doc).

    The actor acts with ``self.policy``; its actor network gets the learner's weights at each
    hand-over.  ``join_learner()`` waits for the running round and copies the learner's whole
    state (critics, targets, optimizers, entropy coefficient) into this model, so a checkpoint
    or a save holds what the learner has; ``learn`` starts the process and stops it at its end.
    Demonstrations (behaviour cloning, held policy) are not taken: the learner process runs
    SB3's own SAC update.
    """

    buffer_class = TrackedReplayBuffer
    #: torch threads of the learner process (0: torch's default).
    learner_threads = 1
    #: CPU priority of the learner process: 'idle' or 'normal' (SacConfig.learner_priority).
    learner_priority = 'idle'

    def __init__(self, *args, **kwargs):
        self._process = None
        self._conn = None
        self._round_out = False
        self._mirrored = False
        super().__init__(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return super()._excluded_save_params() + [
            '_process', '_conn', '_round_out', '_mirrored', 'learner_threads',
            'learner_priority']

    @property
    def acting_policy(self):
        return self.policy

    @property
    def _loading(self):
        """Whether the answer to the model sent at the start is still to be read: a running
        learner process whose buffer is not mirrored yet has had no round."""
        return self._process is not None and not self._mirrored

    # -- the learner process ------------------------------------------------------------
    def _start(self):
        if self._process is not None:
            return
        check_priority(self.learner_priority)
        # A fresh interpreter (never a fork of one with DDS threads), started as a module so
        # that the caller's script is not imported again, as multiprocessing's spawn would.
        ours, theirs = socket.socketpair()
        seed = '' if self.seed is None else str(self.seed)
        self._process = subprocess.Popen(
            [sys.executable, '-m', 'sct_learner.learner_process', str(theirs.fileno()),
             str(int(self.learner_threads)), seed, self.learner_priority],
            pass_fds=(theirs.fileno(),))
        theirs.close()
        self._conn = Connection(ours.detach())
        # The model goes over now: the learner process loads it (about a second) while the
        # actor collects the steps before learning starts, instead of the actor waiting for
        # that at the first hand-over.  Until then no gradient step changes the model.
        model = io.BytesIO()
        self.save(model)
        self._ask('load', {'model': model.getvalue(), 'device': str(self.device)})

    def _stop(self):
        process, conn = self._process, self._conn
        self._process = self._conn = None
        self._round_out = self._mirrored = False
        if process is None:
            return
        with contextlib.suppress(OSError):
            conn.send(('stop', None))
        try:
            process.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=5.0)
        conn.close()

    def _ask(self, kind: str, payload=None):
        try:
            self._conn.send((kind, payload))
        except OSError as exc:
            raise self._died(f'before the {kind} request') from exc

    def _answer(self, kind: str):
        while True:
            try:
                if self._conn.poll(1.0):
                    got, payload = self._conn.recv()
                    break
            except (EOFError, OSError) as exc:
                raise self._died(f'during the {kind} request') from exc
            if self._process.poll() is not None:
                raise self._died(f'during the {kind} request')
        if got == 'error':
            self._stop()
            what = 'loading the model' if kind == 'load' else f'a {kind} request'
            raise RuntimeError(f'{what} in the learner process failed:\n{payload}')
        assert got == kind, (got, kind)
        return payload

    def _died(self, when: str) -> RuntimeError:
        try:
            code = self._process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            code = 'none yet'
        self._stop()
        return RuntimeError(f'the learner process died (exit code {code}) {when}')

    # -- the schedule -------------------------------------------------------------------
    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """Called by SB3 after each collected round: hand over the previous round's weights,
        send this round's transitions and start its gradient steps in the learner process."""
        self._hand_over()
        self._start()
        if self._loading:
            self._answer('load')
        buf = self.replay_buffer
        round_ = {'gradient_steps': gradient_steps, 'batch_size': batch_size,
                  'progress': self._current_progress_remaining}
        if self._mirrored:
            round_['buffer'] = buffer_slots(buf, buf.take_written())
        else:
            buf.take_written()
            round_['buffer'] = buffer_slots(buf, np.arange(buf.buffer_size if buf.full
                                                           else buf.pos))
            self._mirrored = True
        self._ask('round', round_)
        self._round_out = True

    def _hand_over(self):
        if not self._round_out:
            return
        done = self._answer('round')
        self._round_out = False
        self.policy.actor.load_state_dict({k: torch.from_numpy(v)
                                           for k, v in done['actor'].items()})
        self._n_updates = done['n_updates']
        for key, value, exclude in done['records']:
            self._logger.record(key, value, exclude=exclude)
        self.handovers += 1

    def join_learner(self):
        """Wait for the running round and take the learner's whole state into this model."""
        self._hand_over()
        if self._process is None or not self._mirrored:
            return
        from stable_baselines3.common.save_util import load_from_zip_file, recursive_setattr
        self._ask('state')
        _, params, variables = load_from_zip_file(io.BytesIO(self._answer('state')),
                                                  device=self.device)
        self.set_parameters(params, exact_match=True, device=self.device)
        for name, value in (variables or {}).items():
            recursive_setattr(self, f'{name}.data', value.data)

    def learn(self, *args, **kwargs):
        """SB3's learn with the learner process running; at its end the last round finishes,
        this model takes the learner's state and the process stops."""
        self._start()
        try:
            result = SAC.learn(self, *args, **kwargs)
        except BaseException:
            # Keep what the learner has for the checkpoint that follows, where it can.
            with contextlib.suppress(Exception):
                self.join_learner()
            self._stop()
            raise
        try:
            self.join_learner()
        finally:
            self._stop()
        return result


def join_learner(model):
    """Let a model's running training round finish (a no-op for sequential SAC)."""
    if isinstance(model, OverlappedSAC):
        model.join_learner()
