"""Demonstrations and interventions in process: scripted episodes through the SCT become buffer
transitions with the run's rewards, a person's steps are stored as executed and marked."""
import json

import numpy as np
import pytest

from sct_learner.config import SacConfig, TrainConfig
from sct_learner.demos import (DemoEpisode, ScriptedPerson, all_transitions, demo_transitions,
                               pose_from_observation, replay_engine, scripted_demos)
from sct_sim.env import InProcessBackend, SctGymEnv
from sct_learner.training import train


class Recording(InProcessBackend):
    """The in-process backend, keeping every step's reward as the engine computed it."""

    def __init__(self, condition):
        super().__init__(condition)
        self.rewards = []

    def step(self, episode, step, action, person=False):
        t = super().step(episode, step, action, person)
        self.rewards.append(t.reward)
        return t


@pytest.fixture(scope='module')
def shaped_demos():
    backend = Recording('sct-shaped')
    demos = scripted_demos(backend, [11, 12])
    return demos, backend.rewards


def test_replayed_demos_give_the_rewards_the_engine_gave_online(shaped_demos):
    demos, online = shaped_demos
    assert [d.outcome for d in demos] == ['success', 'success']  # the stand-in pours
    transitions = all_transitions(demos, replay_engine('sct-shaped'))
    assert len(transitions) == sum(d.length for d in demos) == len(online)
    assert [t[2] for t in transitions] == pytest.approx(online, abs=1e-9)
    ends = [i for i, t in enumerate(transitions) if t[4] or t[5]]
    assert ends == [demos[0].length - 1, len(transitions) - 1]
    assert all(t[4] and not t[5] for t in (transitions[e] for e in ends))  # success: terminal


def test_a_sparse_run_gets_the_sparse_reward_of_the_same_episodes(shaped_demos):
    demos, _ = shaped_demos
    sparse = demo_transitions(demos[0], replay_engine('sct-sparse'))
    from sct_core.rewards import action_cost, make_reward
    weights = make_reward('sct-sparse').params.action_weights or None   # sct-sparse's R
    expected = [-action_cost(t[1].astype(float).tolist(), weights) for t in sparse]
    expected[-1] += 20.0                        # the success's terminal reward
    assert [t[2] for t in sparse] == pytest.approx(expected, abs=1e-6)
    # the next observation of a step is the observation of the next step
    assert all(np.array_equal(a[3], b[0]) for a, b in zip(sparse, sparse[1:]))


def test_poses_rebuilt_from_observations_replay_the_same(shaped_demos):
    """The bag path rebuilds each pose from the status observation and the target frame."""
    demo = shaped_demos[0][0]
    engine = replay_engine('sct-shaped')
    exact = demo_transitions(demo, engine)
    target = demo.scene['mug_tip']
    rebuilt = DemoEpisode(demo.scene, [demo.tool_poses[0]] + [
        pose_from_observation(t[3], target) for t in exact], demo.actions, demo.outcome)
    again = demo_transitions(rebuilt, engine)
    assert [t[2] for t in again] == pytest.approx([t[2] for t in exact], abs=1e-4)


def test_bad_demos_are_refused_naming_the_problem(shaped_demos):
    demo = shaped_demos[0][0]
    with pytest.raises(ValueError, match='4 tool poses for 2 actions'):
        DemoEpisode(demo.scene, demo.tool_poses[:4], demo.actions[:2], 'success')
    with pytest.raises(ValueError, match="outcome 'aborted' is not one of"):
        DemoEpisode(demo.scene, demo.tool_poses[:3], demo.actions[:2], 'aborted')
    with pytest.raises(ValueError, match="3 inputs per action, the run's template 'none' has 6"):
        demo_transitions(demo, replay_engine('shaped'))
    with pytest.raises(ValueError, match='6 finite values'):
        pose_from_observation([0.0] * 5, demo.scene['mug_tip'])


class TakesOver:
    """A person who drives steps [start, stop) of every episode with the scripted pour."""

    def __init__(self, start, stop):
        self.start, self.stop = start, stop
        self.pour = ScriptedPerson()
        self.given = {}

    def command(self, episode, step, observation, state):
        if not self.start <= step < self.stop:
            return None
        self.given[step] = self.pour.command(observation, state)
        return self.given[step]


SMALL = dict(learning_starts=50, demo_hold_steps=50, buffer_size=5000, bc_steps=20,
             critic_warmup_steps=20, batch_size=64)


def test_demos_fill_the_buffer_and_an_intervention_enters_it_marked(tmp_path, shaped_demos):
    demos, _ = shaped_demos
    transitions = all_transitions(demos, replay_engine('sct-shaped'))
    person = TakesOver(10, 25)
    cfg = TrainConfig(episodes=1, runs_dir=str(tmp_path), run='r', progress=False,
                      tensorboard=False, stop_success_rate=0.0)

    def make_env(first):
        return SctGymEnv(InProcessBackend('sct-shaped'), first_episode=first, person=person)

    train(make_env, cfg, SacConfig(**SMALL),
          demos=(transitions, [{'source': d.source} for d in demos]))
    info = json.loads((tmp_path / 'r' / 'demos.json').read_text())
    assert info['transitions'] == len(transitions) and info['episodes'] == 2
    assert info['critic_layer_norm'] is False         # SacConfig's default
    record = json.loads((tmp_path / 'r' / 'episodes.jsonl').read_text().splitlines()[0])
    assert record['intervention_steps'] == 15
    from stable_baselines3.common.save_util import load_from_pkl
    buf = load_from_pkl(tmp_path / 'r' / 'checkpoints' / 'replay_buffer.pkl')
    n = len(transitions)
    assert buf.pos == n + record['length']
    assert buf.person[:n].all()                       # the demonstrations
    online = buf.person[n:buf.pos]
    assert np.flatnonzero(online).tolist() == list(range(10, 25))   # the intervention
    # the buffer holds the person's commands as executed, not the policy's samples
    stored = buf.actions[n + 10:n + 25, 0]
    given = np.clip([person.given[k] for k in range(10, 25)], -1, 1)
    assert stored == pytest.approx(given.astype(np.float32))
    assert buf.rewards[:n, 0] == pytest.approx([t[2] for t in transitions])
    assert buf.person_count() == n + 15


