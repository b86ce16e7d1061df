"""Checkpoints hold exactly the transitions of the logged episodes (real SB3, sim and SCT)."""
import pickle

from sct_learner.config import SacConfig, TrainConfig
from sct_sim.env import InProcessBackend, SctGymEnv
from sct_learner.training import train

STEPS = 6  # sim step limit: short episodes


def _make_env(first):
    backend = InProcessBackend('sct-shaped', sim_params={'max_steps': STEPS})
    return SctGymEnv(backend, first_episode=first)


def _buffer(run_dir):
    with open(run_dir / 'checkpoints' / 'replay_buffer.pkl', 'rb') as f:
        return pickle.load(f)


def _buffered(run_dir):
    return _buffer(run_dir).size()


def _logged(run_dir):
    import json
    lines = (run_dir / 'episodes.jsonl').read_text().splitlines()
    return sum(json.loads(line)['length'] for line in lines), len(lines)


def test_every_checkpoint_holds_the_last_transition_of_its_episode(tmp_path):
    cfg = TrainConfig(episodes=2, run='ck', runs_dir=str(tmp_path), checkpoint_every=1,
                      tensorboard=False, progress=False, stop_success_rate=0.0)
    sac = SacConfig(buffer_size=500, learning_starts=10_000)
    result = train(_make_env, cfg, sac)
    steps, episodes = _logged(result.run_dir)
    assert episodes == 2 and steps == 2 * STEPS
    assert _buffered(result.run_dir) == steps
    # Stored as SB3 stores them: one chain of observations per episode, ending in done.
    buf = _buffer(result.run_dir)
    n = buf.size()
    dones = buf.dones[:n, 0]
    assert dones.tolist() == [float((i + 1) % STEPS == 0) for i in range(n)]
    for i in range(n - 1):
        if not dones[i]:
            assert (buf.next_observations[i] == buf.observations[i + 1]).all()
    # A resumed run continues with exactly the transitions of the episodes in its log.
    more = TrainConfig(**{**cfg.__dict__, 'episodes': 4})
    result = train(_make_env, more, sac, resume=True)
    steps, episodes = _logged(result.run_dir)
    assert episodes == 4
    assert _buffered(result.run_dir) == steps


def test_a_periodic_checkpoint_is_exact_too(tmp_path):
    # checkpoint_every=1: when episode k + 1 resets the robot, the checkpoint of episode k
    # is written already, with the k episodes' transitions and nothing else.
    cfg = TrainConfig(episodes=3, run='ck', runs_dir=str(tmp_path), checkpoint_every=1,
                      tensorboard=False, progress=False, stop_success_rate=0.0)
    sac = SacConfig(buffer_size=500, learning_starts=10_000)
    seen = []

    def make_env(first):
        env = _make_env(first)
        inner = env.backend.reset

        def reset(episode, seed):
            ck = tmp_path / 'ck' / 'checkpoints' / 'replay_buffer.pkl'
            if ck.exists():
                seen.append((episode, _buffered(tmp_path / 'ck')))
            return inner(episode, seed)
        env.backend.reset = reset
        return env

    train(make_env, cfg, sac)
    assert [n for _, n in seen] == [(ep - 1) * STEPS for ep, _ in seen] and len(seen) == 2


def test_an_episode_cut_short_leaves_no_transition_in_the_checkpoint(tmp_path):
    # The robot stops answering in the middle of episode 2 (the graph backend raises there).
    cfg = TrainConfig(episodes=3, run='ck', runs_dir=str(tmp_path), checkpoint_every=0,
                      tensorboard=False, progress=False, stop_success_rate=0.0)
    sac = SacConfig(buffer_size=500, learning_starts=10_000)

    def make_env(first):
        env = _make_env(first)
        inner = env.backend.step

        def step(episode, step, action):
            if episode == 2 and step == 3:
                raise RuntimeError('the graph stopped answering')
            return inner(episode, step, action)
        env.backend.step = step
        return env

    try:
        train(make_env, cfg, sac)
    except RuntimeError:
        pass
    steps, episodes = _logged(tmp_path / 'ck')
    assert episodes == 1
    assert _buffered(tmp_path / 'ck') == steps == STEPS


