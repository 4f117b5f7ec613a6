"""
The browser view in a real browser (headless Chromium driven over its DevTools protocol).

`make test` runs these through test/test_browser.py (this file's name does not start with
test_, so the suite does not collect it itself): in a network namespace whose only interface
is lo, with everything they start. With every flag and its resolver rules, Chromium still
makes its IPv6 reachability probe (a UDP connect() to 2001:4860:4860::8888); on the host the
kernel then sent one IPv6 neighbour solicitation out of eth0, in the namespace there is no
interface to send it by. By hand, as root: `python -m pytest test/test_browser.py`, or these
alone in such a namespace: `unshare --net --kill-child sh -c 'ip link set lo up && python -m
pytest test/browser_view.py'`.
"""

import base64
import io
import json
import pathlib
import re
import shutil
import signal
import tempfile
import time
import urllib.request

from arm_kinematics.core.joint_state import select_positions
from arm_kinematics.core.kinematics import fk_position
from arm_kinematics.core.urdf import arm_urdf
from arm_kinematics.ros.child import Child, STOP_TIMEOUT_S
from arm_kinematics.ros.common import COMMAND_QOS
from arm_kinematics.ros.session import RosSession
from arm_kinematics.view.app import PATH_COLOUR
from arm_kinematics.view.ros_side import LATEST_QOS
from arm_kinematics.view.scene import ArmScene, DEFAULT_CAMERA, project
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from ros_harness import DEADLINE_S, REPO
from std_msgs.msg import Float64MultiArray
from test_view import ARM, CLI, PAGE_SIZE, wait_for_url
from trajectory_msgs.msg import JointTrajectory

# Real nodes over DDS, a browser: long-running (make test-fast skips them).
pytestmark = [pytest.mark.ros, pytest.mark.slow]

SCREENSHOT = REPO / 'log' / 'test_view.png'
PATH_SCREENSHOT = REPO / 'log' / 'test_view_path.png'        # the planned path, mid-move
# Chromium renders WebGL in software and stays on loopback: no background requests, no
# component updates, its Google services off, and every host name but 127.0.0.1 unresolvable
# (what it still asks for fails inside the browser: no DNS query, no connection). Left: its
# IPv6 reachability probe, a UDP connect(), which fails in test_browser.py's namespace.
CHROMIUM_FLAGS = (
    '--headless=new', '--no-sandbox', '--disable-background-networking',
    '--disable-component-update', '--enable-unsafe-swiftshader', '--use-angle=swiftshader',
    '--no-first-run', '--no-default-browser-check', '--disable-sync', '--disable-extensions',
    '--disable-default-apps', '--disable-domain-reliability', '--no-pings',
    '--disable-client-side-phishing-detection',
    '--disable-features=AutofillServerCommunication,OptimizationGuideModelDownloading,'
    'OptimizationHintsFetching,OptimizationHints,NetworkTimeServiceQuerying,MediaRouter,'
    'Translate',
    '--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1',
    f'--window-size={PAGE_SIZE[0]},{PAGE_SIZE[1]}')
# What counts as drawn by the live arm: its orange, lit or shaded.
BACKGROUND = np.array((255, 255, 255))
# Two poses far apart on the page (base yaw to either side, the arm stretched forward).
POSE_A = (1.1, -0.3, 0.5, 0.3, 0.0)
POSE_B = (-1.0, 0.2, 0.3, 0.6, 0.0)
REACHABLE = (0.22, -0.12, 0.08)
# A target across the page from POSE_A's tool point (some 300 px away, the base turning 2 rad),
# and the velocity scaling that makes the move there take long enough (seconds) to be seen.
ACROSS = (0.20, -0.25, 0.10)
SLOW_SCALING = 0.1
UNREACHABLE = (0.9, 0.0, 0.1)
ARRIVED_M = 1e-3


# --- the running system -------------------------------------------------------------------------

