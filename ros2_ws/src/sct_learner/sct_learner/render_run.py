"""`ros2 run sct_learner render`: watch what was learned, as PNG frames and an animated GIF.

    ros2 run sct_learner render --model runs/<run> --gif            # the trained policy
    ros2 run sct_learner render --bag bags/<run> --episode 120 --gif  # a recorded episode

--model: a deterministic rollout of the run's policy (model.zip, else its latest checkpoint)
in process, through the same SCT engine and simulation as training, on the scene of episode
--episode of the run (default: the episode after its last logged one, a scene it never trained
on).  --bag: episode --episode of a bag, from its recorded joint states (/robot/state): the
arm follows them (interpolated between states), the mug stands where it was recorded and the
balls are simulated along the recorded motion.  Frames come from a camera of the MuJoCo scene
(off-screen: MUJOCO_GL=osmesa without a display).  Scripted episodes and target files:
`ros2 run sct_sim render`.
"""
from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np


def parse_args(argv):
    p = argparse.ArgumentParser(prog='ros2 run sct_learner render', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument('--model', type=pathlib.Path, metavar='RUN',
                        help='run folder with model.zip (or checkpoints/model.zip)')
    source.add_argument('--bag', type=pathlib.Path, help='bag folder of a recorded run')
    p.add_argument('--episode', type=int, help='episode (--bag: required; --model: its scene)')
    p.add_argument('--out', type=pathlib.Path, help='output folder (default renders/<name>)')
    p.add_argument('--camera', default='side',
                   help='camera of the scene: side, front or overview (default side)')
    p.add_argument('--width', type=int, default=480)
    p.add_argument('--height', type=int, default=360)
    p.add_argument('--every', type=int, default=5,
                   help='controller ticks between frames (default 5: 20 frames/s)')
    p.add_argument('--gif', action='store_true', help='also write episode.gif')
    args = p.parse_args(argv)
    if args.bag is not None and args.episode is None:
        p.error('--bag needs --episode N')
    if args.episode is not None and args.episode < 1:
        p.error(f'--episode must be >= 1, got {args.episode}')
    if args.every < 1 or args.width < 16 or args.height < 16:
        p.error('--every must be >= 1, --width/--height >= 16')
    return args


class FilmedSim:
    """A PouringSim that captures a frame every `every` ticks of each step (and after a
    reset); everything else is the wrapped sim's."""

    def __init__(self, sim, writer, every: int):
        self._sim, self._writer, self._every = sim, writer, every

    def __getattr__(self, name):
        return getattr(self._sim, name)

    def reset(self, seed=None):
        obs = self._sim.reset(seed)
        self._writer.capture()
        return obs

    def step(self, target=None):
        self._sim.begin_step(target)
        ticks, done = self._sim.params.ticks_per_step, 0
        while done < ticks:
            n = min(self._every, ticks - done)
            obs = self._sim.advance(n)
            done += n
            self._writer.capture()
        return obs


def model_path(run: pathlib.Path) -> pathlib.Path:
    for candidate in (run / 'model.zip', run / 'checkpoints' / 'model.zip'):
        if candidate.is_file():
            return candidate
    raise ValueError(f'{run}: no model.zip or checkpoints/model.zip (is it a run folder?)')


def rollout(run: pathlib.Path, episode, writer_factory, every: int) -> dict:
    """One deterministic episode of the run's policy; returns its summary."""
    import yaml
    from stable_baselines3 import SAC

    from sct_learner.config import TrainConfig, from_mapping
    from sct_sim.env import InProcessBackend, SctGymEnv
    from sct_learner.episode_log import read_log

    path = model_path(run)
    try:
        saved = yaml.safe_load((run / 'config.yaml').read_text())['train']
    except (OSError, KeyError, TypeError, yaml.YAMLError) as exc:
        raise ValueError(f'{run}/config.yaml: not a run configuration ({exc})') from exc
    cfg = from_mapping(TrainConfig, saved, f'{run}/config.yaml [train]')
    if episode is None:
        log = run / 'episodes.jsonl'
        episode = (read_log(log)[-1].episode if log.exists() and read_log(log) else 0) + 1
    backend = InProcessBackend(cfg.condition)
    sim = backend.sim
    writer = writer_factory(sim)
    backend.sim = FilmedSim(sim, writer, every)
    env = SctGymEnv(backend, first_episode=episode, scene_seed=cfg.episode_seed)
    model = SAC.load(path, device='cpu')
    obs, _ = env.reset()
    while True:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    settle(sim, writer, every)
    summary = dict(info['sct_episode'], model=str(path), condition=cfg.condition)
    return summary


def settle(sim, writer, every: int):
    """Half a second more after the end: the balls settling (no physics after an event)."""
    for _ in range(max(1, int(sim.params.control_rate / (2 * every)))):
        sim.advance(every)
        writer.capture()


def recorded_motion(bag: pathlib.Path, episode: int):
    """(times s, joint positions, mug tip pose) of an episode's /robot/state messages."""
    import pinocchio as pin

    from sct_learner.bags import iter_decoded
    times, positions, mug = [], [], None
    for _, _, msg in iter_decoded(bag, ['/robot/state']):
        if msg.episode != episode or len(msg.joint_state.position) != 7:
            continue
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if times and t <= times[-1]:
            continue        # the final state repeated while the episode is judged
        times.append(t)
        positions.append(np.array(msg.joint_state.position, float))
        if mug is None and 'mug_tip' in list(msg.object_names):
            p = msg.object_poses[list(msg.object_names).index('mug_tip')]
            mug = pin.XYZQUATToSE3(np.array([p.position.x, p.position.y, p.position.z,
                                             p.orientation.x, p.orientation.y,
                                             p.orientation.z, p.orientation.w]))
    if len(times) < 2:
        raise ValueError(f'{bag}: episode {episode} has {len(times)} robot state(s) with joint '
                         f'positions; nothing to render')
    if mug is None:
        raise ValueError(f'{bag}: episode {episode} has no mug_tip pose in its robot states')
    return np.array(times), np.array(positions), mug


def playback(sim, times, positions, mug_tip, writer, every: int):
    """The arm along the recorded joint positions, a frame every `every` ticks and one at the
    last recorded state."""
    tick = 1.0 / sim.params.control_rate
    sim.pose_scene(positions[0], mug_tip)
    writer.capture()
    ticks_total = int(round((times[-1] - times[0]) / tick))
    marks = list(range(every, ticks_total + 1, every))
    if not marks or marks[-1] != ticks_total:
        marks.append(ticks_total)
    done = 0
    for mark in marks:
        if mark == done:
            continue
        t = times[0] + mark * tick
        k = min(int(np.searchsorted(times, t, side='right')) - 1, len(times) - 2)
        a = min(1.0, max(0.0, (t - times[k]) / (times[k + 1] - times[k])))
        sim.follow_joints(positions[k] + a * (positions[k + 1] - positions[k]), mark - done)
        done = mark
        writer.capture()


def main(argv=None):
    from rclpy.utilities import remove_ros_args
    args = parse_args(remove_ros_args(sys.argv if argv is None else argv)[1:])
    from sct_sim.render import FrameWriter, choose_gl_backend, write_gif
    backend = choose_gl_backend()
    from sct_sim.pouring import PouringSim

    name = (args.model or args.bag).resolve().name
    out = args.out or pathlib.Path('renders') / (
        f'{name}-episode{args.episode}' if args.episode else name)
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob('frame_*.png'):
        old.unlink()
    writers = []

    def writer_for(sim):
        writers.append(FrameWriter(sim, out, args.camera, args.width, args.height))
        return writers[-1]

    try:
        if args.model is not None:
            summary = rollout(args.model, args.episode, writer_for, args.every)
            label = (f'{summary["model"]} ({summary["condition"]}), scene of episode '
                     f'{summary["episode"]}: {summary["outcome"]} after {summary["length"]} '
                     f'steps')
        else:
            times, positions, mug = recorded_motion(args.bag, args.episode)
            sim = PouringSim()
            playback(sim, times, positions, mug, writer_for(sim), args.every)
            label = (f'{args.bag} episode {args.episode}: {len(times)} recorded states over '
                     f'{times[-1] - times[0]:.1f} s')
    except (ValueError, OSError) as exc:
        print(f'render: {exc}', file=sys.stderr)
        return 2
    finally:
        for w in writers:
            w.close()
    paths = writers[0].paths
    print(f'render: {label}; {len(paths)} frames ({args.width}x{args.height}, camera '
          f'{args.camera}, GL {backend or "default"}) in {out}')
    if args.gif:
        from sct_sim.pouring import SimParams
        fps = SimParams().control_rate / args.every
        write_gif(paths, fps, out / 'episode.gif')
        print(f'render: {out / "episode.gif"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