def test_a_crash_between_checkpoint_and_log_is_completed_on_resume(tmp_path):
    cfg = TrainConfig(episodes=2, run='ck', runs_dir=str(tmp_path), checkpoint_every=1,
                      tensorboard=False, progress=False, stop_success_rate=0.0)
    sac = SacConfig(buffer_size=500, learning_starts=10_000)
    train(_make_env, cfg, sac)
    log = tmp_path / 'ck' / 'episodes.jsonl'
    # The learner died after writing episode 2's checkpoint, before logging it.
    log.write_text(log.read_text().splitlines(keepends=True)[0])
    more = TrainConfig(**{**cfg.__dict__, 'episodes': 3})
    train(_make_env, more, sac, resume=True)
    import json
    episodes = [json.loads(line)['episode'] for line in log.read_text().splitlines()]
    assert episodes == [1, 2, 3]
    assert _buffered(tmp_path / 'ck') == _logged(tmp_path / 'ck')[0] == 3 * STEPS


def test_layer_norm_critics_learn_and_come_back_from_a_checkpoint(tmp_path):
    import torch
    from stable_baselines3 import SAC
    cfg = TrainConfig(episodes=2, run='ln', runs_dir=str(tmp_path), checkpoint_every=1,
                      tensorboard=False, progress=False, stop_success_rate=0.0)
    sac = SacConfig(buffer_size=500, learning_starts=4, batch_size=4, critic_layer_norm=True)
    result = train(_make_env, cfg, sac)

    def norms(model):
        return [m for m in model.critic.modules() if isinstance(m, torch.nn.LayerNorm)], \
            [m for m in model.critic_target.modules() if isinstance(m, torch.nn.LayerNorm)]

    model = SAC.load(result.run_dir / 'model.zip')
    critic, target = norms(model)
    assert len(critic) == len(target) == 4         # two hidden layers in each of two critics
    assert any(not torch.equal(n.weight, torch.ones_like(n.weight)) for n in critic)
    # A resumed run reads the setting from its config and goes on with the same critics.
    more = TrainConfig(**{**cfg.__dict__, 'episodes': 3})
    result = train(_make_env, more, SacConfig(buffer_size=500), resume=True)
    assert len(norms(SAC.load(result.run_dir / 'model.zip'))[0]) == 4


def test_the_networks_read_the_scaled_positions_and_the_buffer_keeps_metres(tmp_path):
    import numpy as np
    import pytest
    import torch
    from stable_baselines3 import SAC
    cfg = TrainConfig(episodes=2, run='scaled', runs_dir=str(tmp_path), checkpoint_every=1,
                      tensorboard=False, progress=False, stop_success_rate=0.0)
    sac = SacConfig(buffer_size=500, learning_starts=4, batch_size=4, position_scale=10.0)
    result = train(_make_env, cfg, sac)
    obs = _buffer(result.run_dir).observations[:2 * STEPS, 0]
    assert np.abs(obs[:, :3]).max() < 1.5                # metres in the buffer
    model = SAC.load(result.run_dir / 'model.zip')
    for net in (model.actor, model.critic, model.critic_target):
        seen = net.features_extractor(torch.as_tensor(obs)).numpy()
        np.testing.assert_allclose(seen[:, :3], 10.0 * obs[:, :3], rtol=1e-6)
        np.testing.assert_allclose(seen[:, 3:], obs[:, 3:], rtol=1e-6)
    # A resumed run goes on with the scale its model was made with.
    more = TrainConfig(**{**cfg.__dict__, 'episodes': 3})
    result = train(_make_env, more, SacConfig(buffer_size=500), resume=True)
    again = SAC.load(result.run_dir / 'model.zip').actor.features_extractor
    assert again.scale.tolist() == [10.0, 10.0, 10.0, 1.0, 1.0, 1.0]
    with pytest.raises(ValueError, match='position_scale must be > 0, got -1'):
        SacConfig(position_scale=-1.0).sb3_kwargs('shaped')
