"""One training run of SB3 SAC on an SctGymEnv: logging, checkpoints, resume, stop rule, report.

ROS-free: the same loop trains on the in-process backend and on the ROS graph.

A run folder ``runs/<run>/`` holds
  episodes.jsonl       one line per finished episode (see episode_log)
  config.yaml          the train and sac settings of the run
  checkpoints/         model.zip, replay_buffer.pkl and checkpoint.json of the latest checkpoint
  tensorboard/         TensorBoard event files
  demos.json           the demonstrations the buffer was filled with before learning, if any
  model.zip            the final model
  learning_curves.png  success, spill and collision rate against episodes
  logs/                each node's console output when `bringup` started the run
"""
from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import time
from typing import Callable, Optional

import numpy as np
import yaml
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

from sct_learner import graph
from sct_learner.buffers import MarkedReplayBuffer  # checkpoints may name it here
from sct_learner.config import SacConfig, TrainConfig, from_mapping
from sct_sim.env import SctGymEnv
from sct_learner.episode_log import EpisodeLog, EpisodeRecord
from sct_learner.overlapped import (OverlappedSAC, ProcessOverlappedSAC, buffer_lock,
                                   check_priority, join_learner)
from sct_learner.plots import episodes_to_rate, plot_learning_curves
from sct_learner.policies import LayerNormSACPolicy


def default_run_name(cfg: TrainConfig) -> str:
    return graph.default_run_name(cfg.condition, cfg.seed)


@dataclasses.dataclass
class RunResult:
    run_dir: pathlib.Path
    episodes: int
    """Episodes in the log (all sessions)."""
    success_rate: float
    """Success rate over the last stop_window episodes."""
    episodes_to_threshold: Optional[int]
    """First episode at which the windowed success rate reached stop_success_rate."""
    stopped_by_rule: bool
    wall_time: float
    steps_total: int


def _atomic(path: pathlib.Path, write: Callable[[pathlib.Path], None]):
    """Write through a temporary sibling and rename, so a crash never leaves half a file."""
    tmp = path.with_name(path.name + '.tmp')
    write(tmp)
    # SB3 appends .zip / .pkl when the name lacks it; find what was really written.
    written = tmp if tmp.exists() else next(path.parent.glob(tmp.name + '*'))
    os.replace(written, path)


