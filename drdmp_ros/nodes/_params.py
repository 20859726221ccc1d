"""Every node's ROS parameters in one declarative table, and the reader the nodes declare them with.

:data:`NODE_PARAMETERS` lists, per executable, each parameter the node declares: its type, its
default, its range. Two users, so that the two cannot drift apart:

- the nodes declare their parameters with :func:`param_reader`, which checks every value against
  the table (a node started with an out-of-range value exits with one line naming it, code 2);
- ``drdmp stack`` (and the launch file, through :func:`drdmp_ros._stack.load_stack`) checks a
  stack's parameters (its parameter file, the stack file and ``--set``) with
  :func:`check_node_parameters` before any node starts: unknown names (with the closest known
  one), wrong types and out-of-range values are refused in one line.

The learner's session settings are :class:`drdmp_core.LearnerSettings`'; their combination
(e.g. ``method: cmu`` needs ``r``) is checked by building one from the table's values.
``tests/ros/test_params.py`` starts every node and checks that it declares exactly these
parameters with these defaults. Nothing here needs ROS.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

__all__ = ["GENERIC_PARAMETERS", "NODE_CLASSES", "NODE_PARAMETERS", "ParamSpec",
           "check_node_parameters", "param_reader"]

_KINDS = ("bool", "int", "float", "str", "str[]", "float[]")


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter of a node.

    Parameters
    ----------
    name : str
    kind : {'bool', 'int', 'float', 'str', 'str[]', 'float[]'}
        The ROS parameter type (double for 'float'; arrays of strings or doubles).
    default
        The node's default; None for an array declared without one (no value until set).
    low, high : float, optional
        Inclusive bounds of a number (of every element of a 'float[]').
    above : float, optional
        Exclusive lower bound.
    choices : tuple, optional
        The allowed values of a 'str'.
    nonempty : bool
        A 'str' that must not be '' (or an array that must not be empty).
    sizes : tuple of int, optional
        The allowed lengths of an array.
    read_only : bool
        Cannot change while the node runs (documentation for ``ros2 param set``).
    description : str
    unset : optional
        A value that stands for "not set here" (e.g. ``0.0``: the limits file's) and is
        accepted besides the rules; None: no such value.
    """

    name: str
    kind: str
    default: object
    low: float | None = None
    high: float | None = None
    above: float | None = None
    choices: tuple | None = None
    nonempty: bool = False
    sizes: tuple | None = None
    read_only: bool = False
    description: str = ""
    unset: object = None

    def expected(self) -> str:
        """The rule in words, e.g. 'an integer >= 2'."""
        base = {"bool": "true or false", "int": "an integer", "float": "a number",
                "str": "a string", "str[]": "a list of strings",
                "float[]": "a list of numbers"}[self.kind]
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        rules = []
        if self.above is not None:
            rules.append(f"> {self.above:g}")
        if self.low is not None:
            rules.append(f">= {self.low:g}")
        if self.high is not None:
            rules.append(f"<= {self.high:g}")
        if self.kind == "float[]" and rules:
            base += " each " + " and ".join(rules)
        elif rules:
            base += " " + " and ".join(rules)
        if self.sizes is not None:
            base += f" of length {' or '.join(str(s) for s in self.sizes)}"
        if self.nonempty:
            base = "a non-empty " + base.removeprefix("a ")
        return base

    def check(self, value, where: str | None = None):
        """``value`` as the node will hold it (an int given for a 'float' becomes a float).

        Raises
        ------
        ValueError
            ``"<where>: expected <rule>, got <value>"``; ``where`` defaults to the name.
        """
        where = where or self.name
        hint = (" (YAML reads yes/no/on/off as booleans: quote the value)"
                if self.kind == "str" and isinstance(value, bool) else "")
        bad = ValueError(f"{where}: expected {self.expected()}, got {value!r}{hint}")
        if value is None and self.default is None and self.kind.endswith("[]"):
            return None  # an array left unset
        if self.unset is not None and not isinstance(value, bool) and _same(value, self.unset):
            return self.unset
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise bad
            return value
        if self.kind in ("int", "float"):
            return self._number(value, bad)
        if self.kind == "str":
            if not isinstance(value, str) or (self.nonempty and not value):
                raise bad
            if self.choices is not None and value not in self.choices:
                raise bad
            return value
        if not isinstance(value, list | tuple):
            raise bad
        if self.kind == "str[]":
            if not all(isinstance(v, str) for v in value):
                raise bad
            items = list(value)
        else:
            items = [self._number(v, bad, kind="float") for v in value]
        if (self.nonempty and not items) or (self.sizes is not None
                                             and len(items) not in self.sizes):
            raise bad
        return items

    def _number(self, value, bad, kind=None):
        kind = kind or self.kind
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad
        if kind == "int":
            if not isinstance(value, int):
                raise bad
        else:
            value = float(value)
            if not math.isfinite(value):
                raise bad
        if ((self.above is not None and not value > self.above)
                or (self.low is not None and not value >= self.low)
                or (self.high is not None and not value <= self.high)):
            raise bad
        return value


