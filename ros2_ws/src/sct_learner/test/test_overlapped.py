"""The overlapped actor / learner split trains with real SB3 SAC on the real sim and SCT: its
gradient steps run in the learner thread (or the learner process), the actor gets the weights
one round late, exactly, and runs checkpoint, resume and log as sequential ones do."""
import json
import os
import signal
import threading

import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback

from sct_learner.buffers import TrackedReplayBuffer
from sct_learner.config import SacConfig, TrainConfig
from sct_sim.env import InProcessBackend, SctGymEnv
from sct_learner.overlapped import LockedReplayBuffer, OverlappedSAC, ProcessOverlappedSAC
from sct_learner.training import overlapped_class, train

STEPS = 10  # sim step limit: short episodes


def _env(first=1):
    return SctGymEnv(InProcessBackend('sct-shaped', sim_params={'max_steps': STEPS}),
                     first_episode=first, scene_seed=lambda e: e)


def _weights(module):
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def _same(a, b):
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


class Watched(OverlappedSAC):
    """Records, per training round, the thread it ran in and the learner's actor weights after
    it, and at every hand-over the weights the actor acts with from then on."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.round_threads, self.after_round, self.acting_at_call = [], [], []

    def _train_round(self, gradient_steps, batch_size):
        super()._train_round(gradient_steps, batch_size)
        self.round_threads.append(threading.current_thread())
        self.after_round.append(_weights(self.policy.actor))

    def train(self, gradient_steps, batch_size=64):
        initial = _weights(self.policy.actor) if self._acting is None else None
        super().train(gradient_steps, batch_size)
        self.acting_at_call.append((initial, _weights(self.acting_policy.actor)))


def _model(env, cls=Watched, **kw):
    sac = SacConfig(buffer_size=5000, learning_starts=40)
    return cls('MlpPolicy', env, seed=3, verbose=0, **{**sac.sb3_kwargs('sct-shaped'), **kw})


def test_gradient_steps_run_in_the_learner_thread_and_train():
    model = _model(_env())
    start = _weights(model.policy.actor)
    model.learn(total_timesteps=200)
    rounds = len(model.round_threads)
    # SB3 trains after every train_freq steps once past learning_starts: 160 / 8 rounds.
    assert rounds == (200 - 40) // 8
    assert model._n_updates == rounds * 8
    assert all(t is not threading.main_thread() for t in model.round_threads)
    assert not _same(start, _weights(model.policy.actor))     # the learner's weights moved
    assert isinstance(model.replay_buffer, LockedReplayBuffer)
    assert model.replay_buffer.size() == 200


def test_the_actor_acts_with_the_weights_of_exactly_one_round_earlier():
    model = _model(_env())
    model.learn(total_timesteps=200)
    calls, after = model.acting_at_call, model.after_round
    assert len(calls) == len(after) and model.handovers == len(calls)
    # Round 1 trains while round 2 is collected with the initial weights.
    initial, acting = calls[0]
    assert initial is not None and _same(acting, initial)
    for k in range(1, len(calls)):
        # At the k-th hand-over the actor gets the weights after round k (1-based), no newer.
        assert _same(calls[k][1], after[k - 1]), f'hand-over {k}'
        assert not _same(calls[k][1], after[k]), f'hand-over {k} got a newer round'
    # Once learning ends, the actor has the last round's weights.
    assert _same(_weights(model.acting_policy.actor), after[-1])


def test_actions_come_from_the_actor_copy_not_the_learner():
    model = _model(_env())
    model.learn(total_timesteps=120)
    obs = np.zeros((1, 6), dtype=np.float32)
    acting = model.acting_policy
    assert acting is not model.policy
    expected, _ = acting.predict(obs, deterministic=True)
    got, _ = model.predict(obs, deterministic=True)
    assert np.array_equal(got, expected)


@pytest.mark.parametrize('learner', ['thread', 'process'])
def test_an_overlapped_run_logs_checkpoints_and_resumes(tmp_path, learner):
    cfg = TrainConfig(episodes=6, run='ov', runs_dir=str(tmp_path), checkpoint_every=1,
                      tensorboard=False, progress=False, stop_success_rate=0.0)
    sac = SacConfig(buffer_size=2000, learning_starts=20, overlap=True, learner=learner)
    result = train(_env, cfg, sac)
    run = result.run_dir
    lines = [json.loads(x) for x in (run / 'episodes.jsonl').read_text().splitlines()]
    assert [r['episode'] for r in lines] == list(range(1, 7))
    cls = overlapped_class(sac)
    model = cls.load(run / 'checkpoints' / 'model.zip')
    model.load_replay_buffer(run / 'checkpoints' / 'replay_buffer.pkl')
    # The checkpoint holds exactly the logged transitions, and the learner trained.
    assert model.replay_buffer.size() == sum(r['length'] for r in lines)
    assert model._n_updates > 0
    # ... and the learner's critics, not the ones the model was built with.
    fresh = cls('MlpPolicy', _env(), seed=0, verbose=0, **sac.sb3_kwargs('sct-shaped'))
    assert not _same(_weights(fresh.critic), _weights(model.critic))
    more = TrainConfig(**{**cfg.__dict__, 'episodes': 8})
    result = train(_env, more, sac, resume=True)
    lines = (result.run_dir / 'episodes.jsonl').read_text().splitlines()
    assert [json.loads(x)['episode'] for x in lines] == list(range(1, 9))


def test_a_failing_training_round_is_raised_in_the_actor():
    class Failing(OverlappedSAC):
        def _train_round(self, gradient_steps, batch_size):
            self.actor.optimizer = None          # SAC.train then fails in this thread
            super()._train_round(gradient_steps, batch_size)

    model = _model(_env(), cls=Failing)
    try:
        model.learn(total_timesteps=120)
    except RuntimeError as exc:
        assert 'learner thread failed' in str(exc) and exc.__cause__ is not None
    else:
        raise AssertionError('the failure of the learner thread was lost')


# --------------------------------------------------------------------------- learner process

class WatchedProcess(ProcessOverlappedSAC):
    """Records the learner process's pid and, at each training call, the weights the actor
    acts with from then on and the learner process's scheduling policy."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.pids, self.acting_at_call, self.schedulers = [], [], []

    def _start(self):
        super()._start()
        self.pids.append(self._process.pid)

    def train(self, gradient_steps, batch_size=64):
        super().train(gradient_steps, batch_size)
        self.acting_at_call.append(_weights(self.policy.actor))
        self.schedulers.append(os.sched_getscheduler(self._process.pid))