class Run:
    """Folder, log and checkpoints of one run; ``resume`` reopens an existing folder."""

    def __init__(self, train: TrainConfig, sac: SacConfig, resume: bool = False):
        name = train.run or default_run_name(train)
        self.dir = pathlib.Path(train.runs_dir) / name
        self.ckpt_dir = self.dir / 'checkpoints'
        if resume:
            if not self.dir.is_dir():
                raise ValueError(f'cannot resume run {name!r}: {self.dir} does not exist')
            saved = yaml.safe_load((self.dir / 'config.yaml').read_text())
            # The run's own settings win, except the budget and stop rule, which a resume may
            # extend, and the run-time switches.
            keep = {k: v for k, v in dataclasses.asdict(train).items()
                    if k in ('episodes', 'stop_window', 'stop_success_rate', 'progress',
                             'tensorboard', 'step_timeout', 'reset_timeout', 'reset_retry',
                             'outcome_timeout')}
            saved_train = dict(saved['train'], **keep, run=name, runs_dir=train.runs_dir)
            train = from_mapping(TrainConfig, saved_train, f'{self.dir}/config.yaml [train]')
            sac = from_mapping(SacConfig, saved['sac'], f'{self.dir}/config.yaml [sac]')
        elif self.dir.exists() and any(p.name != 'logs' for p in self.dir.iterdir()):
            raise ValueError(f'run folder {self.dir} exists already: pick another run name or '
                             f'continue it with --resume {name}')
        self.train = dataclasses.replace(train, run=name).validate()
        self.sac = sac
        self.dir.mkdir(parents=True, exist_ok=True)
        self.ckpt_dir.mkdir(exist_ok=True)
        (self.dir / 'config.yaml').write_text(yaml.safe_dump(
            {'train': dataclasses.asdict(self.train), 'sac': dataclasses.asdict(self.sac)},
            sort_keys=False))
        self.log = EpisodeLog(self.dir / 'episodes.jsonl')

    @property
    def checkpoint_model(self) -> pathlib.Path:
        return self.ckpt_dir / 'model.zip'

    def reconcile(self) -> Optional[int]:
        """Complete the log from the checkpoint when a crash came between writing the
        checkpoint of an episode and logging it; returns that episode, or None."""
        path = self.ckpt_dir / 'checkpoint.json'
        if not path.exists():
            return None
        info = json.loads(path.read_text())
        if 'record' not in info or info['episode'] != self.log.next_episode:
            return None
        self.log.append(EpisodeRecord.from_json(info['record']))
        return info['episode']

    def has_checkpoint(self) -> bool:
        return self.checkpoint_model.exists() and (self.ckpt_dir / 'checkpoint.json').exists()

    def save_checkpoint(self, model: SAC, record: Optional[EpisodeRecord] = None):
        """Model, buffer and checkpoint.json.  `record`: an episode the buffer holds that the
        log is about to get; by default the log's last.  checkpoint.json carries the record of
        the newest episode in the buffer, so a resume can complete a log that lost it
        (reconcile)."""
        _atomic(self.checkpoint_model, lambda p: model.save(p))
        if self.train.save_replay_buffer:
            _atomic(self.ckpt_dir / 'replay_buffer.pkl', lambda p: model.save_replay_buffer(p))
        if record is None and self.log.records:
            record = self.log.records[-1]
        info = {'episode': record.episode if record else 0,
                'num_timesteps': int(model.num_timesteps), 'time': time.time()}
        if record is not None:
            info['record'] = record.to_json()
        _atomic(self.ckpt_dir / 'checkpoint.json',
                lambda p: p.write_text(json.dumps(info, indent=1)))


def episode_record(s: dict, cfg: TrainConfig, log: EpisodeLog, wall_time: float) -> EpisodeRecord:
    """The log record of an episode from SctGymEnv's summary `s`."""
    return EpisodeRecord(
        episode=s['episode'], outcome=s['outcome'], ret=float(s['return']),
        length=int(s['length']), spill=bool(s['spill']), collision=bool(s['collision']),
        wall_time=wall_time, steps_total=log.steps_total + int(s['length']),
        intervention_steps=int(s.get('intervention_steps', 0)),
        judge=s.get('judge', 'sim' if cfg.feedback == 'sim' else 'operator'),
        steps_in_state=s.get('steps_in_state', {}),
        constraint_counts=s.get('constraint_counts', {}),
        extra={k: s[k] for k in ('detail', 'balls', 'scene_redraws') if k in s})


