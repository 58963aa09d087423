"""The web dashboard in a real browser: headless Chromium (Debian's, installed by
``scripts/setup --browser``) driven by Selenium against the launcher's ``--dashboard`` on two
simulated robots. Checks the robots' markers in a screenshot (pixel colours at the canvas positions of
their true poses), sends a robot to a clicked cell (its ground truth gets there), cancels a second
goal (the robot stops short of it), and the layout on a phone-sized window.

The screenshots stay in ``$OMNIFLEET_ARTIFACTS`` (default ``<workspace>/log/test_dashboard/``).
"""
from __future__ import annotations

import io
import math
import os
import shutil
import socket
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import pytest

from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = '/usr/bin/chromium'
CHROMEDRIVER = '/usr/bin/chromedriver'
BROWSER_FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
                 '--disable-background-networking', '--disable-component-update', '--disable-sync',
                 '--disable-dev-shm-usage', '--hide-scrollbars']
ROBOTS = ('robot1', 'robot2')


def artifacts_dir() -> Path:
    path = Path(os.environ.get('OMNIFLEET_ARTIFACTS', ROOT / 'log' / 'test_dashboard'))
    path.mkdir(parents=True, exist_ok=True)
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def wait_until(predicate, timeout_s: float, what: str, period_s: float = 0.1, detail=None):
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f'{what}: not within {timeout_s} s' +
                               (f' ({detail()})' if detail else ''))
        time.sleep(period_s)


class TruthWatcher:
    """The robots' ground truth (map frame) from /<robot>/ground_truth, spun in a thread."""

    def __init__(self, domain_id: int, robots):
        import rclpy
        from nav_msgs.msg import Odometry
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from omnifleet_ros.conversions import odometry_to_pose
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('test_dashboard_truth', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.poses: dict = {}
        self._lock = threading.Lock()
        for name in robots:
            def on_truth(msg, name=name):
                with self._lock:
                    self.poses[name] = (time.monotonic(), odometry_to_pose(msg))
            self.node.create_subscription(Odometry, f'/{name}/ground_truth', on_truth, 10)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def pair_publisher(self, name: str):
        from nav_msgs.msg import Odometry
        return self.node.create_publisher(Odometry, f'/{name}/odom', 10)

    def publish_pose(self, publisher, x: float, y: float) -> None:
        from nav_msgs.msg import Odometry
        msg = Odometry()
        msg.header.frame_id = 'map'
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
        msg.pose.pose.orientation.w = 1.0
        publisher.publish(msg)

    def pose(self, name: str):
        with self._lock:
            entry = self.poses.get(name)
        if entry is None or time.monotonic() - entry[0] > 1.0:
            return None
        return entry[1]

    def close(self) -> None:
        import rclpy
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def start_browser(profile_dir: str):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in BROWSER_FLAGS + [f'--user-data-dir={profile_dir}', '--window-size=1100,850']:
        options.add_argument(flag)
    options.page_load_strategy = 'eager'      # the page's own script waits for the live state
    driver = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))
    driver.set_page_load_timeout(90)
    driver.set_script_timeout(30)
    return driver


def open_page(driver, url: str, attempts: int = 2) -> None:
    """Load the page; once more if the renderer was too slow the first time (a loaded machine)."""
    from selenium.common.exceptions import TimeoutException
    for attempt in range(attempts):
        try:
            driver.get(url)
            return
        except TimeoutException:
            if attempt == attempts - 1:
                raise


def hex_rgb(colour: str) -> tuple[int, int, int]:
    return tuple(int(colour[i:i + 2], 16) for i in (1, 3, 5))


