"""Simulated two-WAM backend: what the real arms, grippers, garment and camera would do.

The node stands in for two ros2_control joint_trajectory_controllers and an RGB-D camera:

- subscribes trajectory_msgs/JointTrajectory on ``/<arm>/joint_trajectory_controller/
  joint_trajectory`` for each arm; the two arms' trajectories of a rollout carry the same
  header.stamp (their common start) and are executed together; a trajectory whose partner does
  not arrive within ``pair_timeout`` is rejected (the simulated garment couples the arms, and a
  lost message must not turn into a different episode: the executor times out and the learner
  retries);
- accepts or refuses each trajectory as a Jazzy JointTrajectoryController and a real arm would
  (:func:`drdmp_core.accept_trajectory`: the controller's own rules and reason texts, e.g. a
  non-zero last velocity unless ``allow_nonzero_velocity_at_trajectory_end``; the start within
  ``start_tolerance``; the interpolated motion within the joint position, velocity and
  acceleration limits, shared with the executor: :mod:`drdmp_ros.nodes._limits`; no longer
  than ``max_duration``, as an episode is simulated in one go). A refused
  trajectory is logged with its reason and nothing moves; nothing anybody publishes can move
  the simulated arms beyond their limits;
- simulates the episode with drdmp_core (:func:`drdmp_core.tasks.simulate_episode`:
  computed-torque tracking at 500 Hz of the motion the controller interpolates (cubic Hermite
  through positions and velocities, quintic with accelerations), efforts clipped to the
  URDF's, the garment held, released and settled, the rooftop camera), seeded from ``seed``
  and the commanded trajectory;
- holds an arm on a one-point trajectory at ``time_from_start`` 0 (what Jazzy's controller
  commands itself to stop: ``set_hold_position``): the arm stays at that point's positions,
  which must be within ``start_tolerance`` of where it is (and obey the rules above); a rollout
  being played back (``real_time_factor`` > 0) stops there, both arms (the simulated garment
  couples them), without images. An empty trajectory is refused ("Empty trajectory
  received."), as by the controller, and changes nothing;
- publishes ``/joint_states`` at ``joint_state_rate`` over the motion, then the colour (rgb8)
  and depth (32FC1 m, or 16UC1 mm with ``depth_encoding``) images and the CameraInfo, stamped
  when the garment has settled, with transient-local durability (a late subscriber gets the
  last pair);
- owns the simulated time: it publishes ``/clock`` (the other nodes run with
  ``use_sim_time``), advancing with the wall clock while idle and jumping over each episode,
  which is simulated as fast as the computer allows; with ``real_time_factor`` > 0 the
  episode is still simulated in one go (the simulated clock paused meanwhile), but its joint
  states are then played back paced, ``real_time_factor`` simulated seconds per wall-clock
  second (the clock with them), so that a hold can stop the motion half-way, as on the real
  arms;
- services ``~/reset`` (std_srvs/Trigger: arms back to the start configuration, garment
  discarded) and ``/scene_ready`` (std_srvs/Trigger, what a human answers on the real set-up:
  the scene is reset and ready for the next rollout).

The two arms' trajectories of an episode must have the same point times.
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from drdmp_core import TrajectoryPointValues, accept_trajectory, stack_interpolations, step_from_ns
from drdmp_core.tasks import ClothFoldTask, ClothTaskConfig, simulate_episode
from drdmp_ros._images import array_to_image, camera_info_from_K
from drdmp_ros._msgs import joint_state, ns_to_stamp, stamp_to_ns
from drdmp_ros._qos import CAMERA_INFO, LATCHED, STATE
from drdmp_ros.nodes._limits import declare_execution
from drdmp_ros.nodes._params import param_reader
from drdmp_ros.nodes._run import guarded, spin_node


class SimBackend(Node):
    """See the module docstring; parameters are declared in ``__init__``."""

    def __init__(self):
        super().__init__("sim_backend")
        p = param_reader(self)
        scene = p("scene_config", "", "dual-arm scene YAML ('' = config/dual_arm.yaml)")
        self.seed = p("seed", 0, "seed of the garment perturbations and camera noise")
        topic_fmt = p("trajectory_topic_format",
                      "{arm}/joint_trajectory_controller/joint_trajectory",
                      "per-arm JointTrajectory topic; {arm} is replaced by the arm name")
        js_topic = p("joint_states_topic", "joint_states", "JointState output")
        self.js_rate = p("joint_state_rate", 100.0, "Hz of /joint_states during a motion")
        idle_rate = p("idle_rate", 20.0, "Hz of /clock and /joint_states while idle")
        color = p("color_topic", "camera/color/image_raw", "colour image output (rgb8)")
        depth = p("depth_topic", "camera/depth/image_raw", "depth image output")
        info = p("camera_info_topic", "camera/color/camera_info", "CameraInfo output")
        self.depth_encoding = p("depth_encoding", "32FC1", "'32FC1' (m) or '16UC1' (mm)")
        self.pair_timeout = p("pair_timeout", 1.0, "s to wait for the other arm's trajectory")
        self.start_tol = p("start_tolerance", 0.05, "rad: largest distance of a first point at "
                           "time 0 from the arm (the controller's state tolerance)")
        self.allow_end_velocity = p("allow_nonzero_velocity_at_trajectory_end", False,
                                    "accept a last point that is not at rest (Jazzy's "
                                    "JointTrajectoryController default: false)")
        self.publish_clock = p("publish_clock", True, "publish /clock (simulated time)")
        self.max_duration = p("max_duration", 180.0, "s: longest trajectory accepted (the "
                              "executor's max_duration times its max_time_scale); a longer "
                              "one is refused with the reason, nothing moves")
        self.rt_factor = p("real_time_factor", 0.0, "simulated s per wall-clock s at which a "
                           "rollout's joint states are played back (0 = as fast as possible, "
                           "all at once: a hold cannot stop a motion half-way)")
        if self.depth_encoding not in ("32FC1", "16UC1"):
            raise ValueError(f"depth_encoding: expected '32FC1' or '16UC1', got "
                             f"{self.depth_encoding!r}")

        self.task = ClothFoldTask(ClothTaskConfig(), scene_path=scene or None)
        sc = self.task.scene
        self.names = tuple(sc.joint_names)
        self.arms = {a.name: (tuple(a.joint_names), np.asarray(a.q_idx)) for a in sc.arms}
        self.limits, _ = declare_execution(p, sc)
        self.q_start = self.task.start_configuration().copy()
        self.q = self.q_start.copy()
        self.pending: dict[str, tuple] = {}
        self.playback = None  # a rollout's joint states being played back (real_time_factor)
        self._rate = 1.0      # simulated s per wall-clock s now
        self.rejected = 0
        self.errors = 0
        self.episodes = 0
        self._wall0 = time.monotonic()
        self.sim_ns = self.get_clock().now().nanoseconds  # the simulated clock starts now
        self._idle_from = (time.monotonic(), self.sim_ns)

        self.pub_js = self.create_publisher(JointState, js_topic, STATE)
        self.pub_clock = self.create_publisher(ClockMsg, "/clock", 10)
        self.pub_color = self.create_publisher(Image, color, LATCHED)
        self.pub_depth = self.create_publisher(Image, depth, LATCHED)
        self.pub_info = self.create_publisher(CameraInfo, info, CAMERA_INFO)
        for arm in self.arms:
            self.create_subscription(JointTrajectory, topic_fmt.format(arm=arm),
                                     guarded(self)(self._on_trajectory(arm)), 10)
        self.create_service(Trigger, "~/reset", guarded(self)(self.on_reset))
        self.create_service(Trigger, "scene_ready", guarded(self)(self.on_scene_ready))
        self.create_timer(1.0 / idle_rate, guarded(self)(self.tick),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self.rt_factor > 0:
            self.create_timer(0.25 / self.js_rate, guarded(self)(self._play_step),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"sim_backend ready: arms {list(self.arms)}, seed {self.seed}")

    # ------------------------------------------------------------------ time
    def _now(self) -> int:
        """Simulated time (ns): advances with the wall clock while idle (and at
        ``real_time_factor`` during a playback)."""
        w0, s0 = self._idle_from
        return max(self.sim_ns, s0 + int((time.monotonic() - w0) * 1e9 * self._rate))

    def _set_rate(self, rate: float) -> None:
        self._set_time(self._now())
        self._rate = rate

    def _set_time(self, ns: int) -> None:
        self.sim_ns = max(int(ns), self._now())
        self._idle_from = (time.monotonic(), self.sim_ns)
        if self.publish_clock:
            self.pub_clock.publish(ClockMsg(clock=ns_to_stamp(self.sim_ns)))

    def tick(self) -> None:
        self._set_time(self._now())
        if self.playback is not None:  # the played-back states are the arms' now
            return
        self.pub_js.publish(joint_state(self.names, self.q, np.zeros_like(self.q), self.sim_ns))
        for _, _, received, _ in list(self.pending.values()):
            if time.monotonic() - received > self.pair_timeout:
                # the garment couples the arms: one arm alone would tear or drop it, and a
                # lost message must not become a different episode. Nothing moves; the
                # executor times out and the learner retries the rollout.
                missing = sorted(set(self.arms) - set(self.pending))
                self.rejected += 1
                self.get_logger().warning(
                    f"rejected the trajectory of {sorted(self.pending)}: no trajectory for "
                    f"{missing} with the same stamp within {self.pair_timeout:g} s (the "
                    f"simulated garment needs both arms); nothing moves")
                self.pending.clear()
                break

    # ------------------------------------------------------------------ services
    def on_reset(self, request, response):
        self._stop_playback()
        self.q = self.q_start.copy()
        self.pending.clear()
        self.tick()  # the new state goes out before the answer
        response.success, response.message = True, "arms at the start configuration"
        return response

    def on_scene_ready(self, request, response):
        self.on_reset(request, response)
        response.message = "simulated scene reset: arms at the start, a fresh garment"
        return response

    # ------------------------------------------------------------------ trajectories
    def _on_trajectory(self, arm: str):
        names, idx = self.arms[arm]
        limits = self.limits.subset(idx)

        def on_trajectory(msg: JointTrajectory) -> None:
            points = [TrajectoryPointValues(
                time_from_start_ns=stamp_to_ns(pt.time_from_start), positions=tuple(pt.positions),
                velocities=tuple(pt.velocities), accelerations=tuple(pt.accelerations),
                effort=tuple(pt.effort)) for pt in msg.points]
            stamp = stamp_to_ns(msg.header.stamp)
            if len(points) == 1 and points[0].time_from_start_ns == 0:
                self._hold(arm, msg.joint_names, points[0], stamp)
                return
            if self.playback is not None:
                self.rejected += 1
                self.get_logger().warning(
                    f"rejected trajectory for {arm}: the arms are executing a rollout (the "
                    f"simulator cannot replace a running motion; a hold stops it)")
                return
            last = points[-1].time_from_start_ns if points else 0
            if last > self.max_duration * 1e9:  # the simulation would take minutes
                self.rejected += 1
                self.get_logger().warning(
                    f"rejected trajectory for {arm}: it lasts {last / 1e9:g} s, longer than "
                    f"max_duration {self.max_duration:g} s; the arm holds its position")
                return
            accepted, reason = accept_trajectory(
                names, msg.joint_names, points, current=self.q[idx], limits=limits,
                start_tolerance=self.start_tol,
                allow_nonzero_velocity_at_trajectory_end=self.allow_end_velocity,
                stamp_ns=stamp, now_ns=self._now())
            if accepted is None:
                self.rejected += 1
                self.get_logger().warning(f"rejected trajectory for {arm}: {reason}; the arm "
                                          f"holds its position")
                return
            self.pending[arm] = (stamp, accepted, time.monotonic(), self._now())
            stamps = {v[0] for v in self.pending.values()}
            if len(self.pending) == len(self.arms) and len(stamps) == 1:
                self._execute()
            elif len(stamps) > 1:  # an older trajectory of the other arm: drop it
                self.pending = {arm: self.pending[arm]}

        return on_trajectory

    def _hold(self, arm: str, joint_names, point: TrajectoryPointValues, stamp: int) -> None:
        """A one-point trajectory at time 0: the arm holds that point's positions."""
        names, idx = self.arms[arm]
        # the point held for a nanosecond: accepted by the controller's rules (names, sizes,
        # finite values, at rest) and the start tolerance exactly when the hold is
        accepted, reason = accept_trajectory(
            names, joint_names, [point, dataclasses.replace(point, time_from_start_ns=1)],
            current=self.q[idx], limits=self.limits.subset(idx), start_tolerance=self.start_tol,
            allow_nonzero_velocity_at_trajectory_end=self.allow_end_velocity,
            stamp_ns=stamp, now_ns=self._now())
        if accepted is None:
            self.rejected += 1
            self.get_logger().warning(f"rejected hold for {arm}: {reason}; the arm goes on")
            return
        self.pending.pop(arm, None)  # a new trajectory replaces the controller's last one
        pb = self._stop_playback()
        self.q[idx] = accepted.q[0]
        if pb is not None:
            self.get_logger().info(
                f"hold for {arm}: the rollout stops {(self.sim_ns - pb['stamp']) / 1e9:.3f} s "
                f"after its trajectory's stamp, {(self.sim_ns - pb['start']) / 1e9:.3f} s into "
                f"its {pb['total'] / 1e9:.3f} s motion; both arms hold (the simulated garment "
                f"couples them); no images")
        else:
            self.get_logger().info(f"hold for {arm}: the arm holds its position")
        self.pub_js.publish(joint_state(self.names, self.q, np.zeros_like(self.q), self.sim_ns))

    def _stop_playback(self):
        """End a playback where it is (the arms at the last state played); return it."""
        pb, self.playback = self.playback, None
        if pb is not None:
            self._set_rate(1.0)
        return pb

    def _play_step(self) -> None:
        """Publish the played-back joint states that are due; the episode's end at the last."""
        pb = self.playback
        if pb is None:
            return
        now = self._now()
        states = pb["states"]
        while pb["next"] < len(states) and states[pb["next"]][0] <= now:
            stamp, q, qd = states[pb["next"]]
            pb["next"] += 1
            self.q = q.copy()
            self._publish_state(stamp, q, qd)
        if pb["next"] == len(states):
            self._stop_playback()
            pb["done"]()

    def _execute(self) -> None:
        pend, self.pending = self.pending, {}
        stamp, first, _, arrived = next(iter(pend.values()))
        t = first.t_ns
        for _, acc, _, _ in pend.values():
            if acc.t_ns.shape != t.shape or np.any(acc.t_ns != t):
                self.rejected += 1
                self.get_logger().warning(
                    f"rejected rollout: the arms' trajectories differ in timing ({t.size} vs "
                    f"{acc.t_ns.size} points, ending at {t[-1]} vs {acc.t_ns[-1]} ns): the "
                    f"simulated garment needs both arms on the same points; nothing moves")
                return
        Q = np.empty((t.size, len(self.names)))
        for arm, (_, acc, _, _) in pend.items():
            Q[:, self.arms[arm][1]] = acc.q
        arms = list(pend)
        reference = stack_interpolations([pend[a][1].interp for a in arms],
                                          [self.arms[a][1] for a in arms], len(self.names))
        dt = step_from_ns(int(t[-1]), t.size)
        start = max(stamp, arrived)  # the motion starts at its stamp, or on arrival if later
        total = int(t[-1])

        paced = self.rt_factor > 0
        motion = []  # (time from start ns, q, qd) of each joint state

        def publish_motion(tr) -> None:
            # the joint states go out as soon as the arms' motion is simulated, so that the
            # executor processes them while the garment is being simulated
            step = max(1, round(1.0 / (self.js_rate * tr.dt)))
            for k in range(0, tr.t.size, step):
                if tr.t[k] * 1e9 < total:
                    motion.append((round(tr.t[k] * 1e9), tr.q[k], tr.qd[k]))
            k_end = int(np.argmin(np.abs(tr.t * 1e9 - total)))
            motion.append((total, tr.q[k_end], tr.qd[k_end]))
            if not paced:
                for offset, q, qd in motion:
                    self._publish_state(start + offset, q, qd)
                self.q = tr.q[k_end].copy()

        paused = self._now()  # (paced: the simulated clock waits for the computation)
        t0 = time.perf_counter()
        ep = simulate_episode(self.task, Q, dt, self.seed, on_tracked=publish_motion,
                              reference=reference)
        wall = time.perf_counter() - t0
        if paced:  # played back from its stamp (or now, if later); the images at its end
            self._idle_from = (time.monotonic(), paused)
            begin = max(start, self._now())
            self._set_time(begin)
            self._rate = self.rt_factor
            self.playback = {
                "start": begin, "stamp": stamp, "total": total, "next": 0,
                "states": [(begin + o, q.copy(), qd.copy()) for o, q, qd in motion],
                "done": lambda: self._episode_done(ep, begin, total, t.size, wall)}
            return
        self._episode_done(ep, start, total, t.size, wall)

    def _episode_done(self, ep, start: int, total: int, n_points: int, wall: float) -> None:
        """The motion is over: the images when the garment has settled, the episode's line."""
        tr = ep.tracking
        shot = start + total + round(self.task.config.settle_time * 1e9)
        self._set_time(shot)
        self._publish_images(ep, shot)
        self.episodes += 1
        self.get_logger().info(f"episode {self.episodes}: {n_points} points over "
                               f"{total / 1e9:.3f} s "
                               f"simulated in {wall:.2f} s; tracking error "
                               f"{tr.error_max.max():.4f} rad; peak joint speed "
                               f"{np.abs(tr.qd).max():.3f} rad/s")

    def _publish_state(self, stamp: int, q, qd) -> None:
        # /clock is set once per episode (at its end), not with every state: a clock message per
        # state doubles the burst, and every node on sim time would process each of them
        self.pub_js.publish(joint_state(self.names, q, qd, stamp))

    def _publish_images(self, ep, stamp: int) -> None:
        cam = self.task.camera
        frame = cam.params.frame_id
        when = ns_to_stamp(stamp)
        if self.depth_encoding == "16UC1":
            depth = np.clip(np.rint(ep.depth * 1000.0), 0, 65535).astype(np.uint16)
        else:
            depth = ep.depth
        self.pub_depth.publish(array_to_image(depth, self.depth_encoding, when, frame))
        self.pub_color.publish(array_to_image(ep.rgb, "rgb8", when, frame))
        # after the images, as camera drivers do (see CAMERA_INFO)
        self.pub_info.publish(camera_info_from_K(cam.K, ep.rgb.shape[1], ep.rgb.shape[0], frame,
                                                 when))


def main(args: list[str] | None = None) -> int:
    return spin_node("sim_backend", SimBackend, args)


if __name__ == "__main__":
    sys.exit(main())