class EpisodeCallback(BaseCallback):
    """Logs each finished episode, checkpoints, shows progress and applies the budget and stop rule.

    ``log_episode`` is the environment's ``on_episode_end`` hook: it runs inside env.step,
    before the environment resets the robot for another episode (which on a real robot can
    take minutes), and completes the episode there, in this order:

    1. the episode's last transition is stored: SB3 would store it only after env.step and
       the callback's ``_on_step``;
    2. a checkpoint, when due, is written: the buffer then holds exactly the transitions of
       the logged episodes and this one, and checkpoint.json carries this episode's record;
    3. the record is appended to the log;
    4. when the run goes on, SB3 stores the same transition once more after ``_on_step``: the
       next ``_on_step`` takes that copy back out.  When it stops, ``_on_step`` returns False
       and SB3 stores nothing.

    A crash between 2 and 3 leaves a checkpoint one episode ahead of the log, which a resume
    completes from checkpoint.json (``Run.reconcile``).  With a checkpoint after every episode
    (checkpoint_every = 1), a resumed run therefore continues with exactly the transitions of
    the episodes in its log, whenever it was killed.
    """

    def __init__(self, run: Run, session_start_wall: float, on_episode=None):
        super().__init__()
        self.run = run
        self.cfg = run.train
        self.wall0 = session_start_wall
        self.wall_before = run.log.wall_time
        self.stopped_by_rule = False
        self.on_episode = on_episode
        self.bar = None
        self.keep_going = True
        self._ended = False            # the step in hand ended an episode
        self._rewind = None            # buffer (pos, full) before SB3's copy of a stored step
        self.unlogged = 0              # stored transitions of the episode not yet logged
        self.held = None               # optimizers add_demos held, released at release_at
        self.release_at = 0

    def _on_training_start(self):
        if self.cfg.progress:
            from sct_learner.console import EpisodeProgress
            self.bar = EpisodeProgress(self.cfg.episodes, self.run.log.records,
                                       window=self.cfg.stop_window, desc=self.cfg.condition)

    def _on_step(self) -> bool:
        if self.held is not None and self.model.num_timesteps >= self.release_at:
            release_policy(self.model, self.held)
            self.held = None
            sac = self.run.sac
            regularize_policy(self.model, sac.bc_weight, sac.batch_size, self.cfg.seed)
        self._take_back_copy()
        ended, self._ended = self._ended, False
        if ended:
            buf = self.model.replay_buffer
            self._rewind = (buf.pos, buf.full) if self.keep_going else None
        else:
            self.unlogged += 1  # SB3 stores the step in hand after this returns True
        return self.keep_going

    def _take_back_copy(self):
        if self._rewind is not None:
            buf = self.model.replay_buffer
            with buffer_lock(buf):
                buf.pos, buf.full = self._rewind
            self._rewind = None

    def store(self, transition):
        """Add one transition to the replay buffer as SB3 stores a final step (a single
        environment: the terminal observation as next observation, the time-out flag)."""
        obs, action, reward, next_obs, terminated, truncated, person = transition
        done = terminated or truncated
        self.model.replay_buffer.add(
            np.asarray(obs)[None], np.asarray(next_obs)[None], np.asarray(action)[None],
            np.array([reward], dtype=np.float32), np.array([done]),
            [{'TimeLimit.truncated': truncated and not terminated, 'person': person}])

    def drop_unlogged(self):
        """Take the transitions of an episode cut short (not in the log) back out of the
        buffer, so that a checkpoint holds exactly the logged episodes' transitions."""
        join_learner(self.model)
        self._take_back_copy()
        n, self.unlogged = self.unlogged, 0
        if n:
            buf = self.model.replay_buffer
            buf.pos = (buf.pos - n) % buf.buffer_size
            self.model.num_timesteps -= n

    def log_episode(self, s: dict) -> bool:
        """Complete one finished episode (class docstring); False once the budget or the stop
        rule is reached."""
        s = dict(s)
        transition = s.pop('transition', None)
        if transition is not None:
            self.store(transition)
        self.unlogged = 0
        self._ended = True
        self.keep_going = self._log_episode(s)
        return self.keep_going

    def _log_episode(self, s: dict) -> bool:
        cfg, log = self.cfg, self.run.log
        record = episode_record(s, cfg, log, self.wall_before + time.monotonic() - self.wall0)
        done = len(log.records) + 1
        if cfg.checkpoint_every and done % cfg.checkpoint_every == 0:
            # Between episodes: with the overlapped learner, its round (a few gradient steps)
            # finishes first, so the checkpoint holds one consistent set of weights.
            join_learner(self.model)
            self.run.save_checkpoint(self.model, record)
        log.append(record)
        rate = log.success_rate(cfg.stop_window)
        self.logger.record('episode/return', record.ret)
        self.logger.record('episode/length', record.length)
        self.logger.record('episode/success_rate', rate)
        self.logger.record('episode/spill', float(record.spill))
        self.logger.record('episode/collision', float(record.collision))
        self.logger.dump(record.steps_total)
        if self.bar is not None:
            self.bar.update(record)
        if self.on_episode:
            self.on_episode(record, rate)
        if cfg.stop_success_rate > 0 and done >= cfg.stop_window and \
                rate >= cfg.stop_success_rate:
            self.stopped_by_rule = True
            return False
        return done < cfg.episodes

    def _on_training_end(self):
        if self.bar is not None:
            self.bar.close()