def _same(value, unset) -> bool:
    """Whether ``value`` is the ``unset`` value (numbers compared as numbers)."""
    if isinstance(unset, str):
        return value == unset
    return isinstance(value, int | float) and value == unset


def _p(name, kind, default, description="", **rules) -> ParamSpec:
    if kind not in _KINDS:  # pragma: no cover - a typo in the table
        raise ValueError(f"kind: expected one of {_KINDS}, got {kind!r}")
    return ParamSpec(name, kind, default, description=description, **rules)


def _topic(name, default, description=""):
    return _p(name, "str", default, description, nonempty=True)


_SCENE = _p("scene_config", "str", "", "dual-arm scene YAML ('' = config/dual_arm.yaml)",
            read_only=True)
# the per-node overrides of the limits file (drdmp_ros/nodes/_limits.py: the learner, the
# executor and the simulator declare them); their "unset" value takes the file's
_EXECUTION = (
    _p("limits_config", "str", "", "joint limits and envelope YAML ('' = config/limits.yaml)",
       read_only=True),
    # (their number and sign beyond >= 0 are checked by ExecutionLimits, naming the file's key)
    _p("acceleration_limits", "float[]", [0.0], "rad/s^2 per joint; [0.0] = limits_config's",
       low=0.0),
    _p("velocity_limits", "float[]", [0.0], "rad/s per joint; [0.0] = limits_config's",
       low=0.0),
    _p("envelope_mode", "str", "", "slow a trajectory down or reject it; '' = limits_config's",
       choices=("scale", "reject"), unset=""),
    _p("max_time_scale", "float", 0.0, "largest slow-down of 'scale'; 0 = limits_config's",
       low=1.0, unset=0.0),
    _p("max_ik_residual", "float", 0.0, "largest IK residual; 0 = limits_config's", above=0.0,
       unset=0.0),
)
_TRAJECTORY_FORMAT = _topic("trajectory_topic_format",
                            "{arm}/joint_trajectory_controller/joint_trajectory",
                            "per-arm JointTrajectory topic; {arm} is replaced by the arm name")