class DevTools:
    """One page of a Chromium, driven through the DevTools protocol (a websocket)."""

    def __init__(self, websocket_url: str) -> None:
        from websockets.sync.client import connect

        self.socket = connect(websocket_url, max_size=None, open_timeout=DEADLINE_S)
        self.serial = 0

    def call(self, method: str, **params):
        self.serial += 1
        self.socket.send(json.dumps({'id': self.serial, 'method': method, 'params': params}))
        while True:                                  # events arrive in between: skipped
            message = json.loads(self.socket.recv(timeout=3 * DEADLINE_S))
            if message.get('id') == self.serial:
                if 'error' in message:
                    raise RuntimeError(f'{method}: {message["error"]}')
                return message['result']

    def evaluate(self, expression: str):
        result = self.call('Runtime.evaluate', expression=expression, returnByValue=True)
        if 'exceptionDetails' in result:
            raise RuntimeError(f'{expression}: {result["exceptionDetails"]}')
        return result['result'].get('value')

    def text(self) -> str:
        return self.evaluate('document.body ? document.body.innerText : ""')

    def click(self, x: float, y: float) -> None:
        for kind in ('mousePressed', 'mouseReleased'):
            self.call('Input.dispatchMouseEvent', type=kind, x=x, y=y, button='left',
                      clickCount=1)

    def centre_of(self, script: str) -> tuple[float, float]:
        """Centre [px] of the element ``script`` (an expression) evaluates to."""
        rect = self.evaluate(f'(() => {{ const r = ({script}).getBoundingClientRect(); '
                             'return [r.x, r.y, r.width, r.height]; })()')
        return rect[0] + rect[2] / 2, rect[1] + rect[3] / 2

    def type_into(self, label: str, text: str) -> None:
        """Click the input labelled ``label``, select what it holds, type ``text``, Enter."""
        element = (f'document.getElementById([...document.querySelectorAll("label")]'
                   f'.find(l => l.textContent === {json.dumps(label)}).htmlFor)')
        self.click(*self.centre_of(element))
        self.call('Input.dispatchKeyEvent', type='keyDown', key='a', code='KeyA',
                  modifiers=2, windowsVirtualKeyCode=65, commands=['selectAll'])
        self.call('Input.dispatchKeyEvent', type='keyUp', key='a', code='KeyA', modifiers=2,
                  windowsVirtualKeyCode=65)
        self.call('Input.insertText', text=text)
        for kind in ('keyDown', 'keyUp'):
            self.call('Input.dispatchKeyEvent', type=kind, key='Enter', code='Enter',
                      windowsVirtualKeyCode=13)
        assert self.evaluate(f'{element}.value') == text

    def button(self, label: str) -> str:
        return (f'[...document.querySelectorAll("button")]'
                f'.find(b => b.textContent === {json.dumps(label)})')

    def screenshot(self) -> np.ndarray:
        from PIL import Image

        data = base64.b64decode(self.call('Page.captureScreenshot', format='png')['data'])
        return np.asarray(Image.open(io.BytesIO(data)).convert('RGB'))

    def close(self) -> None:
        self.socket.close()


def chromium_executable() -> str:
    path = shutil.which('chromium') or shutil.which('chromium-browser')
    if path is None:
        pytest.fail('the browser tests need Chromium: install Debian\'s package "chromium" '
                    '(apt-get install chromium; .ci/run and tools/bootstrap.sh do when root)',
                    pytrace=False)
    return path


