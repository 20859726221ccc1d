"""Starting the stack's nodes as separate processes in the tests, and watching their output."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from conftest import REPO

from drdmp_ros._stack import load_stack, node_environment

STACK = REPO / "config" / "stack.yaml"
# Nodes started one by one, without the stack's recorder: the learner does not wait for the
# recorder's acknowledgements unless a test asks for it (config/stack.yaml turns it on).
STANDALONE = {"learner": {"wait_for_recorder": False}}


class NodeProcess:
    """One node of config/stack.yaml run as ``python -m drdmp_ros.nodes.<exe>``.

    Its merged stdout/stderr is collected by a thread; :meth:`wait_for` waits for a line.
    """

    def __init__(self, name: str, overrides: dict | None = None, cwd: Path | None = None,
                 stack_file: Path = STACK, stdin=None):
        # (the parameters are not checked: some tests start nodes with bad ones on purpose)
        stack = load_stack(stack_file, check_parameters=False)
        if name in {n.name for n in stack.nodes}:
            overrides = {**STANDALONE.get(name, {}), **(overrides or {})}
            run = Path(cwd) if cwd is not None else Path(tempfile.mkdtemp(prefix="drdmp-run-"))
            stack = load_stack(stack_file, {name: overrides}, run_dir=run / "run",
                               check_parameters=False)
            spec = next(n for n in stack.nodes if n.name == name)
            args = [f"drdmp_ros.nodes.{spec.executable}", *spec.ros_args(stack.params_file)]
        else:  # a node the stack does not list (e.g. the operator): its defaults
            args = [f"drdmp_ros.nodes.{name}", "--ros-args",
                    *[a for k, v in (overrides or {}).items() for a in ("-p", f"{k}:={v}")]]
        self.name = name
        self.cmd = [sys.executable, "-u", "-m", *args]
        self.cwd = cwd
        self.stdin = stdin
        self.lines: list[str] = []
        self._lock = threading.Lock()
        self.start()

    def start(self) -> None:
        self.proc = subprocess.Popen(self.cmd, cwd=self.cwd, env=node_environment(),
                                     stdin=self.stdin, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        threading.Thread(target=self._pump, args=(self.proc,), daemon=True).start()

    def _pump(self, proc) -> None:
        for line in proc.stdout:
            with self._lock:
                self.lines.append(line.rstrip())

    @property
    def output(self) -> str:
        with self._lock:
            return "\n".join(self.lines)

    def count(self, pattern: str) -> int:
        rx = re.compile(pattern)
        with self._lock:
            return sum(1 for line in self.lines if rx.search(line))

    def wait_for(self, pattern: str, timeout: float = 120.0, count: int = 1) -> str:
        """Wait until ``count`` lines match ``pattern``; return the last; fail on timeout/exit."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                hits = [line for line in self.lines if rx.search(line)]
            if len(hits) >= count:
                return hits[count - 1]
            if self.proc.poll() is not None:
                time.sleep(0.2)  # let the pump thread drain
                with self._lock:
                    hits = [line for line in self.lines if rx.search(line)]
                if len(hits) >= count:
                    return hits[count - 1]
                raise AssertionError(f"{self.name} exited ({self.proc.returncode}) before "
                                     f"{pattern!r}:\n{self.output[-3000:]}")
            time.sleep(0.05)
        raise AssertionError(f"{self.name}: no {pattern!r} within {timeout} s:\n"
                             f"{self.output[-3000:]}")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait(timeout=30)

    def stop(self, timeout: float = 30.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


def in_process_session(rollouts: int, seed: int = 0, method: str = "idr"):
    """The learner node's session, in this process: the demonstration and settings of
    config/ros/sim.yaml's learner (NodeProcess starts the nodes with that file) and its
    feasibility check with config/limits.yaml.

    Returns
    -------
    task : ClothFoldTask
    session : LearningSession
        Not persisted (``checkpoint_dir`` None).
    """
    import yaml

    from drdmp_core import LearningSession
    from drdmp_core.tasks import (
        ClothFoldTask,
        ClothTaskConfig,
        ExecutionLimits,
        RolloutFeasibility,
        load_fold_script,
        make_cloth_learner,
    )

    doc = yaml.safe_load((REPO / "config" / "ros" / "sim.yaml").read_text())
    params = doc["learner"]["ros__parameters"]
    task = ClothFoldTask(ClothTaskConfig(script=load_fold_script(params.get("demonstration"))))
    execution = ExecutionLimits.from_yaml()
    feasible = RolloutFeasibility(task, execution.joint_limits(task.scene), **execution.options())
    learner = make_cloth_learner(task, method=method, rollouts=rollouts, reuse=1, seed=seed,
                                 epsilon=params.get("epsilon", 0.5))
    return task, LearningSession(learner, None, feasible=feasible)


def stop_cleanly(nodes: dict[str, NodeProcess]) -> None:
    """Stop every node (SIGINT); assert that each exited with code 0 and printed no traceback."""
    codes = {name: n.stop() for name, n in nodes.items()}
    assert codes == dict.fromkeys(nodes, 0), codes
    for n in nodes.values():
        assert "Traceback" not in n.output, n.output[-3000:]
