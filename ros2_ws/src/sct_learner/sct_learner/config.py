"""Hyper-parameters and run settings of the learner, as documented dataclasses.

Values come from the defaults below, then a YAML file, then ROS parameters or command-line
overrides.  ``from_mapping`` validates every key and type and names the bad one.
"""
from __future__ import annotations

import dataclasses
import pathlib
import typing

import yaml

CONDITIONS = ('sct-shaped', 'sct-sparse', 'shaped', 'sparse')
FEEDBACK = ('sim', 'operator')
TELEOP = ('off', 'interventions', 'demos')


#: The scripted stand-in's unsteadiness (sct_learner.demos.ScriptedPerson) in the
#: demonstration sets of ``experiment --demos`` (``--demo-unsteadiness`` changes it) and in
#: the scripted_person node (its ``unsteadiness`` parameter).
DEMO_UNSTEADINESS = 0.1


@dataclasses.dataclass
class SacConfig:
    """Soft Actor-Critic settings; defaults are those of the paper (Section VI-A)."""

    buffer_size: int = 1_000_000
    """Replay buffer capacity in transitions."""
    gamma: float = 0.95
    """Discount factor."""
    tau: float = 0.02
    """Soft update coefficient of the target networks."""
    train_freq: int = 8
    """Environment steps between two training phases."""
    gradient_steps: int = 8
    """Gradient steps per training phase."""
    learning_starts: int = 1000
    """Environment steps collected with the initial policy before learning starts.  A run
    that starts from demonstrations acts with its policy from the first step and trains its
    critics from there (see demo_hold_steps)."""
    batch_size: int = 256
    """Minibatch size of a gradient step."""
    learning_rate: float = 3e-4
    """Adam learning rate of actor, critics and entropy coefficient (SB3's default)."""
    hidden_sct: int = 64
    """Neurons in each of the two hidden layers with an SCT (paper: 64)."""
    hidden_no_sct: int = 150
    """Neurons in each of the two hidden layers without an SCT (paper: 150)."""
    ent_coef: str = 'auto'
    """Entropy coefficient: 'auto' (learned, SB3's default) or a number as a string."""
    device: str = 'cpu'
    """Torch device for the networks."""
    person_fraction: float = 0.5
    """Share of each minibatch drawn from the transitions a person drove (demonstrations and
    interventions) while the buffer holds any, as HIL-SERL does; the rest uniformly from the
    whole buffer.  No effect on a run without them."""
    bc_steps: int = 1000
    """Gradient steps fitting the policy to the demonstrations (the log-likelihood of their
    actions, minibatches of batch_size) before learning starts; 0: none."""
    demo_ent_coef: float = 0.1
    """Initial entropy coefficient of a run that starts from demonstrations (with ent_coef
    'auto'; 0: SB3's initial 1.0).  The policy fitted to the demonstrations is far narrower than
    a fresh one, and at 1.0 the entropy term outweighs the per-step rewards (|a^T a| <= 3) and
    blurs it into a random policy before the critics have learned anything."""
    bc_weight: float = 2.5
    """Weight of the behaviour-cloning term (mean squared difference between the policy's
    action and the person's, on the person's transitions) in every policy update of a run
    that started from demonstrations; 0: plain SAC updates."""
    demo_hold_steps: int = 250
    """Steps a run that starts from demonstrations acts with its policy held (the critics
    learning) before the policy's own updates start: some two episodes, so that the first
    updates follow critics that have seen the policy act.  learning_starts' 1000 steps are a
    random warm-up that fills an empty buffer; held that long, the behaviour-cloned policy
    repeats its misses for some eight episodes (RL-SCT-Shaped with 5 demonstrations, seeds
    0-4: 52.6 episodes to 0.9 on average held 1000 steps, bench/results/demos-hold1000; 38.4
    held 250, bench/results/demos-exact; both with the exact script as the stand-in)."""
    critic_warmup_steps: int = 2000
    """SAC updates on the demonstrations with the policy held, after the behaviour cloning and
    before the first step (the critics learn the demonstrated policy's value); 0: none."""
    critic_layer_norm: bool = False
    """LayerNorm after each hidden layer of the critics (sct_learner.policies.LayerNormSACPolicy);
    off: SB3's plain MLP critics, the paper's.  Meant for runs from demonstrations: a plain
    critic fitted to a few hundred demonstrated transitions extrapolates freely to the actions
    they lack, and the policy, released from the demonstrations, follows it away from them;
    LayerNorm bounds that (as RLPD finds).  bench/README.md, "Learning from demonstrations",
    measures it with and without demonstrations, and "Fig. 5" with RL-Shaped, where the plain
    critics also value states far above the returns that follow them."""
    position_scale: float = 1.0
    """Factor on the observation's three position coordinates (metres) before the networks see
    them (sct_learner.policies.ScaledInput); the rotation vector (radians) is left as it is.
    1: the pose in metres, as stored in the buffer, the logs and the bags.  The observation is
    unchanged everywhere else; only the networks' first layer sees the scaled input."""
    torch_threads: int = 1
    """CPU threads of torch.  One is fastest for these small networks: more threads spin
    against the sim and the other nodes for the same cores (measured 15x slower with 2).
    With overlap, the actor and the learner thread each run their own torch work on it."""
    overlap: bool = False
    """Actor / learner split: gradient steps run in a learner thread while the robot executes
    the next train_freq steps; the actor gets the learner's weights after every round, one
    round (train_freq steps, gradient_steps updates) behind sequential SAC.  Off: SB3's
    sequential schedule, bit-identical between the in-process backend and the graph."""
    learner: str = 'thread'
    """Where the overlapped split runs its gradient steps: 'thread' (a learner thread of the
    training process) or 'process' (a learner process of its own, on another core, with a
    copy of the replay buffer kept in step; deterministic on one machine; no demonstrations).
    No effect without overlap."""
    learner_priority: str = 'idle'
    """CPU priority of the learner process (learner 'process'): 'idle' (Linux SCHED_IDLE: it
    trains in the CPU time the robot side leaves and yields a core at once when the sim, the
    engine or the actor wakes; through the graph on 2 cores, two runs back to back: 94.2
    against 86.9 steps/s, bench/README.md "Graph overhead") or 'normal' (the same priority as
    the robot side, which then waits for a core behind gradient steps)."""

    def hidden(self, condition: str) -> int:
        """Width of the hidden layers for a condition (SCT conditions use the smaller net)."""
        return self.hidden_sct if condition.startswith('sct-') else self.hidden_no_sct

    def sb3_kwargs(self, condition: str) -> dict:
        """Keyword arguments for stable_baselines3.SAC."""
        ent = self.ent_coef if self.ent_coef.startswith('auto') else float(self.ent_coef)
        return dict(buffer_size=self.buffer_size, gamma=self.gamma, tau=self.tau,
                    train_freq=self.train_freq, gradient_steps=self.gradient_steps,
                    learning_starts=self.learning_starts, batch_size=self.batch_size,
                    learning_rate=self.learning_rate, ent_coef=ent, device=self.device,
                    policy_kwargs=self.policy_kwargs(condition))

    def policy_kwargs(self, condition: str) -> dict:
        """SB3 policy_kwargs: the hidden layers, and the input scale where it is not 1."""
        width = self.hidden(condition)
        kwargs = dict(net_arch=[width, width])
        if not self.position_scale > 0:
            raise ValueError(f'sac.position_scale must be > 0, got {self.position_scale!r}')
        if self.position_scale != 1.0:
            from .policies import ScaledInput
            s = float(self.position_scale)
            kwargs.update(features_extractor_class=ScaledInput,
                          features_extractor_kwargs={'scale': [s, s, s, 1.0, 1.0, 1.0]})
        return kwargs