def make_model(env: SctGymEnv, run: Run, resume: bool) -> SAC:
    # torch's optimizers import its compiler, which makes a cache folder in the system's
    # temporary directory unless told where: in the run's folder (left empty: nothing here
    # compiles).  A cache folder chosen by the user is kept.
    os.environ.setdefault('TORCHINDUCTOR_CACHE_DIR', str(run.dir / 'torch_cache'))
    import torch
    from stable_baselines3.common.logger import configure
    if run.sac.torch_threads > 0:
        torch.set_num_threads(run.sac.torch_threads)
    tb = str(run.dir / 'tensorboard') if run.train.tensorboard else None
    algorithm = overlapped_class(run.sac) if run.sac.overlap else SAC
    if resume and run.has_checkpoint():
        model = algorithm.load(run.checkpoint_model, env=env, device=run.sac.device,
                         tensorboard_log=tb)
        buffer = run.ckpt_dir / 'replay_buffer.pkl'
        if buffer.exists():
            model.load_replay_buffer(buffer)
    else:
        policy = LayerNormSACPolicy if run.sac.critic_layer_norm else 'MlpPolicy'
        model = algorithm(policy, env, seed=run.train.seed, tensorboard_log=tb, verbose=0,
                    replay_buffer_class=MarkedReplayBuffer,
                    replay_buffer_kwargs={'person_fraction': run.sac.person_fraction},
                    **run.sac.sb3_kwargs(run.train.condition))
    if isinstance(model, ProcessOverlappedSAC):
        model.learner_threads = run.sac.torch_threads
        model.learner_priority = run.sac.learner_priority
    # SB3's own logger set-up writes into a new SB3-<date> folder of the system's temporary
    # directory when TensorBoard is off; a run writes only into its own folder.
    session = len(list((run.dir / 'tensorboard').glob('sac_*'))) + 1 if tb else 0
    model.set_logger(configure(f'{tb}/sac_{session}' if tb else str(run.dir),
                               ['tensorboard'] if tb else []))
    return model


def overlapped_class(sac: SacConfig):
    """The SAC class of the overlapped split that ``sac.learner`` names."""
    classes = {'thread': OverlappedSAC, 'process': ProcessOverlappedSAC}
    if sac.learner not in classes:
        raise ValueError(f'sac.learner must be one of {", ".join(classes)}, got '
                         f'{sac.learner!r}')
    check_priority(sac.learner_priority, 'sac.learner_priority')
    return classes[sac.learner]


def check_demos_allowed(sac: SacConfig):
    """Raise ValueError when these SAC settings cannot start from demonstrations."""
    if sac.overlap and overlapped_class(sac) is ProcessOverlappedSAC:
        raise ValueError('sac.learner process does not take demonstrations: --demos needs the '
                         'learner thread with --overlap (the learner process runs SB3\'s own '
                         'update, without the behaviour cloning and the held policy)')