def test_the_learner_process_trains_and_hands_over_after_every_round():
    model = _model(_env(), cls=WatchedProcess)
    start = _weights(model.policy.actor)
    critic, ent = _weights(model.critic), model.log_ent_coef.item()
    model.learn(total_timesteps=200)
    rounds = (200 - 40) // 8
    assert model._n_updates == rounds * 8 and model.handovers == rounds
    assert len(set(model.pids)) == 1 and model.pids[0] != os.getpid()
    assert model._process is None                             # stopped at the end of learn
    calls = model.acting_at_call
    # Round 1 trains while round 2 is collected with the initial weights; from then on every
    # hand-over brings the weights of one more round.
    assert _same(calls[0], start)
    assert all(not _same(calls[k], calls[k - 1]) for k in range(1, len(calls)))
    # At the end the model has the learner's whole state: actor, critics, entropy coefficient.
    assert not _same(_weights(model.policy.actor), calls[-1])
    assert not _same(_weights(model.critic), critic) and model.log_ent_coef.item() != ent
    assert isinstance(model.replay_buffer, TrackedReplayBuffer)
    assert model.replay_buffer.size() == 200
    # By default it trains in the CPU time the robot side leaves (it has answered rounds, so
    # it has set its priority by the last one).
    assert model.schedulers[-1] == os.SCHED_IDLE