#: executable -> its parameters (besides the generic ones every node has)
NODE_PARAMETERS: dict[str, tuple[ParamSpec, ...]] = {
    "learner": (
        _p("method", "str", "idr", "Table II variant",
           choices=("dmp", "fixed", "cmu", "idr", "em", "pdr"), read_only=True),
        _p("r", "int", 0, "latent dimension for fixed/cmu/em (0 = none)", low=0, read_only=True),
        _p("ns", "int", 1, "coordination matrices N_s", low=1, read_only=True),
        _p("mf", "int", 0, "pDR-DMP parameter dimension M_f (0 = none)", low=0,
           read_only=True),
        _p("eta", "float", 50.0, "IDR threshold on sigma_1 / sigma_r", above=1.0),
        _p("epsilon", "float", 0.5, "REPS KL bound", above=0.0),
        _p("rollouts", "int", 12, "rollouts per update K", low=2, read_only=True),
        _p("reuse", "int", 1, "previous updates whose rollouts are reused", low=0,
           read_only=True),
        _p("n_basis", "int", 20, "Gaussians per DoF N_f", low=1, read_only=True),
        _p("seed", "int", 0, "seed of the learner's sampling", low=0, read_only=True),
        _p("updates", "int", 0, "stop after this many updates (0 = never)", low=0),
        _p("autostart", "bool", False, "start learning without a ~/start call"),
        _p("exit_when_done", "bool", False, "exit (code 0) after `updates`"),
        _p("checkpoint_dir", "str", "drdmp_session", "session checkpoint directory",
           nonempty=True, read_only=True),
        _p("resume", "bool", True, "continue the session in checkpoint_dir", read_only=True),
        _p("wait_scene_ready", "bool", True, "call scene_ready before every rollout"),
        _topic("scene_ready_service", "scene_ready", "std_srvs/Trigger to call"),
        _p("retry_period", "float", 10.0, "s before a request without answer is re-sent",
           above=0.0),
        _p("reject_penalty", "float", 10.0, "cost of a rollout the executor rejected", low=0.0),
        _p("max_replacements", "int", 5, "new samples for a rollout the executor rejects",
           low=0),
        _SCENE,
        _p("demonstration", "str", "", "YAML with the fold_script demonstration ('' = the "
           "task's)", read_only=True),
        *_EXECUTION,
        _p("min_progress_subscribers", "int", 0, "~/progress subscribers to wait for", low=0),
        _topic("result_topic", "executor/rollout_result", "executor results"),
        _topic("reward_topic", "vision_reward/reward", "vision reward terms"),
        _p("wait_for_recorder", "bool", False,
           "a rollout counts only after the recorder acknowledged its outcome"),
        _topic("recorder_ack_topic", "recorder/written", "the recorder's acknowledgements"),
    ),
    "executor": (
        _SCENE,
        _topic("request_topic", "learner/rollout_request", "rollout requests"),
        _topic("result_topic", "executor/rollout_result", "rollout results"),
        _topic("executed_topic", "executor/executed_trajectory", "executed joint trajectory"),
        _topic("joint_states_topic", "joint_states", "sensor_msgs/JointState input"),
        _TRAJECTORY_FORMAT,
        _p("joint_names", "str[]", [""], "robot joint names in scene order; [''] = the scene's",
           nonempty=True),
        *_EXECUTION,
        _p("start_tolerance", "float", 0.05, "rad: largest start deviation", above=0.0),
        _p("goal_tolerance", "float", 0.1, "rad: largest final deviation", above=0.0),
        _p("start_wait", "float", 2.0, "s to wait for joint states at the start", low=0.0),
        _p("start_lead", "float", 0.1, "s between publishing and the trajectory's start",
           low=0.0),
        _p("execution_timeout", "float", 20.0, "wall-clock s beyond the duration", above=0.0),
        _p("max_duration", "float", 60.0, "s: longest DMP duration accepted", above=0.0),
    ),
    "sim_backend": (
        _SCENE,
        _p("seed", "int", 0, "seed of the garment perturbations and camera noise", low=0),
        _TRAJECTORY_FORMAT,
        _topic("joint_states_topic", "joint_states", "JointState output"),
        _p("joint_state_rate", "float", 100.0, "Hz of /joint_states during a motion",
           above=0.0),
        _p("idle_rate", "float", 20.0, "Hz of /clock and /joint_states while idle", above=0.0),
        _topic("color_topic", "camera/color/image_raw", "colour image output"),
        _topic("depth_topic", "camera/depth/image_raw", "depth image output"),
        _topic("camera_info_topic", "camera/color/camera_info", "CameraInfo output"),
        _p("depth_encoding", "str", "32FC1", "depth in m or mm", choices=("32FC1", "16UC1")),
        _p("pair_timeout", "float", 1.0, "s to wait for the other arm's trajectory", above=0.0),
        _p("start_tolerance", "float", 0.05, "rad: largest start deviation", above=0.0),
        _p("allow_nonzero_velocity_at_trajectory_end", "bool", False,
           "accept a last point not at rest (Jazzy's JointTrajectoryController: false)"),
        _p("publish_clock", "bool", True, "publish /clock (simulated time)"),
        _p("real_time_factor", "float", 0.0, "simulated s per wall s of a motion's playback "
           "(0 = all at once)", low=0.0),
        *_EXECUTION,
        _p("max_duration", "float", 180.0, "s: longest trajectory accepted", above=0.0),
    ),
    "vision_reward": (
        _topic("color_topic", "camera/color/image_raw", "colour image"),
        _topic("depth_topic", "camera/depth/image_raw", "depth image"),
        _topic("camera_info_topic", "camera/color/camera_info", "CameraInfo of the images"),
        _p("sync_slop", "float", 0.02, "max colour/depth stamp gap (s)", low=0.0),
        _p("buffer_size", "int", 30, "image pairs kept", low=1),
        _p("settle_delay", "float", 0.0, "s after 'after' to skip", low=0.0),
        _p("vision_config", "str", "", "vision reward YAML ('' = the default)", read_only=True),
        _p("request_timeout", "float", 120.0, "s a request waits for an image pair", above=0.0),
        _p("max_image_delay", "float", 60.0, "s after 'after' within which a pair answers",
           above=0.0),
        _p("max_clock_skew", "float", 60.0, "s an image may be stamped ahead of the clock",
           above=0.0),
        _p("max_pending", "int", 32, "score requests waiting at most", low=1),
        _p("max_image_age", "float", 0.0, "s an image may be stamped behind the clock (0 = any)",
           low=0.0),
        _p("image_reliability", "str", "reliable", "image subscription reliability",
           choices=("reliable", "best_effort"), read_only=True),
        _p("image_durability", "str", "volatile", "image subscription durability",
           choices=("volatile", "transient_local"), read_only=True),
    ),
    "recorder": (
        _p("topics", "str[]", None, "topics to record"),
        _p("output", "str", "", "bag directory"),
        _p("duration", "float", 0.0, "seconds to record (0: until stopped)", low=0.0),
        _p("chunk_size", "int", 786432, "MCAP chunk size in bytes", low=1),
        _p("max_chunk_interval", "float", 0.5, "max seconds a chunk stays open", low=0.0),
        _p("qos_depth", "int", 100, "history depth of the subscriptions", low=1),
        _p("fsync", "bool", False, "fsync after every chunk"),
        _p("compression", "str", "", "chunk compression", choices=("", "zstd", "lz4")),
        _p("ack_topics", "str[]", None, "topics whose messages are acknowledged once written"),
        _p("append", "bool", False, "add a new file to an existing bag"),
    ),
    "replayer": (
        _p("bag", "str", "", "bag directory to play"),
        _p("rate", "float", 1.0, "playback rate", above=0.0),
        _p("loop", "bool", False, "play again from the start at the end"),
        _p("remap", "str[]", None, "FROM:=TO topic remappings"),
        _p("topics", "str[]", None, "topics to play (default all)"),
        _p("clock", "bool", False, "publish /clock with the bag time"),
        _p("clock_frequency", "float", 40.0, "/clock rate in Hz", above=0.0),
        _p("qos_depth", "int", 100, "publisher history depth", low=1),
        _p("wait_for_subscribers", "int", 0, "subscribers to wait for per topic", low=0),
        _p("wait_timeout", "float", 30.0, "seconds to wait for them", above=0.0),
        _p("delay", "float", 0.0, "seconds to wait before playing", low=0.0),
    ),
    "operator": (
        _p("prompt", "str", "Reset the garment in the grippers, then press Enter.",
           "text shown when the learner waits for the scene"),
    ),
    "probe": (
        _p("mode", "str", "serve", "serve or check", choices=("serve", "check")),
        _topic("topic", "drdmp/probe/heartbeat", "heartbeat topic"),
        _topic("service", "drdmp/probe/ping", "ping service"),
        _p("timeout", "float", 10.0, "check mode: seconds to wait", above=0.0),
        _p("rate", "float", 5.0, "serve mode: heartbeats per second", above=0.0),
    ),
}