class System:
    """The nodes, the view, a browser on its page, and a probe session."""

    def __init__(self, children: list, profile: pathlib.Path) -> None:
        self.children = children
        self.ros = RosSession('test_view_probe')
        self.pose: list = []
        self.commands: list = []
        self.trajectories: list = []
        self.ros.node.create_subscription(PoseStamped, 'ee_pose', self._on_pose, LATEST_QOS)
        self.ros.node.create_subscription(Float64MultiArray,
                                          'forward_position_controller/commands',
                                          self.commands.append, COMMAND_QOS)
        self.ros.node.create_subscription(JointTrajectory,
                                          'joint_trajectory_controller/joint_trajectory',
                                          self.trajectories.append, COMMAND_QOS)
        self.publisher = self.ros.node.create_publisher(
            Float64MultiArray, 'forward_position_controller/commands', COMMAND_QOS)
        for executable in ('mock_hardware', 'fk_node', 'ik_node', 'motion_node'):
            children.append(Child.node(executable))
        self.view = Child([CLI, 'view', '--port', '0'])
        children.append(self.view)
        # Chromium starts beside the view and the nodes (on about:blank until the view serves).
        self.browser = Child([chromium_executable(), *CHROMIUM_FLAGS, '--remote-debugging-port=0',
                              f'--user-data-dir={profile}', 'about:blank'], label='chromium')
        children.append(self.browser)
        self.url = wait_for_url(self.view)
        self.page = DevTools(self._page_websocket(profile))
        self.page.call('Emulation.setDeviceMetricsOverride', width=PAGE_SIZE[0],
                       height=PAGE_SIZE[1], deviceScaleFactor=1, mobile=False)
        self.page.call('Page.navigate', url=self.url)
        assert self.wait_for_text('joint_states: live', 6 * DEADLINE_S), self.page.text()
        assert self.wait_for_text('move_to: ready', 6 * DEADLINE_S), self.page.text()
        self._dismiss_notifications()

    def _page_websocket(self, profile: pathlib.Path) -> str:
        active = profile / 'DevToolsActivePort'
        deadline = time.monotonic() + 3 * DEADLINE_S
        while not active.exists() or not active.read_text().strip():
            self.browser.check_alive()
            assert time.monotonic() < deadline, 'Chromium wrote no DevToolsActivePort'
            time.sleep(0.1)
        port = active.read_text().split()[0]
        with urllib.request.urlopen(f'http://127.0.0.1:{port}/json/list') as answer:
            pages = [t for t in json.load(answer) if t['type'] == 'page']
        return pages[0]['webSocketDebuggerUrl']

    def _dismiss_notifications(self) -> None:
        # Chromium without a GPU: viser says so in a notification over the scene; close it.
        close = ('[...document.querySelectorAll(".mantine-Notification-root")]'
                 '.map(n => n.querySelector("button")).filter(b => b)[0]')
        if self.page.evaluate(f'!!({close})'):
            self.page.click(*self.page.centre_of(close))

    def _on_pose(self, message: PoseStamped) -> None:
        self.pose[:] = [message]

    def tool_position(self) -> np.ndarray:
        p = self.pose[0].pose.position
        return np.array((p.x, p.y, p.z))

    def wait_for_text(self, text: str, timeout: float = DEADLINE_S) -> bool:
        return self.ros.spin_until(lambda: text in self.page.text(), timeout)

    def set_target(self, xyz) -> str:
        """
        Type x, y, z into the page's fields; returns the target as the page writes it.

        Each value is typed once the page shows the one before in its IK line (the server
        has it): viser's number fields send a value a moment after typing, and moving on at
        once loses it.
        """
        for index, (axis, value) in enumerate(zip('xyz', xyz)):
            self.page.type_into(f'{axis} [m]', f'{value:g}')
            assert self.ros.spin_until(lambda: self.target_shown()[index] == round(value, 3)), \
                f'the page did not take {axis} = {value}: {self.page.text()}'
        return '(' + ', '.join(f'{v:.3f}' for v in xyz) + ') m'

    def target_shown(self) -> tuple:
        """Return the target (x, y, z) [m] in the page's IK line (Nones before it shows one)."""
        found = re.search(r'(?:asking for|reachable) \((-?[0-9.]+), (-?[0-9.]+), (-?[0-9.]+)\) m',
                          self.page.text())
        return tuple(float(v) for v in found.groups()) if found else (None,) * 3

    def command(self, q) -> None:
        """Command the mock to ``q`` and wait until /ee_pose says it is there."""
        self.ros.wait_for_subscribers(self.publisher)
        self.publisher.publish(Float64MultiArray(data=[float(v) for v in q]))
        target = fk_position(q, ARM)
        assert self.ros.spin_until(lambda: self.pose and np.linalg.norm(
            self.tool_position() - target) < 1e-4, 3 * DEADLINE_S), 'the mock did not arrive'

    def canvas(self) -> tuple[float, float, float, float]:
        return tuple(self.page.evaluate(
            '(() => { const c = [...document.querySelectorAll("canvas")]'
            '.sort((a, b) => b.width * b.height - a.width * a.height)[0]; '
            'const r = c.getBoundingClientRect(); return [r.x, r.y, r.width, r.height]; })()'))

    def page_pixels(self, points) -> np.ndarray:
        """Where points (N, 3) [m] in base_link project on the page [px], (N, 2)."""
        x, y, width, height = self.canvas()
        pixels, _ = project(DEFAULT_CAMERA, points, width, height)
        return pixels + (x, y)

    def arm_pixels(self, q) -> np.ndarray:
        """Where the live arm's shapes project on the page [px], (N, 2)."""
        x, y, width, height = self.canvas()
        scene = ArmScene.from_urdf(arm_urdf(ARM))
        pixels, _ = project(DEFAULT_CAMERA, scene.shape_centres(q), width, height)
        return pixels + (x, y)

    def close(self) -> None:
        self.page.close()
        self.ros.close()