def test_the_learner_process_can_run_at_the_robot_sides_priority():
    model = _model(_env(), cls=WatchedProcess)
    model.learner_priority = 'normal'
    model.learn(total_timesteps=64)
    assert model._n_updates == 3 * 8 and model.schedulers[-1] == os.SCHED_OTHER
    model.learner_priority = 'realtime'
    with pytest.raises(ValueError, match="learner_priority must be one of idle, normal, got "
                                         "'realtime'"):
        model.learn(total_timesteps=8)


def test_the_learner_process_loads_the_model_before_the_first_round():
    model = _model(_env(), cls=ProcessOverlappedSAC)
    model._start()
    try:
        # Sent when the process starts: loaded (and answered) before any round is asked for.
        assert model._loading and model._answer('load') is None
    finally:
        model._stop()
    # A model the learner process cannot load fails the first round, with its traceback.
    model.save = lambda f: f.write(b'not a model')
    with pytest.raises(RuntimeError, match='loading the model in the learner process failed') \
            as info:
        model.learn(total_timesteps=60)
    assert 'Traceback' in str(info.value) and model._process is None


def test_the_learner_process_is_deterministic():
    """Round r sees exactly the transitions up to round r, and the learner draws from its
    own seeded generators: the same seed gives the same run."""
    runs = []
    for _ in range(2):
        model = _model(_env(), cls=ProcessOverlappedSAC)
        model.learn(total_timesteps=104)
        buf = model.replay_buffer
        runs.append((_weights(model.policy), buf.actions[:buf.pos].copy()))
    assert _same(runs[0][0], runs[1][0])
    assert np.array_equal(runs[0][1], runs[1][1])


def test_a_dead_learner_process_is_reported_and_the_run_keeps_its_data():
    class Kill(BaseCallback):
        def _on_step(self):
            if self.model.num_timesteps == 60:
                os.kill(self.model._process.pid, signal.SIGKILL)
            return True

    model = _model(_env(), cls=ProcessOverlappedSAC)
    with pytest.raises(RuntimeError, match=r'learner process died \(exit code -9\)'):
        model.learn(total_timesteps=200, callback=Kill())
    assert model._process is None
    assert model.replay_buffer.size() >= 60                  # the collected steps are kept


def test_a_failing_round_of_the_learner_process_is_raised_with_its_traceback():
    class Failing(ProcessOverlappedSAC):
        def train(self, gradient_steps, batch_size=64):
            super().train(gradient_steps, -1)                 # a batch of -1 cannot be drawn

    model = _model(_env(), cls=Failing)
    with pytest.raises(RuntimeError, match='learner process failed') as info:
        model.learn(total_timesteps=120)
    assert 'Traceback' in str(info.value) and model._process is None


def test_the_learner_is_a_thread_or_a_process_and_nothing_else(tmp_path):
    assert overlapped_class(SacConfig(learner='thread')) is OverlappedSAC
    assert overlapped_class(SacConfig(learner='process')) is ProcessOverlappedSAC
    with pytest.raises(ValueError, match="sac.learner must be one of thread, process, got 'gpu'"):
        overlapped_class(SacConfig(learner='gpu'))
    with pytest.raises(ValueError, match="sac.learner_priority must be one of idle, normal, "
                                         "got 'high'"):
        overlapped_class(SacConfig(learner='process', learner_priority='high'))
    cfg = TrainConfig(episodes=2, run='demo', runs_dir=str(tmp_path), tensorboard=False,
                      progress=False)
    sac = SacConfig(overlap=True, learner='process')
    with pytest.raises(ValueError, match='sac.learner process does not take demonstrations'):
        train(_env, cfg, sac, demos=([object()], ['demo.json']))