def add_demos(model: SAC, run: Run, transitions: list, sources: list):
    """Start a new run from demonstrations (demos.json in the run folder says what was done):

    1. their transitions go into the buffer, marked as the person's;
    2. the policy is fitted to their actions (``bc_steps`` of behaviour cloning) and the
       entropy coefficient starts at ``demo_ent_coef``;
    3. the critics learn the value of that policy on them (``critic_warmup_steps`` of SAC's
       updates with the policy and the entropy coefficient held);
    4. from the first step the policy acts (no random warm-up: the buffer is not empty) and
       the critics keep learning, while the policy and the entropy coefficient stay held
       until ``demo_hold_steps`` steps: their first updates follow critics that have seen the
       policy act, not only the demonstrations;
    5. from then on each policy update carries a behaviour-cloning term on the person's
       transitions (``bc_weight``, ``_BehaviourRegularized``).

    Returns the held optimizers, for ``release_policy`` at ``demo_hold_steps``.
    """
    from sct_learner.demos import prefill
    n = prefill(model.replay_buffer, transitions, person=True)
    loss = behaviour_cloning(model, transitions, run.sac.bc_steps, run.sac.batch_size,
                             run.train.seed)
    if run.sac.demo_ent_coef > 0 and getattr(model, 'log_ent_coef', None) is not None:
        import torch
        with torch.no_grad():
            model.log_ent_coef.fill_(float(np.log(run.sac.demo_ent_coef)))
    held = hold_policy(model)
    if run.sac.critic_warmup_steps > 0:
        model.train(gradient_steps=run.sac.critic_warmup_steps, batch_size=model.batch_size)
    model.learning_starts = 0
    (run.dir / 'demos.json').write_text(json.dumps(
        {'episodes': len(sources), 'transitions': n, 'bc_steps': run.sac.bc_steps,
         'bc_final_loss': loss, 'critic_warmup_steps': run.sac.critic_warmup_steps,
         'ent_coef_after_warmup': _ent_coef(model),
         'policy_held_until_step': run.sac.demo_hold_steps, 'bc_weight': run.sac.bc_weight,
         'critic_layer_norm': isinstance(model.policy, LayerNormSACPolicy),
         'sources': sources}, indent=1))
    return held


class _HeldOptimizer:
    """Stands in for an optimizer whose parameters must not move: SB3's SAC.train steps it
    (and sets its learning rate) like any other, and a checkpoint saves the real one's state
    (a run resumed from a checkpoint inside the hold goes on without it)."""

    param_groups: list = []

    def __init__(self, real):
        self.real = real

    def zero_grad(self, set_to_none: bool = True):
        pass

    def step(self, closure=None):
        pass

    def state_dict(self):
        return self.real.state_dict()

    def load_state_dict(self, state):
        self.real.load_state_dict(state)


class _BehaviourRegularized:
    """The actor's optimizer with a behaviour-cloning term: before each step it adds the
    gradient of ``weight`` x the mean squared difference between the policy's deterministic
    action and the person's action on a minibatch of the person's transitions (demonstrations
    and interventions), so SAC's policy update keeps close to what the person did where the
    person acted, and free elsewhere (as TD3+BC regularizes its actor)."""

    def __init__(self, real, model: SAC, weight: float, batch_size: int, seed: int):
        self.real, self.model, self.weight = real, model, float(weight)
        self.batch_size = batch_size
        self.rng = np.random.default_rng(seed)

    @property
    def param_groups(self):
        return self.real.param_groups

    def zero_grad(self, set_to_none: bool = True):
        self.real.zero_grad(set_to_none=set_to_none)

    def step(self, closure=None):
        import torch
        buf = self.model.replay_buffer
        n = buf.buffer_size if buf.full else buf.pos
        people = np.flatnonzero(buf.person[:n])
        if len(people):
            idx = people[self.rng.integers(0, len(people), size=self.batch_size)]
            obs = torch.as_tensor(buf.observations[idx, 0], device=self.model.device)
            act = torch.as_tensor(buf.actions[idx, 0], device=self.model.device)
            loss = self.weight * ((self.model.actor(obs, deterministic=True) - act) ** 2).mean()
            loss.backward()
        self.real.step(closure)

    def state_dict(self):
        return self.real.state_dict()

    def load_state_dict(self, state):
        self.real.load_state_dict(state)