@pytest.fixture(scope='module')
def system():
    children: list = []
    with tempfile.TemporaryDirectory(prefix='test_view_chromium_') as profile:
        running = None
        try:
            running = System(children, pathlib.Path(profile))
            yield running
        finally:
            if running is not None:
                running.close()
            for child in children:          # each its SIGINT at once, then one wait each
                if child.alive():
                    child.process.send_signal(signal.SIGINT)
            for child in reversed(children):
                child.wait(STOP_TIMEOUT_S)
                child.close()           # SIGKILL if it is still running


def is_arm(image: np.ndarray, pixel, radius: int = 3) -> bool:
    """Return True when the neighbourhood of ``pixel`` holds the live arm's orange."""
    x, y = (int(round(v)) for v in pixel)
    patch = image[max(0, y - radius):y + radius + 1, max(0, x - radius):x + radius + 1]
    r, g, b = (patch[..., i].astype(float) for i in range(3))
    # Orange, lit or in shade: green about half of red, little blue (the tool's and the
    # gizmo's red axes have no green, the ghost's green over orange has as much as red).
    return bool(((r > 150) & (g > 0.3 * r) & (g < 0.85 * r) & (b < 0.55 * r)).any())


def assert_arm_at(image: np.ndarray, pixels: np.ndarray, what: str) -> None:
    """Assert the live arm is drawn at every pixel; if not, keep the picture, marked, in log/."""
    missing = [p for p in pixels if not is_arm(image, p)]
    if missing:
        from PIL import Image, ImageDraw

        picture = Image.fromarray(image)
        draw = ImageDraw.Draw(picture)
        for x, y in pixels:
            draw.rectangle((x - 4, y - 4, x + 4, y + 4), outline=(0, 0, 255))
        path = REPO / 'log' / f'test_view_failed_{what}.png'
        path.parent.mkdir(parents=True, exist_ok=True)
        picture.save(path)
        raise AssertionError(f'{what}: the arm is not drawn at {np.round(missing)} px '
                             f'(picture: {path.relative_to(REPO)})')


def trajectory_end(message: JointTrajectory) -> np.ndarray:
    """Return the last point's joint positions (5,) [rad] in the arm's order."""
    return select_positions(message.joint_names, message.points[-1].positions, ARM.joint_names)


def trajectory_tool_points(message: JointTrajectory) -> np.ndarray:
    """Return the tool positions (N, 3) [m] of a trajectory's points (FK, this test's)."""
    return np.array([fk_position(select_positions(message.joint_names, p.positions,
                                                  ARM.joint_names), ARM)
                     for p in message.points])


# The share of the path's pixels that must show it (the arm passes over some of them), and
# that may look blue once it is gone (the gizmo's and the tool frame's blue axes).
PATH_SHARE = 0.6
PATH_GONE_SHARE = 0.15


