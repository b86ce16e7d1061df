"""render: write an episode of the pouring simulation to PNG frames (and MP4 / GIF) offscreen.

    ros2 run sct_sim render --script pour --seed 3 --out renders/pour
    python -m sct_sim.render --targets targets.npy --camera side --mp4

The episode is driven by a built-in script (see sct_sim.scripted: ``pour``, ``tilt-early``,
``table``) or by a file of tool targets, one per RL step: a NumPy ``.npy`` array (N x 7: x, y,
z, qx, qy, qz, qw in the base frame).  Frames are taken every ``--every`` controller ticks
(default 4 ticks = 25 frames per simulated second) from a named camera of the scene.

Without a display, rendering uses OSMesa (``MUJOCO_GL=osmesa``, software OpenGL; ``make setup``
installs libosmesa6): MUJOCO_GL is set before MuJoCo is imported unless the caller chose one.
MP4 needs an ``ffmpeg`` executable on PATH; ``--gif`` writes an animated GIF with Pillow.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import subprocess
import sys


def choose_gl_backend(environ=os.environ) -> str:
    """Set MUJOCO_GL to osmesa when nothing is chosen and there is no display; return it."""
    if not environ.get('MUJOCO_GL'):
        if not environ.get('DISPLAY') and not environ.get('WAYLAND_DISPLAY'):
            environ['MUJOCO_GL'] = 'osmesa'
            # PyOpenGL reads this one to load the matching platform library.
            environ.setdefault('PYOPENGL_PLATFORM', 'osmesa')
    return environ.get('MUJOCO_GL', '')


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog='render', description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--script', default='pour',
                        help='built-in script: pour, tilt-early or table (default pour)')
    source.add_argument('--targets', type=pathlib.Path,
                        help='.npy file of tool targets (N x 7: x y z qx qy qz qw), one per step')
    parser.add_argument('--seed', type=int, default=0, help='scene seed (default 0)')
    parser.add_argument('--out', type=pathlib.Path, default=pathlib.Path('renders/episode'),
                        help='output folder (default renders/episode)')
    parser.add_argument('--camera', default='overview',
                        help='camera of the scene: overview or side (default overview)')
    parser.add_argument('--width', type=int, default=640)
    parser.add_argument('--height', type=int, default=480)
    parser.add_argument('--every', type=int, default=4,
                        help='controller ticks between frames (default 4: 25 frames/s)')
    parser.add_argument('--max-steps', type=int, default=300, help='RL steps at most')
    parser.add_argument('--mp4', action='store_true', help='also write episode.mp4 (ffmpeg)')
    parser.add_argument('--gif', action='store_true', help='also write episode.gif (Pillow)')
    args = parser.parse_args(argv)
    if args.every < 1 or args.width < 16 or args.height < 16 or args.max_steps < 1:
        parser.error('--every and --max-steps must be >= 1, --width/--height >= 16')
    return args


def target_script(path: pathlib.Path):
    """A script returning the targets of an .npy file one by one."""
    import numpy as np
    from sct_core.msg_poses import xyzquat_to_se3

    rows = np.load(path)
    if rows.ndim != 2 or rows.shape[1] != 7:
        raise ValueError(f'{path}: expected an N x 7 array (x y z qx qy qz qw), got shape '
                         f'{rows.shape}')
    poses = [xyzquat_to_se3(*map(float, row)) for row in rows]

    class Replay:
        def reset(self):
            self.i = 0

        def __call__(self, obs):
            if self.i >= len(poses):
                return None
            self.i += 1
            return poses[self.i - 1]

    return Replay()


class FrameWriter:
    """Renders the simulation from one camera into numbered PNG files."""

    def __init__(self, sim, out: pathlib.Path, camera: str, width: int, height: int):
        import mujoco

        self.mujoco = mujoco
        model = sim.model
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise ValueError(f'scene has no camera {camera!r}; cameras: {names}')
        self.sim = sim
        self.camera = camera
        self.out = out
        self.renderer = mujoco.Renderer(model, height=height, width=width)
        self.paths: list[pathlib.Path] = []

    def capture(self) -> pathlib.Path:
        from PIL import Image

        sim = self.sim
        # Body poses of the current joint state (MuJoCo's lag one physics step after mj_step).
        self.mujoco.mj_kinematics(sim.model, sim.data)
        self.renderer.update_scene(sim.data, camera=self.camera)
        pixels = self.renderer.render()
        path = self.out / f'frame_{len(self.paths):05d}.png'
        Image.fromarray(pixels).save(path)
        self.paths.append(path)
        return path

    def close(self):
        self.renderer.close()


def render_episode(sim, script, writer: FrameWriter, seed: int, every: int, max_steps: int):
    """Play `script` in `sim` from a reset with `seed`, capturing a frame every `every` ticks."""
    obs = sim.reset(seed)
    script.reset()
    writer.capture()
    ticks = sim.params.ticks_per_step
    for _ in range(max_steps):
        if obs.done:
            break
        target = script(obs)
        if target is None:
            break
        sim.begin_step(target)
        done_ticks = 0
        while done_ticks < ticks:
            n = min(every, ticks - done_ticks)
            obs = sim.advance(n)
            done_ticks += n
            writer.capture()
            if obs.done:
                break
    # Half a second more: the balls settling after the script, the frozen state after an event
    # (no physics runs once the episode has ended).
    if not obs.done:
        sim.begin_step(None)
    for _ in range(max(1, int(sim.params.control_rate / (2 * every)))):
        obs = sim.advance(every)
        writer.capture()
    return obs


def write_mp4(frames_dir: pathlib.Path, fps: float, path: pathlib.Path) -> bool:
    ffmpeg = shutil.which('ffmpeg')
    if ffmpeg is None:
        return False
    subprocess.run([ffmpeg, '-y', '-loglevel', 'error', '-framerate', f'{fps:g}', '-i',
                    str(frames_dir / 'frame_%05d.png'), '-pix_fmt', 'yuv420p', '-vcodec',
                    'libx264', str(path)], check=True)
    return True


def write_gif(paths, fps: float, path: pathlib.Path) -> None:
    from PIL import Image

    images = [Image.open(p) for p in paths]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps),
                   loop=0)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    try:
        from rclpy.utilities import remove_ros_args
        argv = remove_ros_args(['render', *argv])[1:]
    except ImportError:
        pass
    args = parse_args(argv)
    backend = choose_gl_backend()

    from sct_sim.pouring import PouringSim
    from sct_sim.scripted import SCRIPTS

    try:
        if args.targets is not None:
            script = target_script(args.targets)
            label = str(args.targets)
        else:
            if args.script not in SCRIPTS:
                raise ValueError(f'unknown script {args.script!r}; choose from {sorted(SCRIPTS)}')
            script = SCRIPTS[args.script]()
            label = f'script {args.script}'
        sim = PouringSim()
        writer = FrameWriter(sim, args.out, args.camera, args.width, args.height)
    except (ValueError, OSError) as exc:
        print(f'render: {exc}', file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    for old in args.out.glob('frame_*.png'):
        old.unlink()
    try:
        obs = render_episode(sim, script, writer, args.seed, args.every, args.max_steps)
    finally:
        writer.close()
    fps = sim.params.control_rate / args.every
    ev = obs.events
    outcome = ('collision' if ev.collision else 'spill' if ev.spill else 'success' if ev.success
               else 'timeout' if ev.timeout else 'none')
    print(f'render: {label}, seed {args.seed}, {obs.step} steps, outcome {outcome}'
          f'{" (" + obs.detail + ")" if obs.detail else ""}; {len(writer.paths)} frames '
          f'({args.width}x{args.height}, camera {args.camera}, GL {backend or "default"}) in '
          f'{args.out}')
    if args.mp4:
        mp4 = args.out / 'episode.mp4'
        if write_mp4(args.out, fps, mp4):
            print(f'render: {mp4}')
        else:
            print('render: no ffmpeg on PATH, MP4 skipped (the PNG frames are written; '
                  'use --gif for an animation without ffmpeg)', file=sys.stderr)
    if args.gif:
        gif = args.out / 'episode.gif'
        write_gif(writer.paths, fps, gif)
        print(f'render: {gif}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