def regularize_policy(model: SAC, weight: float, batch_size: int, seed: int) -> None:
    """Add the behaviour-cloning term to the actor's updates (weight 0: none)."""
    if weight > 0 and not isinstance(model.actor.optimizer, _BehaviourRegularized):
        model.actor.optimizer = _BehaviourRegularized(model.actor.optimizer, model, weight,
                                                      batch_size, seed)


def hold_policy(model: SAC):
    """Hold the actor's and the entropy coefficient's optimizers, so that SAC's updates move
    the critics only; returns what ``release_policy`` puts back."""
    held = (model.actor.optimizer, getattr(model, 'ent_coef_optimizer', None))
    model.actor.optimizer = _HeldOptimizer(held[0])
    if held[1] is not None:
        model.ent_coef_optimizer = _HeldOptimizer(held[1])
    return held


def release_policy(model: SAC, held) -> None:
    actor, ent = held
    model.actor.optimizer = actor
    actor.zero_grad()
    if ent is not None:
        model.ent_coef_optimizer = ent
        ent.zero_grad()


def _ent_coef(model: SAC) -> Optional[float]:
    import torch
    if getattr(model, 'log_ent_coef', None) is not None:
        return float(torch.exp(model.log_ent_coef.detach()).item())
    return None


#: Largest action size behaviour cloning fits (see behaviour_cloning).
BC_ACTION_LIMIT = 0.98


def behaviour_cloning(model: SAC, transitions: list, steps: int, batch_size: int,
                      seed: int) -> Optional[float]:
    """Fit SAC's actor to the demonstrated actions: `steps` Adam steps on the negative
    log-likelihood of the actions under the squashed Gaussian policy; returns the last loss
    (None for no step).

    The targets are clipped to +-BC_ACTION_LIMIT.  A person (or the scripted stand-in) holds
    an input at its end stop for whole phases, and the likelihood of an action at +-1 under a
    tanh-squashed Gaussian is largest for a wide Gaussian, half of whose samples land at the
    other end stop: fitted to +-1 the policy's spread in that input grows (its log std ends
    above 0 on the pouring template's approach input; test_demos), and its sampled actions
    undo the demonstration.
    """
    if steps <= 0 or not transitions:
        return None
    import torch
    obs = torch.as_tensor(np.stack([t[0] for t in transitions]), device=model.device)
    act = torch.as_tensor(np.clip(np.stack([t[1] for t in transitions]), -BC_ACTION_LIMIT,
                                  BC_ACTION_LIMIT), device=model.device)
    actor = model.actor
    rng = np.random.default_rng(seed)
    loss = None
    for _ in range(steps):
        idx = torch.as_tensor(rng.integers(0, len(obs), size=min(batch_size, len(obs))))
        mean, log_std, kwargs = actor.get_action_dist_params(obs[idx])
        dist = actor.action_dist.proba_distribution(mean, log_std, **kwargs)
        loss = -dist.log_prob(act[idx]).mean()
        actor.optimizer.zero_grad()
        loss.backward()
        actor.optimizer.step()
    return float(loss.detach())


