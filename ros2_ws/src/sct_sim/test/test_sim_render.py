"""The offscreen renderer writes real frames of an episode (OSMesa on machines without a display)."""
import os
import subprocess

import numpy as np
from PIL import Image

from rlsct_testing import executable
from sct_sim.render import choose_gl_backend


def test_osmesa_is_chosen_without_a_display_and_a_choice_is_kept():
    env = {}
    assert choose_gl_backend(env) == 'osmesa' and env['PYOPENGL_PLATFORM'] == 'osmesa'
    assert choose_gl_backend({'DISPLAY': ':0'}) == ''
    assert choose_gl_backend({'MUJOCO_GL': 'egl'}) == 'egl'


def test_render_writes_png_frames_of_a_scripted_episode(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ('DISPLAY', 'MUJOCO_GL')}
    out = tmp_path / 'frames'
    result = subprocess.run(
        [str(executable('sct_sim', 'render')), '--script', 'table', '--seed', '2',
         '--max-steps', '3', '--every', '10', '--width', '96', '--height', '72',
         '--camera', 'front', '--out', str(out), '--gif'],
        capture_output=True, text=True, timeout=240, env=env)
    assert result.returncode == 0, result.stderr
    assert 'GL osmesa' in result.stdout
    frames = sorted(out.glob('frame_*.png'))
    assert len(frames) >= 4                    # the reset, 3 steps, the end
    first = np.asarray(Image.open(frames[0]))
    last = np.asarray(Image.open(frames[-1]))
    assert first.shape == (72, 96, 3)
    assert first.std() > 10                    # a picture, not a blank buffer
    assert np.abs(first.astype(int) - last).mean() > 0.5   # the arm moved between them
    assert (out / 'episode.gif').stat().st_size > 0


def test_render_refuses_an_unknown_camera(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ('DISPLAY', 'MUJOCO_GL')}
    result = subprocess.run(
        [str(executable('sct_sim', 'render')), '--camera', 'nope', '--max-steps', '1',
         '--out', str(tmp_path)], capture_output=True, text=True, timeout=240, env=env)
    assert result.returncode != 0 and "no camera 'nope'" in result.stderr


def test_view_help_needs_no_display():
    out = subprocess.run([str(executable('sct_sim', 'view')), '--help'], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0 and 'viewer' in out.stdout
