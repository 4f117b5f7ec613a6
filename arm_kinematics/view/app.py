"""
The browser view's page: a viser scene of the live arm and its controls.

What the page shows (every page connected sees the same; a reloaded page reconnects):

* the arm from its URDF (:class:`~arm_kinematics.view.scene.ArmScene`), posed from the newest
  ``joint_states``, grey with a STALE label when they stop or never came;
* the tool frame from ``ee_pose``, its position written beside it;
* a target: a gizmo to drag and numeric x/y/z fields beside it, pitch and roll sliders; each
  change asks ``solve_ik`` (one call in flight); a reachable target shows the solution as a
  ghost arm and enables Move, an unreachable one shows the reason and commands nothing. Move
  (and, with "Move on release", letting go of the gizmo) sends motion_node a ``move_to`` goal,
  PTP or LIN; a goal running then is cancelled first (the arm stops along its path) and the
  new one is sent once it has ended; Stop cancels it;
* the planned path: the tool's path of the newest trajectory on
  ``joint_trajectory_controller/joint_trajectory`` (motion_node's plans), drawn from its
  arrival, before the arm starts, until the trajectory's end;
* while ``solve_ik`` or ``move_to`` is not there, the page says it waits for it, and works as
  soon as it appears;
* joint sliders that command positions directly;
* the latest ``sysid/estimates`` as a table, when sysid_node runs, and ``sysid/torque`` as one
  plot per joint of the measured and the predicted torque.

The drawing runs in a thread of its own at the display rate (:class:`ViewApp`): each frame
takes the newest of each stream from the ROS side and sends only what changed. viser's event
loop runs in its own thread and GUI callbacks in viser's thread pool; none of them waits for
ROS.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Optional, Sequence

from arm_kinematics.core.config import ArmConfig
from arm_kinematics.core.joint_state import JointStateError, select_positions
from arm_kinematics.core.kinematics import TOOL_DOWN_PITCH
from arm_kinematics.core.names import (
    BASE_FRAME, JOINT_STATES_TOPIC, MOVE_TO_ACTION, ROBOT_DESCRIPTION_TOPIC, SOLVE_IK_SERVICE,
    stamp_seconds, SYSID_ESTIMATES_TOPIC, SYSID_TORQUE_TOPIC, TOOL_FRAME, TRAJECTORY_TOPIC)
from arm_kinematics.view.scene import (
    ArmScene, DEFAULT_CAMERA, matrix_to_wxyz, PathError, planned_path, PlannedPath, Shape)
from arm_kinematics.view.state import (
    estimates_table, IKAnswer, IKRequest, MOTIONS, MoveReport, MoveRequest, Ticker,
    torque_series)
import numpy as np
import viser
from viser import uplot

# Colours (RGB 0-255) and the ghost's opacity.
LIVE_COLOUR = (235, 120, 20)
STALE_COLOUR = (150, 150, 150)
GHOST_COLOUR = (40, 170, 80)
GHOST_OPACITY = 0.45
PATH_COLOUR = (30, 90, 230)
PATH_THICKNESS_PX = 4.0
# Default target [m] (in front of the arm, tool down) and the limits of the x/y/z fields [m].
DEFAULT_TARGET = (0.25, 0.04, 0.05)
TARGET_LIMIT_M = 1.0
# How often the status text is rewritten [s].
STATUS_PERIOD_S = 0.25
# Round trips kept for the IK timing shown [calls].
IK_TIMES_KEPT = 50
# The velocity scaling's field: its range and default (MoveTo's velocity_scaling, in (0, 1]).
VELOCITY_SCALING_MIN = 0.01
VELOCITY_SCALING_DEFAULT = 1.0


class ViewApp:
    """
    The page on ``server``, fed by ``ros`` (a :class:`~arm_kinematics.view.ros_side.ViewNode`).

    :meth:`start` starts the drawing thread, :meth:`stop` ends it (within one frame).
    """

    def __init__(self, server: viser.ViserServer, ros, arm: ArmConfig, urdf: str,
                 fps: float = 30.0) -> None:
        self.server = server
        self.ros = ros
        self.arm = arm
        self.urdf = urdf
        self.scene = ArmScene.from_urdf(urdf)
        self.ticker = Ticker(fps)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='view-draw', daemon=True)
        self._lock = threading.Lock()
        self._serial = 0
        self._answer: Optional[IKAnswer] = None
        self._ik_times: list[float] = []
        self._seen = {'joints': 0, 'pose': 0, 'answer': 0, 'estimates': 0, 'torque': 0,
                      'description': 0, 'trajectory': 0, 'move': 0}
        self._stale_drawn: Optional[bool] = None
        self._status_at = 0.0
        self._pose_text = ''
        self._joint_problem = ''
        self._description_note = ''
        self._latest_q: Optional[np.ndarray] = None
        self._latest_stamp: Optional[float] = None      # of the newest joint state [s]
        self._path: Optional[PlannedPath] = None
        self._path_note = ''
        self._ready_drawn: Optional[tuple[bool, bool]] = None
        self._sliders_synced = False
        self._shapes_of: dict[str, list] = {}
        self._dragging: set = set()
        self.error: Optional[BaseException] = None
        self._build()

    # --- building the page ----------------------------------------------------------------------

    def _build(self) -> None:
        server = self.server
        server.gui.configure_theme(show_logo=False, show_share_button=False, dark_mode=False,
                                   control_width='medium')
        server.gui.set_panel_label('arm_kinematics')
        camera = server.initial_camera
        camera.position = DEFAULT_CAMERA.position
        camera.look_at = DEFAULT_CAMERA.look_at
        camera.up = DEFAULT_CAMERA.up
        camera.fov = DEFAULT_CAMERA.fov_y
        scene = server.scene
        scene.set_up_direction('+z')
        scene.world_axes.visible = False
        self.live = self._add_arm('/arm', LIVE_COLOUR, None)
        self.ghost = self._add_arm('/ghost', GHOST_COLOUR, GHOST_OPACITY)
        self.ghost['/'].visible = False
        self.tool = scene.add_frame('/tool', axes_length=0.06, axes_radius=0.004,
                                    visible=False)
        self.tool_label = scene.add_label('/tool/label', TOOL_FRAME, position=(0.0, 0.0, 0.03),
                                          anchor='bottom-left')
        self.stale_label = scene.add_label('/stale', '', position=(0.0, 0.0, 0.35),
                                           anchor='bottom-center', font_screen_scale=1.3)
        self.gizmo = scene.add_transform_controls(
            '/target', scale=0.15, disable_rotations=True, depth_test=False,
            position=DEFAULT_TARGET)
        self.target_label = scene.add_label('/target/reason', '', position=(0.0, 0.0, 0.04),
                                            anchor='bottom-left', visible=False)
        self.gizmo.on_update(self._on_gizmo)
        self.path = None                # the planned path's line, made at the first path

        gui = server.gui
        self.status = gui.add_markdown('starting...')
        with gui.add_folder(f'Target ({BASE_FRAME})'):
            self.x = gui.add_number('x [m]', DEFAULT_TARGET[0], min=-TARGET_LIMIT_M,
                                    max=TARGET_LIMIT_M, step=0.001)
            self.y = gui.add_number('y [m]', DEFAULT_TARGET[1], min=-TARGET_LIMIT_M,
                                    max=TARGET_LIMIT_M, step=0.001)
            self.z = gui.add_number('z [m]', DEFAULT_TARGET[2], min=-TARGET_LIMIT_M,
                                    max=TARGET_LIMIT_M, step=0.001)
            self.pitch = gui.add_slider('pitch [rad]', -math.pi, math.pi, 0.01,
                                        round(TOOL_DOWN_PITCH, 2))
            self.roll = gui.add_slider('roll [rad]', -math.pi, math.pi, 0.01, 0.0)
            self.ik_status = gui.add_markdown('IK: asking...')
        with gui.add_folder(f'Move ({MOVE_TO_ACTION}, motion_node)'):
            self.motion = gui.add_dropdown('motion', MOTIONS, initial_value=MOTIONS[0])
            self.velocity_scaling = gui.add_number(
                'velocity scaling', VELOCITY_SCALING_DEFAULT, min=VELOCITY_SCALING_MIN, max=1.0,
                step=0.01)
            self.on_release = gui.add_checkbox('Move on release', False,
                                               hint='letting go of the gizmo sends the move')
            self.move = gui.add_button('Move', disabled=True)
            self.stop_button = gui.add_button('Stop')
            self.move_status = gui.add_markdown(f'{MOVE_TO_ACTION}: no goal yet')
            self.path_status = gui.add_markdown(f'planned path: none yet ({TRAJECTORY_TOPIC})')
        for handle in (self.x, self.y, self.z, self.pitch, self.roll):
            handle.on_update(self._on_target_field)
        self.move.on_click(self._on_move)
        self.stop_button.on_click(lambda _: self.ros.stop_move())
        with gui.add_folder('Joints (command positions)'):
            self.sliders = [
                gui.add_slider(f'{name} [rad]', float(low), float(high), 0.01, 0.0)
                for name, low, high in zip(self.arm.joint_names, self.arm.lower, self.arm.upper)]
            self.sync = gui.add_button('Sliders to the arm')
        for slider in self.sliders:
            slider.on_update(self._on_joint_slider)
        self.sync.on_click(lambda _: self._sync_sliders())
        with gui.add_folder(f'Identification ({SYSID_ESTIMATES_TOPIC})',
                            expand_by_default=False):
            self.estimates = gui.add_markdown(
                f'waiting for {SYSID_ESTIMATES_TOPIC} (is sysid_node running?)')
        with gui.add_folder(f'Torque, measured and predicted ({SYSID_TORQUE_TOPIC})',
                            expand_by_default=False) as self.torque_folder:
            self.torque_note = gui.add_markdown(f'waiting for {SYSID_TORQUE_TOPIC}')
        self.torque_plots: dict = {}

    def _add_arm(self, root: str, colour, opacity) -> dict:
        """
        Frames under ``root``, one per link, and the links' shapes.

        Returns {link: frame handle}, and the root's frame as '/'.
        """
        scene = self.server.scene
        frames = {'/': scene.add_frame(root, show_axes=False)}
        shapes = []
        poses = self.scene.link_poses(np.zeros(len(self.scene.joint_names)))
        for link in self.scene.links:
            T = poses[link]
            frames[link] = scene.add_frame(f'{root}/{link}', show_axes=False,
                                           position=T[:3, 3], wxyz=matrix_to_wxyz(T[:3, :3]))
        for index, shape in enumerate(self.scene.shapes):
            if root == '/ghost' and shape.link == self.scene.root:
                continue                # the root does not move: the live arm's is there
            shapes.append(self._add_shape(f'{root}/{shape.link}/shape{index}', shape, colour,
                                          opacity))
        self._shapes_of[root] = shapes
        return frames

    def _add_shape(self, name: str, shape: Shape, colour, opacity):
        scene = self.server.scene
        position = shape.T_link_shape[:3, 3]
        wxyz = matrix_to_wxyz(shape.T_link_shape[:3, :3])
        if shape.kind == 'box':
            return scene.add_box(name, colour, shape.size, opacity=opacity, position=position,
                                 wxyz=wxyz)
        if shape.kind == 'cylinder':
            radius, length = shape.size
            return scene.add_cylinder(name, radius, length, colour, opacity=opacity,
                                      position=position, wxyz=wxyz)
        return scene.add_icosphere(name, shape.size[0], colour, opacity=opacity,
                                   position=position, wxyz=wxyz)

    # --- the drawing thread ----------------------------------------------------------------------

    def start(self) -> 'ViewApp':
        """Start drawing; returns self."""
        self._thread.start()
        return self

    def alive(self) -> bool:
        """Return True while the drawing thread runs."""
        return self._thread.is_alive()

    def stop(self) -> None:
        """Stop drawing (within one frame)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    @property
    def fps(self) -> float:
        """Frames drawn per second from new joint states (the server side's rate)."""
        return self.ticker.fps

    def ik_median_ms(self) -> Optional[float]:
        """Median round trip of the recent solve_ik calls [ms], None before the first."""
        with self._lock:
            times = sorted(self._ik_times)
        return 1e3 * times[len(times) // 2] if times else None

    def _run(self) -> None:
        try:
            self._request_ik()
            while not self._stop.is_set():
                now = time.monotonic()
                if self.ticker.due(now):
                    self.draw(now)
                self._stop.wait(self.ticker.wait_s(time.monotonic()))
        except Exception as error:   # noqa: B902 - reported by the CLI, which then exits 1
            self.error = error

    def draw(self, now: float) -> None:
        """One frame: apply whatever is new since the last one."""
        ros = self.ros
        with self.server.atomic():
            self._seen['joints'], joints = ros.joint_states.newer(self._seen['joints'])
            if joints is not None:
                self._draw_joints(joints[1])
                self.ticker.frame(now)
            else:
                self.ticker.idle(now)
            self._seen['pose'], pose = ros.ee_pose.newer(self._seen['pose'])
            if pose is not None:
                self._draw_pose(pose[1])
            self._seen['answer'], answer = ros.ik_answers.newer(self._seen['answer'])
            if answer is not None:
                self._draw_answer(answer)
            self._seen['estimates'], estimates = ros.estimates.newer(self._seen['estimates'])
            if estimates is not None:
                self._draw_estimates(estimates)
            self._seen['torque'], torque = ros.torque.newer(self._seen['torque'])
            if torque is not None:
                self._draw_torque(torque)
            self._seen['trajectory'], trajectory = ros.trajectories.newer(
                self._seen['trajectory'])
            if trajectory is not None:
                self._draw_trajectory(trajectory)
            self._seen['move'], report = ros.move_reports.newer(self._seen['move'])
            if report is not None:
                self._draw_move(report)
            if self._path is not None and self._latest_stamp is not None and \
                    self._latest_stamp >= self._path.end:
                self._hide_path()
            self._seen['description'], text = ros.description.newer(self._seen['description'])
            if text is not None:
                self._description_note = '' if text == self.urdf else (
                    f'\n\n**{ROBOT_DESCRIPTION_TOPIC} differs from this arm**: start the view '
                    "with fk_node's --config")
            stale = ros.joint_freshness.is_stale(now)
            if stale != self._stale_drawn:
                self._draw_staleness(stale)
            if stale:
                self.stale_label.text = ros.joint_freshness.describe(now)
            if now - self._status_at >= STATUS_PERIOD_S:
                self._status_at = now
                self._draw_status(now)

    def _draw_joints(self, message) -> None:
        try:
            q = select_positions(message.name, message.position, self.scene.joint_names)
        except JointStateError as error:
            self._joint_problem = f'{JOINT_STATES_TOPIC} refused: {error}'
            return
        self._joint_problem = ''
        self._latest_q = q
        self._latest_stamp = stamp_seconds(message.header.stamp)
        self._pose_arm(self.live, q)
        if not self._sliders_synced:
            self._sync_sliders()

    def _pose_arm(self, frames: dict, q: Sequence[float]) -> None:
        for link, T in self.scene.link_poses(q).items():   # the root '/' stays put
            frame = frames[link]
            frame.position = T[:3, 3]
            frame.wxyz = matrix_to_wxyz(T[:3, :3])

    def _draw_pose(self, message) -> None:
        p, o = message.pose.position, message.pose.orientation
        self.tool.position = (p.x, p.y, p.z)
        self.tool.wxyz = (o.w, o.x, o.y, o.z)
        self.tool.visible = True
        text = f'{TOOL_FRAME} ({p.x:+.3f}, {p.y:+.3f}, {p.z:+.3f}) m'
        if text != self._pose_text:
            self._pose_text = text
            self.tool_label.text = text

    def _draw_answer(self, answer: IKAnswer) -> None:
        with self._lock:
            if not answer.waiting:
                self._ik_times = (self._ik_times + [answer.seconds])[-IK_TIMES_KEPT:]
            current = answer.request.serial == self._serial
            if current:
                self._answer = answer
        if not current:
            return                      # an older target's answer: the newer one is coming
        if answer.ok:
            self._pose_arm(self.ghost, self._scene_order(answer.positions))
            self.ghost['/'].visible = True
            self.target_label.visible = False
            joints = ', '.join(f'{v:+.3f}' for v in answer.positions)
            self.ik_status.content = (f'**reachable** {_point(answer.request.target)}: '
                                      f'q = ({joints}) rad')
            self._enable_move()
        elif answer.waiting:
            self.ghost['/'].visible = False
            self.target_label.text = f'waiting for {SOLVE_IK_SERVICE}'
            self.target_label.visible = True
            self.ik_status.content = (f'IK: **waiting** for {SOLVE_IK_SERVICE} '
                                      f'{_point(answer.request.target)}: {answer.message}')
            self.move.disabled = True
        else:
            self.ghost['/'].visible = False
            self.target_label.text = answer.reason()
            self.target_label.visible = True
            self.ik_status.content = (f'**not reachable** {_point(answer.request.target)}: '
                                      f'{answer.reason()}')
            self.move.disabled = True

    def _enable_move(self) -> None:
        """Enable Move when the target is reachable and move_to is there."""
        with self._lock:
            reachable = self._answer is not None and self._answer.ok
        disabled = not (reachable and self.ros.move_ready)
        if self.move.disabled != disabled:
            self.move.disabled = disabled

    def _draw_trajectory(self, message) -> None:
        """Draw the tool's path of a trajectory sent to the controller, from where the arm is."""
        q_now = None if self._latest_q is None else select_positions(
            self.scene.joint_names, self._latest_q, self.arm.joint_names)
        now = self._latest_stamp if self._latest_stamp is not None else 0.0
        try:
            path = planned_path(
                self.arm, message.joint_names, stamp_seconds(message.header.stamp),
                [stamp_seconds(p.time_from_start) for p in message.points],
                [p.positions for p in message.points], q_now, now)
        except PathError as error:
            self._path_note = f'{TRAJECTORY_TOPIC} not drawn: {error}'
            self.path_status.content = self._path_note
            self._hide_path()
            return
        self._path, self._path_note = path, ''
        self.path_status.content = path.describe(now)
        if not path.length > 0.0:       # a trajectory to where the tool is: nothing to draw
            if self.path is not None:
                self.path.visible = False
            return
        segments = path.segments().astype(np.float32)
        if self.path is None:
            self.path = self.server.scene.add_line_segments(
                '/path', segments, PATH_COLOUR, thickness=PATH_THICKNESS_PX,
                thickness_units='screen')
        else:
            self.path.points = segments
            self.path.visible = True

    def _hide_path(self) -> None:
        if self._path is not None:
            self.path_status.content = self._path.describe(self._path.end)
        self._path = None
        if self.path is not None:
            self.path.visible = False

    def _draw_move(self, report: MoveReport) -> None:
        self.move_status.content = report.describe()
        if report.phase == 'ended':
            self._sliders_synced = False         # to the arm where it stopped, at rest

    def _scene_order(self, positions: Sequence[float]) -> np.ndarray:
        """Arm-order joint values [rad] in the scene's joint order."""
        return select_positions(self.arm.joint_names, positions, self.scene.joint_names)

    def _draw_estimates(self, message) -> None:
        fields = ('joint_name', 'inertia', 'damping', 'gravity_cos', 'gravity_sin', 'r2',
                  'samples')
        rows = [{f: getattr(joint, f) for f in fields} for joint in message.joints]
        self.estimates.content = estimates_table(message.method, rows)

    def _draw_torque(self, message) -> None:
        """One plot per joint of measured and predicted torque [N m] against time [s]."""
        series = torque_series(message)
        if series is None:
            return
        times, columns = series
        self.torque_note.content = (f'{message.model} model, {len(times)} samples over '
                                    f'{times[-1] - times[0]:.1f} s')
        for joint, (measured, predicted) in columns.items():
            data = (times - times[0], measured, predicted)
            plot = self.torque_plots.get(joint)
            if plot is None:
                with self.torque_folder:
                    self.torque_plots[joint] = self.server.gui.add_uplot(
                        data, (uplot.Series(label='t [s]'),
                               uplot.Series(label=f'{joint} measured', stroke='#1f77b4',
                                            width=1),
                               uplot.Series(label='predicted', stroke='#d62728', width=1)),
                        title=f'{joint} [N m]', aspect=2.5)
            else:
                plot.data = data

    def _draw_staleness(self, stale: bool) -> None:
        self._stale_drawn = stale
        colour = STALE_COLOUR if stale else LIVE_COLOUR
        for shape in self._shapes_of['/arm']:
            shape.color = colour
        self.stale_label.visible = stale

    def _draw_status(self, now: float) -> None:
        ros = self.ros
        ik = self.ik_median_ms()
        lines = [ros.joint_freshness.describe(now), ros.pose_freshness.describe(now),
                 f'display: {self.ticker.fps:.1f} fps from new joint states',
                 'IK: ' + (f'{ik:.2f} ms per call (median)' if ik is not None else 'no call yet'),
                 _readiness(SOLVE_IK_SERVICE, ros.ik_ready, 'ik_node'),
                 _readiness(MOVE_TO_ACTION, ros.move_ready, 'motion_node')]
        ready = (ros.ik_ready, ros.move_ready)
        if ready != self._ready_drawn:
            self._ready_drawn = ready
            self._enable_move()
        if self._path is not None and self._latest_stamp is not None:
            self.path_status.content = self._path.describe(self._latest_stamp)
        if self._joint_problem:
            lines.append(self._joint_problem)
        text = '  \n'.join(lines) + self._description_note
        if text != self.status.content:
            self.status.content = text

    # --- the controls (viser's threads) -------------------------------------------------------

    def _on_gizmo(self, event) -> None:
        # Only a user's drag (start, updates, end) moves the target: a page also reports the
        # gizmo's pose when the server moved it, possibly late, from before a typed value.
        with self._lock:
            if event.phase == 'start':
                self._dragging.add(event.client_id)
            elif event.client_id not in self._dragging:
                return
            elif event.phase == 'end':
                self._dragging.discard(event.client_id)
        x, y, z = (float(v) for v in event.target.position)
        # Server-side assignments: the fields' callbacks see client None and do not move the
        # gizmo back.
        self.x.value, self.y.value, self.z.value = round(x, 4), round(y, 4), round(z, 4)
        self._request_ik()
        if event.phase == 'end' and self.on_release.value:
            self._send_move()

    def _on_target_field(self, event) -> None:
        if event.client is None:
            return                      # set by the gizmo's callback, which asks itself
        self.gizmo.position = (self.x.value, self.y.value, self.z.value)
        self._request_ik()

    def _request_ik(self) -> None:
        values = (self.x.value, self.y.value, self.z.value, self.pitch.value, self.roll.value)
        with self._lock:
            self._serial += 1
            serial = self._serial
            self._answer = None
        self.move.disabled = True
        if not all(math.isfinite(float(v)) for v in values):
            self.ik_status.content = '**not reachable**: the target must be finite numbers'
            return
        self.ik_status.content = f'IK: asking for {_point(values[:3])}...'
        seed = None if self._latest_q is None else tuple(
            select_positions(self.scene.joint_names, self._latest_q, self.arm.joint_names))
        self.ros.request_ik(IKRequest((float(values[0]), float(values[1]), float(values[2])),
                                      float(values[3]), float(values[4]), seed, serial))

    def _on_move(self, _event) -> None:
        with self._lock:
            answer = self._answer
        if answer is None or not answer.ok:
            self.move_status.content = ('**nothing moved**: ' + (answer.reason() if answer else
                                        'no solution for this target yet'))
            return
        self._send_move()

    def _send_move(self) -> None:
        """Send the target as a move_to goal (motion_node plans it and says why not)."""
        values = (self.x.value, self.y.value, self.z.value, self.pitch.value, self.roll.value,
                  self.velocity_scaling.value)
        if not all(math.isfinite(float(v)) for v in values):
            self.move_status.content = '**nothing moved**: the target must be finite numbers'
            return
        x, y, z, pitch, roll, scaling = (float(v) for v in values)
        scaling = min(1.0, max(VELOCITY_SCALING_MIN, scaling))
        with self._lock:
            serial = self._serial
        self.ros.move_to(MoveRequest((x, y, z), pitch, roll, self.motion.value, scaling, serial))

    def _on_joint_slider(self, event) -> None:
        if event.client is None:
            return                      # set by the page itself, not by a user
        self.ros.command([float(s.value) for s in self.sliders])

    def _sync_sliders(self) -> None:
        if self._latest_q is None:
            return
        self._sliders_synced = True
        self._set_sliders(select_positions(self.scene.joint_names, self._latest_q,
                                           self.arm.joint_names))

    def _set_sliders(self, positions: Sequence[float]) -> None:
        for slider, value in zip(self.sliders, positions):
            slider.value = round(float(value), 2)


def _readiness(name: str, ready: bool, node: str) -> str:
    """Say whether a service or action is there, and what to start when not."""
    return f'{name}: ready' if ready else f'{name}: **waiting** for it (is {node} running?)'


def _point(values: Sequence[float]) -> str:
    """Write a target as the page does: (x, y, z) in metres, to the millimetre."""
    return '(' + ', '.join(f'{float(v):.3f}' for v in values) + ') m'