@dataclasses.dataclass
class TrainConfig:
    """What one training run does and where it writes."""

    condition: str = 'sct-shaped'
    """One of sct-shaped (default), sct-sparse, shaped, sparse."""
    episodes: int = 300
    """Episode budget of the run (counting episodes of earlier sessions of a resumed run)."""
    stop_window: int = 20
    """Episodes in the window of the stop rule and of the running success rate."""
    stop_success_rate: float = 0.9
    """Stop once the success rate over the last stop_window episodes reaches this; 0 = never."""
    seed: int = 0
    """Seed of the policy and of the scene randomisation (episode k uses seed*100003 + k)."""
    runs_dir: str = 'runs'
    """Folder holding one sub-folder per run."""
    run: str = ''
    """Name of the run folder; empty: <condition>-s<seed>-<date>-<time>."""
    checkpoint_every: int = 25
    """Episodes between checkpoints of the model and the replay buffer; 0 = only at the end."""
    save_replay_buffer: bool = True
    """Include the replay buffer in checkpoints (needed for an exact resume; can be large)."""
    step_timeout: float = 10.0
    """Seconds to wait for the status answering an action before declaring the graph silent."""
    reset_timeout: float = 60.0
    """Seconds to wait for /sct/reset_episode to answer."""
    reset_retry: float = 2.0
    """Seconds without an answer from /sct/reset_episode before the same request goes again
    (then twice as long each time); 0 = never.  The engine answers a resend without a second
    reset."""
    outcome_timeout: float = 0.0
    """Seconds to wait for an operator's judgment; 0 = wait for ever (reminding the operator)."""
    feedback: str = 'sim'
    """Who judges episodes: 'sim' (automatic judge) or 'operator' (a person, topic-based)."""
    teleop: str = 'off'
    """A person at `ros2 run sct_learner teleop`: 'off'; 'interventions' (the person may take
    over from the policy at any step and hand back; those steps are the person's in the
    buffer and the log); 'demos' (the person drives every step and nothing is learned: a
    demonstration recording, kept in the run's bag)."""
    tensorboard: bool = True
    """Write TensorBoard logs under the run folder."""
    progress: bool = True
    """Show a progress bar with the running success rate."""

    def validate(self) -> 'TrainConfig':
        if self.condition not in CONDITIONS:
            raise ValueError(f'condition {self.condition!r} is not one of {", ".join(CONDITIONS)}')
        if self.feedback not in FEEDBACK:
            raise ValueError(f'feedback {self.feedback!r} is not one of {", ".join(FEEDBACK)}')
        if self.teleop not in TELEOP:
            raise ValueError(f'teleop {self.teleop!r} is not one of {", ".join(TELEOP)}')
        for name in ('episodes', 'stop_window'):
            if getattr(self, name) < 1:
                raise ValueError(f'{name} must be at least 1, got {getattr(self, name)}')
        if not 0.0 <= self.stop_success_rate <= 1.0:
            raise ValueError(f'stop_success_rate must be in [0, 1], got {self.stop_success_rate}')
        for name in ('step_timeout', 'reset_timeout'):
            if not getattr(self, name) > 0:
                raise ValueError(f'{name} must be positive, got {getattr(self, name)}')
        if not self.reset_retry >= 0:
            raise ValueError(f'reset_retry must be >= 0 (0: never), got {self.reset_retry}')
        return self

    def episode_seed(self, episode: int) -> int:
        """Scene seed of an episode: distinct per episode, reproducible per run seed."""
        return self.seed * 100003 + episode