def train(make_env: Callable[[int], SctGymEnv], train_cfg: TrainConfig, sac_cfg: SacConfig,
          resume: bool = False, on_episode=None, demos=None) -> RunResult:
    """Train until the episode budget or the stop rule; returns the run's figures.

    ``make_env(first_episode)`` builds the environment; a resumed run passes the episode after
    the last logged one, so numbering continues and no logged episode is repeated or lost.
    ``demos``: (transitions, sources) of demonstrations for the buffer of a new run
    (``add_demos``); a resumed run has them in its checkpointed buffer already.
    """
    run = Run(train_cfg, sac_cfg, resume=resume)
    cfg = run.train
    if run.log.dropped_partial_line:
        print(f'resume: dropped a half-written last line of {run.log.path}')
    if resume:
        completed = run.reconcile()
        if completed is not None:
            print(f'resume: episode {completed} was checkpointed but not logged; logged it '
                  'from the checkpoint')
    if demos or (run.dir / 'demos.json').exists():
        check_demos_allowed(run.sac)
    env = make_env(run.log.next_episode)
    env.scene_seed = cfg.episode_seed
    result = None
    try:
        if len(run.log.records) < cfg.episodes:
            model = make_model(env, run, resume)
            callback = EpisodeCallback(run, time.monotonic(), on_episode)
            fresh_model = not (resume and run.has_checkpoint())
            if demos and fresh_model:
                callback.held = add_demos(model, run, *demos)
                callback.release_at = run.sac.demo_hold_steps
            elif demos or (run.dir / 'demos.json').exists():
                # a run resumed from a checkpoint that holds the demonstrations goes on as it
                # began
                if model.num_timesteps < run.sac.demo_hold_steps:
                    callback.held = hold_policy(model)
                    callback.release_at = run.sac.demo_hold_steps
                else:
                    regularize_policy(model, run.sac.bc_weight, run.sac.batch_size, cfg.seed)
            env.on_episode_end = callback.log_episode
            try:
                model.learn(total_timesteps=10 ** 12, callback=callback,
                            reset_num_timesteps=not resume, tb_log_name='sac',
                            progress_bar=False)
            finally:
                # Whatever stopped learning (budget, rule, an error, Ctrl-C), keep the work:
                # the logged episodes, without the part of one that was cut short.
                callback.drop_unlogged()
                run.save_checkpoint(model)
            _atomic(run.dir / 'model.zip', lambda p: model.save(p))
            stopped = callback.stopped_by_rule
        else:
            stopped = False
        result = report(run, stopped)
    finally:
        run.log.close()
        env.close()
    return result


def drive(make_env: Callable[[int], SctGymEnv], train_cfg: TrainConfig, sac_cfg: SacConfig,
          on_episode=None) -> RunResult:
    """A demonstration recording: the environment's person drives every step of
    train_cfg.episodes episodes and nothing is learned.  The run folder gets the episode log
    (every step an intervention step); the bag of the run holds the demonstrations."""
    run = Run(train_cfg, sac_cfg)
    cfg = run.train
    env = make_env(run.log.next_episode)
    env.scene_seed = cfg.episode_seed
    wall0 = time.monotonic()

    def on_end(s):
        s = dict(s)
        s.pop('transition', None)
        record = episode_record(s, cfg, run.log, time.monotonic() - wall0)
        run.log.append(record)
        if on_episode:
            on_episode(record, run.log.success_rate(cfg.stop_window))
        return len(run.log.records) < cfg.episodes

    env.on_episode_end = on_end
    idle = np.zeros(env.action_space.shape, dtype=np.float32)
    try:
        while not env.finished:
            env.reset()
            ended = False
            while not ended:
                info = env.step(idle)[4]
                if not info['person']:
                    raise RuntimeError('a demonstration step without the person\'s command')
                ended = 'sct_episode' in info
        return report(run, False)
    finally:
        run.log.close()
        env.close()


def report(run: Run, stopped_by_rule: bool) -> RunResult:
    cfg = run.train
    outcomes = [r.outcome for r in run.log.records]
    plot_learning_curves({cfg.condition: [outcomes]}, run.dir / 'learning_curves.png',
                         window=cfg.stop_window, title=run.dir.name)
    threshold = cfg.stop_success_rate if cfg.stop_success_rate > 0 else 0.9
    return RunResult(run_dir=run.dir, episodes=len(outcomes),
                     success_rate=run.log.success_rate(cfg.stop_window),
                     episodes_to_threshold=episodes_to_rate(outcomes, threshold, cfg.stop_window),
                     stopped_by_rule=stopped_by_rule, wall_time=run.log.wall_time,
                     steps_total=run.log.steps_total)