#: parameters rclpy declares on every node
GENERIC_PARAMETERS = (_p("use_sim_time", "bool", False, "follow /clock"),
                      _p("start_type_description_service", "bool", True,
                         "the type description service"))

#: node class -> executable (how :func:`param_reader` finds a node's table)
NODE_CLASSES = {"LearnerNode": "learner", "Executor": "executor", "SimBackend": "sim_backend",
                "VisionRewardNode": "vision_reward", "Recorder": "recorder",
                "Replayer": "replayer", "Operator": "operator", "Probe": "probe"}


def _table(executable: str) -> dict[str, ParamSpec]:
    specs = NODE_PARAMETERS.get(executable, ())
    return {s.name: s for s in (*GENERIC_PARAMETERS, *specs)}


def _learner_settings(values: dict, where: str) -> None:
    from drdmp_core import LearnerSettings

    keys = LearnerSettings.keys()
    try:
        LearnerSettings.from_dict({k: values[k] for k in keys})
    except ValueError as exc:
        raise ValueError(f"{where}{exc}") from None


def _recorder(values: dict, where: str) -> None:
    ack = values.get("ack_topics") or []
    missing = [t for t in ack if t not in (values.get("topics") or [])]
    if missing:
        raise ValueError(f"{where}ack_topics: {missing} are not among the recorded topics")


