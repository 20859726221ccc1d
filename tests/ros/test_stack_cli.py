"""``drdmp stack`` and ``drdmp demo`` as a user runs them, real processes (issue 14, the
command line).

- Ctrl-C in the first seconds: before, every node printed a KeyboardInterrupt traceback (the
  terminal's SIGINT reached nodes still importing their modules). Now the nodes run in process
  groups of their own and are stopped with SIGTERM: a clean stop, no traceback, no process left.
  The test sends SIGINT to the whole process group, as a terminal's Ctrl-C does; it asserts no
  duration, it only detects a hang.
- A required node that cannot run (the recorder refusing its output, or failing at every
  restart) stops the stack with the reason; before, the stack waited silently (11 minutes in
  the report, forever in fact).
- The README's ``drdmp stack`` right after ``make demo``: before, the recorder refused the
  demo's bag and the stack hung; now every run gets its own directory.
- ``drdmp demo --out DIR`` refuses a DIR holding files a demo does not write (before, it
  deleted DIR/session and DIR/bag whatever they held).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest

from drdmp_ros._env import ros_environment

pytestmark = [pytest.mark.ros, pytest.mark.slow]

DRDMP = [sys.executable, "-m", "drdmp_core.experiments.cli"]
HANG = 300.0  # s: only to detect a hang


class Command:
    """A command in a process group of its own (like a shell job), output collected; a
    marker in its environment finds every process it started."""

    def __init__(self, args, cwd):
        self.marker = uuid.uuid4().hex
        env = ros_environment()
        env["DRDMP_TEST_MARKER"] = self.marker
        self.proc = subprocess.Popen(args, cwd=cwd, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True,
                                     start_new_session=True)
        self.lines: list[str] = []
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def wait_for(self, text: str, timeout: float = HANG) -> None:
        deadline = time.monotonic() + timeout
        while not any(text in line for line in self.lines):
            assert self.proc.poll() is None, f"exited before {text!r}:\n{self.output[-4000:]}"
            assert time.monotonic() < deadline, f"no {text!r}:\n{self.output[-4000:]}"
            time.sleep(0.05)

    def processes(self) -> list[int]:
        """Every live process started with the marker (the command and what it started)."""
        found = []
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit():
                continue
            try:
                if self.marker.encode() in (entry / "environ").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                continue
        return found

    def wait(self, timeout: float = HANG) -> int | None:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def kill(self) -> None:
        """Clean up whatever is left (in every process group the command's processes are in)."""
        for pid in self.processes():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.wait(30)


@pytest.mark.parametrize("delay", [0.0, 1.0, 3.0])
def test_ctrl_c_in_the_first_seconds_stops_the_stack_cleanly(tmp_path, delay):
    cmd = Command([*DRDMP, "stack", "--out", str(tmp_path / "run")], tmp_path)
    try:
        cmd.wait_for("[stack] started")
        time.sleep(delay)  # (when the Ctrl-C comes, not how long anything takes)
        os.killpg(cmd.proc.pid, signal.SIGINT)  # the terminal's Ctrl-C: the whole group
        code = cmd.wait()
        time.sleep(0.5)
        left = cmd.processes()
    finally:
        cmd.kill()
    assert code == 0, cmd.output[-4000:]
    assert "Traceback" not in cmd.output and "KeyboardInterrupt" not in cmd.output, \
        cmd.output[-4000:]
    assert "[stack] stopping (SIGINT)" in cmd.output
    assert left == [], left


def test_a_recorder_that_cannot_run_stops_the_stack_with_the_reason(tmp_path):
    taken = tmp_path / "not_a_directory"
    taken.write_text("somebody's file\n")
    cmd = Command([*DRDMP, "stack", "--out", str(tmp_path / "run"),
                   "--set", f"recorder.output={taken}"], tmp_path)
    try:
        code = cmd.wait()
    finally:
        cmd.kill()
    assert code == 2, cmd.output[-4000:]
    assert ("[stack] recorder exited with code 2 (it refused its configuration: restarting it "
            "cannot help); stopping the stack: a required node cannot run") in cmd.output
    assert "already exists and is not an empty directory" in cmd.output
    assert taken.read_text() == "somebody's file\n"


def test_a_required_node_that_fails_at_every_restart_stops_the_stack(tmp_path):
    stack = tmp_path / "stack.yaml"
    stack.write_text("respawn: {max_retries: 2, delay: 0.2}\nnodes:\n"
                     "  - {name: needed, executable: probe, respawn: true, required: true,\n"
                     "     parameters: {mode: check, timeout: 0.3, topic: /nobody/beats}}\n")
    cmd = Command([*DRDMP, "stack", "--config", str(stack)], tmp_path)
    try:
        code = cmd.wait()
    finally:
        cmd.kill()
    assert code == 1, cmd.output
    assert cmd.output.count("restarting it in 0.2 s") == 2
    assert ("[stack] needed exited with code 1 after 2 restarts; stopping the stack: a "
            "required node cannot run") in cmd.output


def test_the_readme_stack_example_runs_right_after_a_demo(tmp_path):
    from drdmp_ros._env import ensure_ros_environment

    ensure_ros_environment()
    from std_msgs.msg import String

    from drdmp_ros._wire import msg_to_progress
    from drdmp_ros.bag import BagReader, BagWriter

    with BagWriter(tmp_path / "drdmp_run" / "bag") as bag:  # what `make demo` leaves
        bag.write("/learner/settings", String(data="{}"), 1)
    (tmp_path / "drdmp_run" / "session").mkdir()
    cmd = Command([*DRDMP, "stack", "--set", "learner.updates=1", "--set",
                   "learner.rollouts=2"], tmp_path)
    try:
        code = cmd.wait(2 * HANG)
    finally:
        cmd.kill()
    assert code == 0, cmd.output[-4000:]
    runs = sorted((tmp_path / "drdmp_runs").iterdir())
    assert len(runs) == 1 and runs[0].name.startswith("sim_learning-")
    assert f"[stack] run directory {runs[0]}" in cmd.output
    progress = [msg_to_progress(m.msg) for m in
                BagReader(runs[0] / "bag").messages("/learner/progress")]
    assert {p["rollout_id"] for p in progress if "rollout_id" in p} == {"e0000-k00",
                                                                       "e0000-k01"}


def _demo_files(out: Path) -> None:
    (out / "session").mkdir(parents=True)
    (out / "session" / "learner.npz").write_bytes(b"x")
    (out / "bag").mkdir()
    (out / "bag" / "bag_0.mcap").write_bytes(b"x")
    (out / "plots").mkdir()
    (out / "plots" / "learning_curve.png").write_bytes(b"x")


@pytest.mark.parametrize("extra", ["notes.txt", "bag/my_thesis.tex", "session/data.csv"])
def test_demo_refuses_an_out_directory_that_is_not_a_demo_output(tmp_path, extra):
    out = tmp_path / "out"
    _demo_files(out)
    (out / extra).write_text("keep me\n")
    cmd = Command([*DRDMP, "demo", "--out", str(out)], tmp_path)
    try:
        code = cmd.wait(120)
    finally:
        cmd.kill()
    assert code == 2, cmd.output[-3000:]
    lines = [line for line in cmd.lines if line.startswith("drdmp demo:")]
    assert len(lines) == 1 and "not a previous demo's output and nothing was deleted" in \
        lines[0] and extra in lines[0], cmd.output
    assert (out / extra).read_text() == "keep me\n"
    assert (out / "bag" / "bag_0.mcap").is_file() and (out / "session" / "learner.npz").is_file()


def test_a_previous_demo_output_may_be_replaced(tmp_path):
    from drdmp_ros._demo import _not_a_demo_output

    out = tmp_path / "out"
    assert _not_a_demo_output(out) is None  # missing
    out.mkdir()
    assert _not_a_demo_output(out) is None  # empty
    _demo_files(out)
    (out / "session" / "session.json.tmp").write_text("{")  # an interrupted write
    (out / "bag" / "metadata.yaml").write_text("x")
    assert _not_a_demo_output(out) is None
    (out / "bag" / "sub").mkdir()
    assert "bag/sub" in _not_a_demo_output(out)