def path_share(image: np.ndarray, pixels, radius: int = 3) -> float:
    """Return the share of ``pixels`` near which the path's blue is drawn."""
    def blue(pixel) -> bool:
        x, y = (int(round(v)) for v in pixel)
        patch = image[max(0, y - radius):y + radius + 1,
                      max(0, x - radius):x + radius + 1].astype(float)
        r, g, b = patch[..., 0], patch[..., 1], patch[..., 2]
        # PATH_COLOUR, lit or not: much more blue than red, more than green.
        return bool(((b > 120) & (r < 0.5 * b) & (g < 0.8 * b)).any())
    assert PATH_COLOUR[2] > 2 * PATH_COLOUR[0] and PATH_COLOUR[2] > 1.25 * PATH_COLOUR[1]
    return sum(blue(p) for p in pixels) / len(pixels)


def changed_near(before: np.ndarray, after: np.ndarray, pixel, radius: int = 6) -> bool:
    x, y = (int(round(v)) for v in pixel)
    window = (slice(max(0, y - radius), y + radius + 1), slice(max(0, x - radius), x + radius + 1))
    return bool((np.abs(before[window].astype(int) - after[window].astype(int)).sum(-1)
                 > 60).any())


def wait_for_picture(system: System, check, timeout: float = 2 * DEADLINE_S) -> np.ndarray:
    """Screenshots until ``check(image)`` holds (the page draws a frame or two late)."""
    deadline = time.monotonic() + timeout
    while True:
        image = system.page.screenshot()
        if check(image) or time.monotonic() > deadline:
            return image
        system.ros.spin_for(0.2)


def test_the_arm_is_drawn_where_its_links_project(system):
    system.command(POSE_A)
    pixels = system.arm_pixels(POSE_A)
    image = wait_for_picture(system, lambda im: all(is_arm(im, p) for p in pixels))
    assert_arm_at(image, pixels, 'pose_a')
    corner = image[PAGE_SIZE[1] - 40:PAGE_SIZE[1] - 10, 10:40].reshape(-1, 3)
    assert (corner == BACKGROUND).all(), 'the background is not plain'


def test_commanding_a_new_pose_changes_the_picture_where_the_arm_moved(system):
    system.command(POSE_A)
    before = wait_for_picture(system, lambda im: all(
        is_arm(im, p) for p in system.arm_pixels(POSE_A)))
    system.command(POSE_B)
    now_at = system.arm_pixels(POSE_B)
    after = wait_for_picture(system, lambda im: all(is_arm(im, p) for p in now_at))
    left = system.arm_pixels(POSE_A)
    assert_arm_at(after, now_at, 'pose_b')
    assert all(changed_near(before, after, p) for p in now_at)
    moved_away = [changed_near(before, after, p) for p in left]
    assert sum(moved_away) >= len(left) - 1, 'the picture did not change where the arm was'


def test_a_target_set_on_the_page_and_move_bring_the_mock_there(system, capsys):
    system.command(POSE_A)
    target = system.set_target(REACHABLE)
    assert system.wait_for_text(f'reachable {target}'), system.page.text()
    move = system.page.button('Move')
    assert system.ros.spin_until(lambda: not system.page.evaluate(f'{move}.disabled'))
    sent = len(system.commands), len(system.trajectories)
    system.page.click(*system.page.centre_of(move))
    assert system.ros.spin_until(lambda: system.pose and np.linalg.norm(
        system.tool_position() - REACHABLE) < ARRIVED_M, 3 * DEADLINE_S), \
        f'the mock is at {system.tool_position()}, not at {REACHABLE}'
    # One move_to goal, planned by motion_node: one trajectory, no position step.
    assert (len(system.commands), len(system.trajectories)) == (sent[0], sent[1] + 1)
    assert system.wait_for_text(': reached, position error'), system.page.text()
    SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
    image = wait_for_picture(system, lambda im: True)
    from PIL import Image

    Image.fromarray(image).save(SCREENSHOT)
    ik = re.search(r'IK: ([0-9.]+) ms per call', system.page.text())
    with capsys.disabled():
        print(f'\n  view: IK from the page {ik.group(1) if ik else "?"} ms per call (median); '
              f'screenshot {SCREENSHOT.relative_to(REPO)}')


