"""Utilities for the project's tests: start installed ROS executables, wait for conditions.

Imported by the root conftest.py (which puts tools/ on sys.path), and by tests as
``from rlsct_testing import wait_for``.
"""
import os
import pathlib
import re
import signal
import subprocess
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
INSTALL = ROOT / 'ros2_ws' / 'install'
# ANSI escape sequences (cursor moves, colours) that a terminal UI draws with.
ANSI = re.compile(r'\x1b\[[0-9;?]*[A-Za-z]')


class NodeProcess:
    """A ROS executable started in its own process group, with its output kept in a file."""

    def __init__(self, argv, log_path, env):
        self.argv = argv
        self.log_path = log_path
        self._log = open(log_path, 'wb')
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=env, start_new_session=True)

    def output(self):
        if not self._log.closed:
            self._log.flush()
        return pathlib.Path(self.log_path).read_text(errors='replace')

    def alive(self):
        return self.proc.poll() is None

    def stop(self, timeout=10.0):
        """SIGINT (what Ctrl-C sends), then SIGKILL for the whole group if it does not exit."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode


class Spinner:
    """Spins an rclpy executor in a thread until stop(); stop() joins the thread first.

    Shutting an executor down, destroying its nodes or its context while its thread still
    waits inside spin() races with that wait; the thread here spins in short slices, checks
    a stop flag between them, and stop() tears down only after it has returned.
    """

    def __init__(self, executor, slice_s=0.05):
        self.executor = executor
        self._slice = slice_s
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True, name='test-spinner')
        self.thread.start()

    def _run(self):
        while not self._stop.is_set() and self.executor.context.ok():
            self.executor.spin_once(timeout_sec=self._slice)

    def stop(self, timeout=10.0):
        self._stop.set()
        self.thread.join(timeout)
        if self.thread.is_alive():
            raise AssertionError(f'the test executor still spins {timeout} s after stop()')
        self.executor.shutdown()


def executable(package, name):
    """Path of an installed executable, found where `ros2 run` looks: <prefix>/lib/<pkg>/<exe>."""
    path = INSTALL / package / 'lib' / package / name
    if not path.exists():
        raise FileNotFoundError(f'{path} does not exist: run `make setup` to build the workspace')
    return path


def child_processes(pid):
    """(pid, command line as a list of str) of the processes whose parent is `pid`, read from
    /proc; a child that has exited but is not reaped yet has an empty command line."""
    out = []
    for stat in pathlib.Path('/proc').glob('[0-9]*/stat'):
        try:
            if int(stat.read_text().rsplit(')', 1)[1].split()[1]) != pid:
                continue
            cmd = (stat.parent / 'cmdline').read_bytes().split(b'\0')
        except (OSError, IndexError, ValueError):
            continue
        out.append((int(stat.parent.name), [c.decode(errors='replace') for c in cmd if c]))
    return out


def process_alive(pid):
    """Whether process `pid` exists and is not a zombie."""
    try:
        return pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z'
    except (OSError, IndexError):
        return False


def wait_for(predicate, timeout, interval=0.05, what='condition'):
    """Poll predicate() until it is true; raise AssertionError naming `what` on timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(interval)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


def call_service(client, request, timeout=30.0, resend_after=5.0, what='the service'):
    """Call a service whose executor spins in another thread; the response.

    The request is sent again every `resend_after` s without an answer: a server that answers
    before DDS has matched the client's response reader loses the response (rmw_fastrtps waits
    only 100 ms for the match), which happens to the first call of a new client on a loaded
    machine.  Only for servers that answer a repeated request as the first one.
    """
    deadline = time.monotonic() + timeout
    futures = []
    while not any(f.done() for f in futures):
        now = time.monotonic()
        if now >= deadline:
            for f in futures:
                client.remove_pending_request(f)
            raise AssertionError(f'timed out after {timeout} s waiting for {what} '
                                 f'({len(futures)} requests sent)')
        futures.append(client.call_async(request))
        until = min(deadline, now + resend_after)
        while time.monotonic() < until and not any(f.done() for f in futures):
            time.sleep(0.02)
    for f in futures:
        if not f.done():
            client.remove_pending_request(f)
    return next(f.result() for f in futures if f.done())


class Terminal:
    """A process on a pseudo-terminal: type keys, read what it draws (escape codes removed)."""

    def __init__(self, argv):
        master, slave = os.openpty()
        self.master = master
        self.proc = subprocess.Popen(argv, stdin=slave, stdout=slave, stderr=slave,
                                     start_new_session=True, env=dict(os.environ))
        os.close(slave)
        self.lock = threading.Lock()
        self.raw = ''
        self.thread = threading.Thread(target=self._pump, daemon=True)
        self.thread.start()

    def _pump(self):
        while True:
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            if not data:
                return
            with self.lock:
                self.raw += data.decode(errors='replace')

    def text(self, since=0):
        with self.lock:
            return ANSI.sub('', self.raw[since:])

    def mark(self):
        with self.lock:
            return len(self.raw)

    def wait_for(self, text, timeout=20.0, since=0):
        wait_for(lambda: text in self.text(since), timeout,
                 what=f'{text!r} on the screen; it shows:\n{self.text(since)[-1500:]}')

    def type(self, keys):
        os.write(self.master, keys.encode())

    def stop(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        os.close(self.master)
        return self.proc.returncode


# Small, fast runs: SAC learns after 60 steps into a small buffer.
TRAIN_ARGS = ['--', '--learning-starts', '60', '--ros-args', '-p', 'sac.buffer_size:=20000',
              '-p', 'tensorboard:=false']


def start_bringup(tmp_path, *args, train=(), params=()):
    """bringup with `args`, then TRAIN_ARGS with `train` (learner flags) and `params` (learner
    ROS parameters, name:=value) added."""
    log = open(tmp_path / 'console.txt', 'w+')
    cut = TRAIN_ARGS.index('--ros-args')
    learner = [*TRAIN_ARGS[:cut], *train, *TRAIN_ARGS[cut:]]
    for p in params:
        learner += ['-p', p]
    proc = subprocess.Popen(
        [str(executable('sct_learner', 'bringup')), '--runs-dir', str(tmp_path / 'runs'),
         '--bags-dir', str(tmp_path / 'bags'), *args, *learner],
        stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path, start_new_session=True)
    return proc, log


def finish(proc, log, timeout):
    try:
        code = proc.wait(timeout)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    log.seek(0)
    text = log.read().replace('\r', '\n')
    print('--- console ---\n' + text[-5000:])
    return code, text