def test_half_of_each_minibatch_is_the_persons():
    from gymnasium import spaces
    from sct_learner.training import MarkedReplayBuffer
    box = spaces.Box(-1.0, 1.0, (1,), np.float32)
    buf = MarkedReplayBuffer(1000, box, box, person_fraction=0.5)
    for i in range(1000):
        buf.add(np.array([[i]]), np.array([[i]]), np.array([[0.0]]), np.array([0.0]),
                np.array([False]), [{'person': i < 10}])
    np.random.seed(1)
    picked = buf.sample(200).observations[:, 0].numpy()
    assert np.sum(picked < 10) >= 100        # 100 drawn from the 10 person's, + uniform ones
    assert np.sum(picked < 10) < 110


def test_behaviour_cloning_keeps_the_policy_narrow_at_an_input_held_at_its_end_stop():
    # A person at full input holds the approach input at its end stop; fitted to +-1 itself,
    # a squashed Gaussian's likelihood grows with its spread, and half its samples land at
    # the other end stop.
    import dataclasses
    import torch
    from stable_baselines3 import SAC
    from sct_learner.training import behaviour_cloning
    backend = InProcessBackend('sct-shaped')
    person = dataclasses.replace(ScriptedPerson.for_template(backend.engine.template),
                                 speed=1.0, tilt=1.0)
    demos = scripted_demos(backend, [11, 12], person)
    transitions = all_transitions(demos, replay_engine('sct-shaped'))
    actions = np.stack([t[1] for t in transitions])
    assert (np.abs(actions) >= 0.999).mean(axis=0).max() > 0.9
    env = SctGymEnv(backend)
    sac = SacConfig(buffer_size=1000)
    torch.set_num_threads(sac.torch_threads)
    model = SAC('MlpPolicy', env, seed=0, **sac.sb3_kwargs('sct-shaped'))
    behaviour_cloning(model, transitions, sac.bc_steps, sac.batch_size, 0)
    obs = torch.as_tensor(np.stack([t[0] for t in transitions]))
    with torch.no_grad():
        _, log_std, _ = model.actor.get_action_dist_params(obs)
        sampled = model.actor(obs, deterministic=False).numpy()
    assert log_std.mean(dim=0).max() < -1.0, log_std.mean(dim=0)
    # sampled actions keep the demonstrated direction of every held input
    held = np.abs(actions) >= 0.999
    assert (np.sign(sampled[held]) == np.sign(actions[held])).mean() > 0.95


def test_the_stand_ins_pours_are_worth_more_than_standing_still(shaped_demos):
    # At the person's pace the shaped reward pays for the demonstrated motion (at full input
    # each step costs more than its progress earns, and the learner unlearns the pours).
    demos, _ = shaped_demos
    transitions = all_transitions(demos, replay_engine('sct-shaped'))
    gamma = SacConfig().gamma
    returns, ret, k = [], 0.0, 0
    for _, _, reward, _, terminated, truncated in transitions:
        ret += gamma ** k * reward
        k += 1
        if terminated or truncated:
            returns.append(ret)
            ret, k = 0.0, 0
    assert [d.outcome for d in demos] == ['success', 'success']
    assert min(returns) > 0.0, returns
    assert max(abs(a).max() for d in demos for a in d.actions) <= 0.5


def test_an_unsteady_stand_in_varies_its_commands_and_repeats_them_for_a_scene():
    import dataclasses
    from sct_learner.demos import scripted_demo_set
    backend = InProcessBackend('sct-shaped')
    exact = ScriptedPerson.for_template(backend.engine.template)
    unsteady = dataclasses.replace(exact, unsteadiness=0.1)
    first, again = (scripted_demos(backend, [11], unsteady)[0] for _ in range(2))
    steady = scripted_demos(backend, [11], exact)[0]
    assert np.array_equal(np.stack(first.actions), np.stack(again.actions))
    # Each command is the script's plus the hand's spread: the first, from the same reset,
    # differs from the exact script's by about 0.1 per input.
    diff = first.actions[0] - steady.actions[0]
    assert 0 < np.abs(diff).max() < 0.5
    assert first.outcome == steady.outcome == 'success'
    # The experiment's demonstration sets say how they were driven.
    _, sources = scripted_demo_set(backend, 0, 1)
    assert sources[0]['unsteadiness'] == 0.1
    with pytest.raises(ValueError, match='unsteadiness must be 0 or more, got -0.1'):
        ScriptedPerson(unsteadiness=-0.1)