def test_the_planned_path_is_drawn_while_the_arm_moves_and_goes_once_it_is_done(system):
    system.command(POSE_A)
    system.page.type_into('velocity scaling', f'{SLOW_SCALING:g}')
    target = system.set_target(ACROSS)
    assert system.wait_for_text(f'reachable {target}'), system.page.text()
    move = system.page.button('Move')
    assert system.ros.spin_until(lambda: not system.page.evaluate(f'{move}.disabled'))
    sent = len(system.trajectories)
    system.page.click(*system.page.centre_of(move))
    assert system.ros.spin_until(lambda: len(system.trajectories) > sent, DEADLINE_S)
    # The middle of the tool's path (its ends are under the arm and the gizmo), on the page.
    points = trajectory_tool_points(system.trajectories[-1])
    middle = points[int(0.25 * len(points)):int(0.75 * len(points)):max(1, len(points) // 20)]
    pixels = system.page_pixels(middle)
    drawn = wait_for_picture(system, lambda im: path_share(im, pixels) >= PATH_SHARE)
    moving = system.tool_position()
    assert path_share(drawn, pixels) >= PATH_SHARE, \
        f'the path is drawn at {path_share(drawn, pixels):.0%} of its pixels'
    assert np.linalg.norm(moving - ACROSS) > ARRIVED_M, 'the arm arrived before the path showed'
    assert 'planned path:' in system.page.text()
    from PIL import Image

    Image.fromarray(drawn).save(PATH_SCREENSHOT)
    assert system.ros.spin_until(lambda: np.linalg.norm(
        system.tool_position() - ACROSS) < ARRIVED_M, 6 * DEADLINE_S), system.page.text()
    gone = wait_for_picture(system, lambda im: path_share(im, pixels) <= PATH_GONE_SHARE)
    assert path_share(gone, pixels) <= PATH_GONE_SHARE, 'the path is still drawn after the move'
    assert system.wait_for_text('done'), system.page.text()
    system.page.type_into('velocity scaling', '1')


def test_an_unreachable_target_shows_the_reason_and_commands_nothing(system):
    target = system.set_target(UNREACHABLE)
    assert system.wait_for_text(f'not reachable {target}: OUT_OF_REACH'), system.page.text()
    move = system.page.button('Move')
    assert system.page.evaluate(f'{move}.disabled')
    sent = len(system.trajectories)
    system.page.click(*system.page.centre_of(move))
    # Then a reachable target and Move: the view's one publisher sends in order, so once this
    # command is in, one for the unreachable target would be in too.
    target = system.set_target(REACHABLE)
    assert system.wait_for_text(f'reachable {target}'), system.page.text()
    assert system.ros.spin_until(lambda: not system.page.evaluate(f'{move}.disabled'))
    system.page.click(*system.page.centre_of(move))
    assert system.ros.spin_until(lambda: len(system.trajectories) > sent, 3 * DEADLINE_S)
    assert system.ros.spin_until(lambda: system.pose and np.linalg.norm(
        system.tool_position() - REACHABLE) < ARRIVED_M, 3 * DEADLINE_S)
    assert len(system.trajectories) == sent + 1, 'a motion was sent for an unreachable target'
    np.testing.assert_allclose(fk_position(trajectory_end(system.trajectories[-1]), ARM),
                               REACHABLE, atol=1e-6)


def test_joint_states_that_stop_are_shown_as_stale(system):
    # Last in this module: it stops the mock.
    mock = system.children[0]
    assert mock.label == 'mock_hardware'
    assert mock.stop() == 0, mock.stderr()
    assert system.wait_for_text('joint_states: STALE', 3 * DEADLINE_S), system.page.text()
    image = system.page.screenshot()
    pixels = system.arm_pixels(POSE_A)
    assert not any(is_arm(image, p) for p in pixels), 'a stale arm is still drawn as live'