def patch_colour(image, x: float, y: float, half: int = 2) -> tuple[int, int, int]:
    """The per-channel median of a (2 half + 1)^2 pixel patch of the screenshot around (x, y)."""
    values = [image.getpixel((int(round(x)) + dx, int(round(y)) + dy))[:3]
              for dx in range(-half, half + 1) for dy in range(-half, half + 1)]
    return tuple(sorted(v[c] for v in values)[len(values) // 2] for c in range(3))


def colour_distance(a, b) -> int:
    return max(abs(int(p) - int(q)) for p, q in zip(a, b))


def page_state(driver) -> dict | None:
    return driver.execute_script('return window.omnifleetDashboard && window.omnifleetDashboard.state')


def screen_point(driver, x_m: float, y_m: float) -> tuple[float, float, float, float]:
    """(screenshot x, y [px], canvas-relative CSS x, y) of a map point, from the page's transform."""
    return tuple(driver.execute_script(
        'const d = window.omnifleetDashboard, c = document.getElementById("map");'
        'const [px, py] = d.worldToCanvas(arguments[0], arguments[1]);'
        'const r = c.getBoundingClientRect(), k = window.devicePixelRatio || 1;'
        'return [(r.left + px) * k, (r.top + py) * k, px, py];', x_m, y_m))


def click_map(driver, x_m: float, y_m: float) -> None:
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    canvas = driver.find_element(By.ID, 'map')
    _sx, _sy, px, py = screen_point(driver, x_m, y_m)
    size = canvas.size
    ActionChains(driver).move_to_element_with_offset(
        canvas, int(round(px - size['width'] / 2)), int(round(py - size['height'] / 2))).click().perform()


def message(driver) -> str:
    from selenium.webdriver.common.by import By
    return driver.find_element(By.ID, 'message').text


def free_cells(driver, avoid, cell_m: float) -> list[tuple[float, float]]:
    """Centres of the cells in the page's view that are free on its map (if any) and at least
    1.5 cells from each point of `avoid`."""
    page_map = driver.execute_script('return window.omnifleetDashboard.map')
    b = driver.execute_script('return window.omnifleetDashboard.bounds')
    gx, gy = page_map['origin'][:2] if page_map else (0.0, 0.0)
    out = []
    for col in range(math.floor((b['minX'] - gx) / cell_m), math.ceil((b['maxX'] - gx) / cell_m)):
        for row in range(math.floor((b['minY'] - gy) / cell_m), math.ceil((b['maxY'] - gy) / cell_m)):
            x, y = gx + (col + 0.5) * cell_m, gy + (row + 0.5) * cell_m
            if not (b['minX'] < x < b['maxX'] and b['minY'] < y < b['maxY']):
                continue
            if any(math.hypot(x - ax, y - ay) < 1.5 * cell_m for ax, ay in avoid):
                continue
            if page_map:
                ox, oy = page_map['origin'][:2]
                res, w, h = page_map['resolution'], page_map['width'], page_map['height']
                c, r = math.floor((x - ox) / res), math.floor((y - oy) / res)
                if not (0 <= c < w and 0 <= r < h) or page_map['cells'][r * w + c] != '.':
                    continue
            out.append((x, y))
    return out


def nearest_at(cells, origin, distance_m: float) -> tuple[float, float]:
    """The cell whose distance from `origin` is closest to `distance_m`."""
    return min(cells, key=lambda c: abs(math.hypot(c[0] - origin[0], c[1] - origin[1]) - distance_m))


@pytest.mark.timeout(900)
def test_dashboard_in_headless_chromium():
    t_start = time.monotonic()
    setup = subprocess.run([str(ROOT / 'scripts' / 'setup'), '--quiet', '--browser'], cwd=ROOT,
                           capture_output=True, text=True, timeout=600)
    assert setup.returncode == 0, setup.stderr[-3000:]
    assert shutil.which(CHROMIUM) and shutil.which(CHROMEDRIVER), 'chromium / chromedriver missing'
    from PIL import Image
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    out = artifacts_dir()
    domain = unique_domain_id()
    port = free_port()
    # No task dispatcher and no dock coordinator: the pair and the task queue below are the test's
    # own publications (two processes fewer to start and run).
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', str(len(ROBOTS)),
                                         '--no-tasks', '--no-docking', '--dashboard', str(port)),
                       ros_env(domain), 'launch')
    truth = driver = None
    profile = tempfile.mkdtemp(prefix='omnifleet-chromium-')
    try:
        launcher.wait_for_line(r'\[launch\] dashboard: http://localhost:\d+/', 150)
        launcher.wait_for_line(r'\[launch\] ready', 60)
        truth = TruthWatcher(domain, ROBOTS)
        wait_until(lambda: all(truth.pose(n) for n in ROBOTS), 30, 'ground truth of both robots')
        driver = start_browser(profile)
        open_page(driver, f'http://127.0.0.1:{port}/')
        state = wait_until(lambda: (s := page_state(driver)) and
                           sum(r['seen'] for r in s['robots']) == len(ROBOTS) and s,
                           30, 'both robots on the page')
        # The map too, when the fleet planner serves one; then a few more frames.
        wait_until(lambda: driver.execute_script(
            'const d = window.omnifleetDashboard;'
            'return !d.state.map_version || (d.map && d.map.version === d.state.map_version);'),
            30, 'the map on the page')
        time.sleep(1.0)
        state = page_state(driver)
        colours = {r['name']: r['colour'] for r in state['robots']}
        assert len(set(colours.values())) == len(ROBOTS), f'robots share a colour: {colours}'

        # 1. The markers in the screenshot, where the robots truly are.
        png = driver.get_screenshot_as_png()
        (out / 'dashboard.png').write_bytes(png)
        image = Image.open(io.BytesIO(png)).convert('RGB')
        for name in ROBOTS:
            pose = truth.pose(name)
            sx, sy, _, _ = screen_point(driver, pose.x, pose.y)
            seen = patch_colour(image, sx, sy)
            assert colour_distance(seen, hex_rgb(colours[name])) <= 40, (
                f'{name}: screenshot at ({sx:.0f}, {sy:.0f}) px is {seen}, expected its marker '
                f'{colours[name]} (true pose {pose.x:.3f}, {pose.y:.3f} m)')
            # The heading tick: white, from 0.45 to 1.0 of the radius along theta (screen y down).
            x0, y0, _, _ = screen_point(driver, 0.0, 0.0)
            x1, _, _, _ = screen_point(driver, 1.0, 0.0)
            radius = max(9.0, 0.12 * (x1 - x0))
            tx = sx + 0.75 * radius * math.cos(pose.theta)
            ty = sy - 0.75 * radius * math.sin(pose.theta)
            # (a 3 px line; the marker is drawn at the estimated pose, so look 3 px either side)
            across = [patch_colour(image, tx - k * math.sin(pose.theta), ty - k * math.cos(pose.theta),
                                   half=0) for k in range(-3, 4)]
            whitest = min(across, key=lambda c: colour_distance(c, (255, 255, 255)))
            assert colour_distance(whitest, (255, 255, 255)) <= 40, (
                f'{name}: no white heading tick at ({tx:.0f}, {ty:.0f}) px: {across}')
        # ... and not everywhere: half a metre beside robot1, away from robot2, the marker colour is gone.
        p1, p2 = truth.pose('robot1'), truth.pose('robot2')
        gap = max(1e-6, math.hypot(p1.x - p2.x, p1.y - p2.y))
        away = (p1.x + (p1.x - p2.x) / gap * 0.5, p1.y + (p1.y - p2.y) / gap * 0.5)
        ax, ay, _, _ = screen_point(driver, *away)
        assert colour_distance(patch_colour(image, ax, ay), hex_rgb(colours['robot1'])) > 60

        # 2. Click a free cell, choose robot1, send: its ground truth gets to the cell's centre.
        cell_m = driver.execute_script('const d = window.omnifleetDashboard;'
                                       'return d.map ? d.map.resolution : d.state.grid_cell_m;')
        cells = free_cells(driver, [(p1.x, p1.y), (p2.x, p2.y)], cell_m)
        assert len(cells) >= 2, f'fewer than 2 free cells in view: {cells}'
        goal = nearest_at(cells, (p1.x, p1.y), 1.0)
        click_map(driver, *goal)
        cell_text = driver.find_element(By.ID, 'cell').text
        assert f'({goal[0]:.2f}, {goal[1]:.2f})' in cell_text, cell_text
        Select(driver.find_element(By.ID, 'robot')).select_by_value('robot1')
        driver.find_element(By.ID, 'send').click()
        wait_until(lambda: 'robot1 ->' in message(driver) or 'rejected' in message(driver), 15,
                   'an answer to send')
        assert 'robot1 ->' in message(driver), message(driver)
        moved = wait_until(lambda: (p := truth.pose('robot1')) and
                           math.hypot(p.x - goal[0], p.y - goal[1]) < 0.05 and p, 90,
                           f'robot1 at the clicked cell {goal}')
        wait_until(lambda: (r := robot_row(page_state(driver), 'robot1')) and r['goal'] and
                   r['goal']['state'] == 'succeeded', 60, 'the page showing the goal succeeded',
                   detail=lambda: f'page shows {robot_row(page_state(driver), "robot1")}')
        png = driver.get_screenshot_as_png()
        (out / 'dashboard-arrived.png').write_bytes(png)

        # 3. A second goal, cancelled on the way: robot1 stops short of it.
        start = (moved.x, moved.y)
        far = nearest_at(free_cells(driver, [start, (p2.x, p2.y)], cell_m), start, 1.5)
        assert math.hypot(far[0] - start[0], far[1] - start[1]) > 0.7, far
        click_map(driver, *far)
        assert f'({far[0]:.2f}, {far[1]:.2f})' in driver.find_element(By.ID, 'cell').text
        driver.find_element(By.ID, 'send').click()
        wait_until(lambda: 'robot1 ->' in message(driver) and f'{far[0]:.2f}' in message(driver),
                   15, 'an answer to the second send')
        wait_until(lambda: (p := truth.pose('robot1')) and
                   math.hypot(p.x - start[0], p.y - start[1]) > 0.15, 60, 'robot1 on its way')
        driver.find_element(By.ID, 'cancel').click()
        wait_until(lambda: 'cancel accepted' in message(driver), 20, 'the cancel answer',
                   detail=lambda: f'page says {message(driver)!r}')
        # It comes to rest short of the goal (the fleet planner parks a cancelled robot at its
        # nearest own cell; a navigate server stops where it is) and stays there.
        closest, window = math.inf, []
        deadline = time.monotonic() + 30
        while True:
            p = truth.pose('robot1')
            closest = min(closest, math.hypot(p.x - far[0], p.y - far[1]))
            window = [(t, q) for t, q in window if time.monotonic() - t < 1.5] + [(time.monotonic(), p)]
            if window[-1][0] - window[0][0] > 1.4 and all(
                    math.hypot(q.x - p.x, q.y - p.y) < 0.01 for _, q in window):
                break
            assert time.monotonic() < deadline, f'robot1 still moving 30 s after cancel: {p}'
            time.sleep(0.1)
        assert closest > 0.1, f'robot1 got within {closest:.3f} m of the cancelled goal {far}'
        wait_until(lambda: (r := robot_row(page_state(driver), 'robot1')) and r['goal'] and
                   r['goal']['state'] == 'canceled', 10, 'the page showing the goal canceled')

        # 4. A coupled pair: a pair body publishing its pose (as the dock coordinator does) shows
        # as a pair of its two members, and goes when it is no longer published.
        pair_pub = truth.pair_publisher('robot1_robot2')
        p1, p2 = truth.pose('robot1'), truth.pose('robot2')
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            truth.publish_pose(pair_pub, (p1.x + p2.x) / 2, (p1.y + p2.y) / 2)
            if ['robot1', 'robot2'] in page_state(driver)['pairs']:
                break
            time.sleep(0.1)
        assert ['robot1', 'robot2'] in page_state(driver)['pairs'], page_state(driver)
        assert robot_row(page_state(driver), 'robot1_robot2')['pair'] == ['robot1', 'robot2']
        (out / 'dashboard-pair.png').write_bytes(driver.get_screenshot_as_png())
        wait_until(lambda: not page_state(driver)['pairs'], 10, 'the pair gone once unpublished')

        # 4b. The task queue (/fleet/tasks, as the task dispatcher publishes it, transient local):
        # the page lists it and shows robot1's open task in its row.
        from omnifleet_interfaces.msg import TaskQueue, TaskState
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        queue_pub = truth.node.create_publisher(TaskQueue, '/fleet/tasks', QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
            reliability=ReliabilityPolicy.RELIABLE))
        queue_pub.publish(TaskQueue(tasks=[
            TaskState(id='a' * 32, name='long-load-007', state='to_dropoff',
                      robots=['robot1', 'robot2'], needs_pair=True, age_s=12.0),
            TaskState(id='b' * 32, name='task-008', state='queued', age_s=3.0)], delivered=5))
        wait_until(lambda: (page_state(driver).get('tasks') or {}).get('heard'), 15,
                   'the page showing the task queue')
        wait_until(lambda: len(driver.find_elements(By.CSS_SELECTOR, '#tasks tbody tr')) == 2, 10,
                   'two rows in the task table')
        assert 'long-load-007: to_dropoff' in driver.find_element(By.ID, 'robots').text
        assert '2 open, 5 delivered' in driver.find_element(By.ID, 'queue-summary').text

        # 5. A phone-sized window: the map fits the width, nothing scrolls sideways.
        driver.set_window_size(390, 844)
        time.sleep(1.0)
        layout = driver.execute_script(
            'const r = document.getElementById("map").getBoundingClientRect();'
            'return [r.width, r.height, window.innerWidth, document.documentElement.scrollWidth];')
        width, height, inner, scroll = layout
        assert 0 < width <= inner and scroll <= inner and height > 100, layout
        (out / 'dashboard-phone.png').write_bytes(driver.get_screenshot_as_png())
        print(f'dashboard test: screenshots in {out}; {time.monotonic() - t_start:.1f} s')
    except Exception:
        print('launcher output (tail):\n' + launcher.output_tail(80))
        raise
    finally:
        if driver is not None:
            driver.quit()
        if truth is not None:
            truth.close()
        code = launcher.stop(timeout_s=10)
        shutil.rmtree(profile, ignore_errors=True)
    assert code == 0, launcher.output_tail()


def robot_row(state: dict | None, name: str) -> dict | None:
    for r in (state or {}).get('robots', []):
        if r['name'] == name:
            return r
    return None
