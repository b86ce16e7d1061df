"""The overlapped actor / learner split trains with real SB3 SAC on the real sim and SCT: its
gradient steps run in the learner thread, the actor gets the weights one round late, exactly,
and runs checkpoint, resume and log as sequential ones do."""
import json
import threading

import numpy as np
import torch

from sct_learner.config import SacConfig, TrainConfig
from sct_sim.env import InProcessBackend, SctGymEnv
from sct_learner.overlapped import LockedReplayBuffer, OverlappedSAC
from sct_learner.training import train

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


def test_an_overlapped_run_logs_checkpoints_and_resumes(tmp_path):
    cfg = TrainConfig(episodes=6, run='ov', runs_dir=str(tmp_path), checkpoint_every=1,
                      tensorboard=False, progress=False, stop_success_rate=0.0)
    sac = SacConfig(buffer_size=2000, learning_starts=20, overlap=True)
    result = train(_env, cfg, sac)
    run = result.run_dir
    lines = [json.loads(x) for x in (run / 'episodes.jsonl').read_text().splitlines()]
    assert [r['episode'] for r in lines] == list(range(1, 7))
    model = OverlappedSAC.load(run / 'checkpoints' / 'model.zip')
    model.load_replay_buffer(run / 'checkpoints' / 'replay_buffer.pkl')
    # The checkpoint holds exactly the logged transitions, and the learner trained.
    assert model.replay_buffer.size() == sum(r['length'] for r in lines)
    assert model._n_updates > 0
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