def _coerce(value, annotation: str, key: str, source: str):
    kind = {'int': int, 'float': float, 'str': str, 'bool': bool}[annotation]
    if kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ('true', 'false'):
            return value.lower() == 'true'
    elif kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    elif kind is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    elif kind is str and isinstance(value, (str, int, float)) and not isinstance(value, bool):
        return str(value)
    elif isinstance(value, str):
        try:
            return kind(value)
        except ValueError:
            pass
    raise ValueError(f'{source}: key {key!r} expects {annotation}, got {value!r}')


T = typing.TypeVar('T')


def _coerced(cls, mapping: dict, source: str) -> dict:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(mapping) - set(fields))
    if unknown:
        raise ValueError(f'{source}: unknown key(s) {", ".join(unknown)} for {cls.__name__}; '
                         f'known: {", ".join(fields)}')
    return {k: _coerce(v, fields[k].type, k, source) for k, v in mapping.items()}


def from_mapping(cls: typing.Type[T], mapping: dict, source: str = 'configuration') -> T:
    """Build dataclass ``cls`` from a mapping, rejecting unknown keys and wrong types."""
    return cls(**_coerced(cls, mapping, source))


def merged(config: T, overrides: dict, source: str) -> T:
    """A copy of a dataclass with some fields replaced, validated like from_mapping."""
    return dataclasses.replace(config, **_coerced(type(config), overrides, source))


def load_yaml(path) -> tuple[TrainConfig, SacConfig]:
    """Read a YAML file with optional sections ``train:`` and ``sac:``."""
    path = pathlib.Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f'{path}: cannot read learner configuration: {exc}') from exc
    if not isinstance(data, dict) or set(data) - {'train', 'sac'}:
        raise ValueError(f'{path}: expected a mapping with sections train and/or sac')
    train = from_mapping(TrainConfig, data.get('train') or {}, f'{path} [train]')
    sac = from_mapping(SacConfig, data.get('sac') or {}, f'{path} [sac]')
    return train.validate(), sac
