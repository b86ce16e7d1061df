"""The learner process of ``sct_learner.overlapped.ProcessOverlappedSAC`` (ROS-free): SB3's
SAC update on a copy of the model and of the replay buffer, one training round per request
from the actor's process over a socket it inherits.

    python -m sct_learner.learner_process FD THREADS SEED PRIORITY   (started by
                                                        ProcessOverlappedSAC)

Requests and answers are (kind, payload) pairs: ('load', the model as SB3 saves it, without
its buffer) -> ('load', None), sent when the actor starts, so that loading (about a second)
runs while the actor collects the steps before learning starts; ('round', the buffer slots
written since the last round) -> ('round', actor weights as numpy arrays, update count,
logged figures); ('state', None) -> ('state', the whole model as SB3 saves it); ('stop',
None) ends it, as does the actor's end of the socket closing.  A failure is answered
('error', traceback) and the process waits for the next request.
"""
from __future__ import annotations

import io
import os
import signal
import sys
import traceback
from multiprocessing.connection import Connection

import torch
from stable_baselines3 import SAC
from stable_baselines3.common.utils import set_random_seed

from sct_learner.buffers import apply_slots
from sct_learner.overlapped import Records


def serve(conn, threads: int, seed):
    """The learner process: SB3's SAC.train on its copy of the model and the buffer, one
    round per request; it ends when asked or when the actor's end of the pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the actor's to handle
    if threads > 0:
        torch.set_num_threads(threads)
    model = None
    while True:
        try:
            kind, payload = conn.recv()
        except (EOFError, OSError):
            return
        if kind == 'stop':
            return
        try:
            if kind == 'load':
                model = SAC.load(io.BytesIO(payload['model']), device=payload['device'])
                if seed is not None:
                    set_random_seed(seed)
                reply = ('load', None)
            elif kind == 'round':
                apply_slots(model.replay_buffer, payload['buffer'])
                model._current_progress_remaining = payload['progress']
                records = model._logger = Records()
                SAC.train(model, payload['gradient_steps'], payload['batch_size'])
                # Plain arrays: unpickled and copied in a tenth of the time torch.load takes
                # for the same weights, on the actor's side of the hand-over.
                actor = {k: v.detach().cpu().numpy() for k, v in model.actor.state_dict().items()}
                reply = ('round', {'actor': actor, 'n_updates': model._n_updates,
                                   'records': records.items})
            else:  # 'state'
                state = io.BytesIO()
                model.save(state)
                reply = ('state', state.getvalue())
        except BaseException:
            reply = ('error', traceback.format_exc())
        conn.send(reply)


def set_priority(priority: str):
    """'idle': this process runs only in the CPU time no other process wants (Linux
    SCHED_IDLE; elsewhere the lowest nice value), so the robot side never waits for a core
    behind a gradient step; 'normal' (ProcessOverlappedSAC checks the value): unchanged."""
    if priority != 'idle':
        return
    if hasattr(os, 'SCHED_IDLE'):
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    else:
        os.nice(19)


def main(argv=None):
    fd, threads, seed, priority = (sys.argv[1:] if argv is None else argv)
    set_priority(priority)
    serve(Connection(int(fd)), int(threads), int(seed) if seed else None)


if __name__ == '__main__':
    main()