# whole-node checks beyond one parameter at a time
_NODE_CHECKS = {"learner": _learner_settings, "recorder": _recorder}


def check_node_parameters(executable: str, values: dict, where: str = "") -> dict:
    """Check a node's parameter values against its table; return them normalized.

    Parameters
    ----------
    executable : str
        A key of :data:`NODE_PARAMETERS`.
    values : dict
        Parameter name -> value (parameters not given keep their defaults).
    where : str
        Prefix of the messages, e.g. ``"learner."``.

    Raises
    ------
    ValueError
        One line: ``"<where><name>: ..."`` for an unknown name (with the closest known one),
        a wrong type or an out-of-range value; every problem found, joined by ``"; "``.
    """
    table = _table(executable)
    problems, out = [], {}
    for name, value in values.items():
        spec = table.get(name)
        if spec is None:
            close = difflib.get_close_matches(name, list(table), n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            problems.append(f"{where}{name}: {executable} has no such parameter{hint}")
            continue
        try:
            out[name] = spec.check(value, f"{where}{name}")
        except ValueError as exc:
            problems.append(str(exc))
    if not problems and executable in _NODE_CHECKS:
        merged = {n: s.default for n, s in table.items()} | out
        try:
            _NODE_CHECKS[executable](merged, where)
        except ValueError as exc:
            problems.append(str(exc))
    if problems:
        raise ValueError("; ".join(problems))
    return out


def param_reader(node, overrides: dict | None = None):
    """A function ``param(name, default, description)`` declaring parameters on ``node``.

    The declared value (from ``--ros-args -p`` or the default) is returned unless ``overrides``
    (plain command-line options) holds a value other than None for that name. When the node's
    class is in :data:`NODE_CLASSES`, the value is checked against its row of the table
    (ValueError naming the parameter: the node exits with that line, code 2).
    """
    from rcl_interfaces.msg import ParameterDescriptor

    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    table = _table(NODE_CLASSES.get(type(node).__name__, ""))

    def param(name, default, description):
        value = node.declare_parameter(
            name, default, ParameterDescriptor(description=description)
        ).value
        value = given.get(name, value)
        spec = table.get(name)
        if spec is not None:
            if not isinstance(value, str | bool | int | float | type(None)):
                value = list(value)  # rclpy's arrays (array.array for doubles)
            value = spec.check(value)
        return value

    return param
