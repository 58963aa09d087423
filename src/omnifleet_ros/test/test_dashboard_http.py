"""The dashboard's web server and helpers without ROS traffic: routes, server-sent events, commands,
bad requests, and the map/colour/topic helpers of the node module."""
from __future__ import annotations

import http.client
import json
import threading
import time

import pytest

from omnifleet_ros.dashboard import occupancy_to_text, robot_colour, robot_of, web_directory
from omnifleet_ros.dashboard_http import DashboardHttpServer


@pytest.fixture
def server():
    commands = []

    def command(kind, body):
        commands.append((kind, body))
        return (body.get('robot') == 'robot1', f'{kind} for {body.get("robot")}')
    counter = iter(range(10 ** 6))
    srv = DashboardHttpServer('127.0.0.1', 0, web_directory(),
                              lambda: {'n': next(counter), 'robots': []},
                              lambda: {'version': 3, 'cells': '.#?'}, command, update_rate_hz=20.0)
    srv.start()
    srv.commands = commands
    yield srv
    srv.stop()


def request(srv, method, path, body=None, headers=None):
    conn = http.client.HTTPConnection('127.0.0.1', srv.port, timeout=5)
    try:
        conn.request(method, path, body=body, headers=headers or {})
        resp = conn.getresponse()
        return resp.status, resp.getheader('Content-Type'), resp.read()
    finally:
        conn.close()


def test_page_and_static_files(server):
    status, kind, body = request(server, 'GET', '/')
    assert status == 200 and kind.startswith('text/html') and b'<canvas id="map"' in body
    status, kind, body = request(server, 'GET', '/static/dashboard.js')
    assert status == 200 and 'javascript' in kind and b'EventSource' in body
    assert request(server, 'GET', '/static/dashboard.css')[0] == 200
    assert request(server, 'GET', '/static/../dashboard_http.py')[0] == 404
    assert request(server, 'GET', '/static/%2e%2e/dashboard.py')[0] == 404
    assert request(server, 'GET', '/nothing')[0] == 404


def test_state_map_and_events(server):
    status, kind, body = request(server, 'GET', '/api/state')
    assert status == 200 and kind == 'application/json' and 'n' in json.loads(body)
    assert json.loads(request(server, 'GET', '/api/map')[2]) == {'version': 3, 'cells': '.#?'}
    conn = http.client.HTTPConnection('127.0.0.1', server.port, timeout=5)
    conn.request('GET', '/events')
    resp = conn.getresponse()
    assert resp.getheader('Content-Type') == 'text/event-stream'
    events, t0 = [], time.monotonic()
    while len(events) < 6:
        line = resp.fp.readline().decode()
        if line.startswith('data: '):
            events.append(json.loads(line[6:]))
    took = time.monotonic() - t0
    conn.close()
    numbers = [e['n'] for e in events]
    assert numbers == sorted(numbers) and len(set(numbers)) == 6   # a fresh snapshot each time
    assert 0.15 < took < 3.0, f'6 events at 20 Hz took {took:.2f} s'


def test_commands(server):
    goal = json.dumps({'robot': 'robot1', 'x': 1.25, 'y': 0.75})
    status, _, body = request(server, 'POST', '/api/goal', goal, {'Content-Type': 'application/json'})
    assert status == 200 and json.loads(body) == {'ok': True, 'message': 'goal for robot1'}
    status, _, body = request(server, 'POST', '/api/cancel', json.dumps({'robot': 'robot7'}))
    assert status == 422 and json.loads(body)['ok'] is False
    assert server.commands == [('goal', {'robot': 'robot1', 'x': 1.25, 'y': 0.75}),
                               ('cancel', {'robot': 'robot7'})]
    status, _, body = request(server, 'POST', '/api/goal', '{not json')
    assert status == 400 and 'not JSON' in json.loads(body)['message']
    assert request(server, 'POST', '/api/goal', '[1, 2]')[0] == 400
    assert request(server, 'POST', '/api/goal', 'x' * 5000)[0] == 400
    assert request(server, 'POST', '/api/other', '{}')[0] == 404
    assert len(server.commands) == 2


def test_stop_ends_open_event_streams():
    srv = DashboardHttpServer('127.0.0.1', 0, web_directory(), dict, dict,
                              lambda k, b: (True, ''), update_rate_hz=10.0)
    srv.start()
    conn = http.client.HTTPConnection('127.0.0.1', srv.port, timeout=5)
    conn.request('GET', '/events')
    resp = conn.getresponse()
    resp.fp.readline()
    stopper = threading.Thread(target=srv.stop)
    t0 = time.monotonic()
    stopper.start()
    stopper.join(timeout=5)
    assert not stopper.is_alive() and time.monotonic() - t0 < 3.0
    conn.close()


def test_bad_server_arguments(tmp_path):
    with pytest.raises(ValueError, match='update_rate_hz'):
        DashboardHttpServer('127.0.0.1', 0, web_directory(), dict, dict, None, update_rate_hz=0)
    with pytest.raises(ValueError, match='web_dir'):
        DashboardHttpServer('127.0.0.1', 0, tmp_path, dict, dict, None)
    busy = DashboardHttpServer('127.0.0.1', 0, web_directory(), dict, dict, None)
    try:
        with pytest.raises(RuntimeError, match=f'cannot listen on 127.0.0.1:{busy.port}'):
            DashboardHttpServer('127.0.0.1', busy.port, web_directory(), dict, dict, None)
    finally:
        busy.httpd.server_close()


def test_helpers():
    assert occupancy_to_text([0, 100, -1, 49, 50, 0], 3, 2) == '.#?.#.'
    with pytest.raises(ValueError, match='width\\*height'):
        occupancy_to_text([0, 0, 0], 2, 2)
    assert robot_of('/robot1/plan') == 'robot1'
    assert robot_of('/fleet/markers') == '' and robot_of('/map') == ''
    assert robot_colour('robot1') != robot_colour('robot2')
    assert robot_colour('robot1') == robot_colour('robot1') == '#1f77b4'
    assert robot_colour('robot1_robot2') == robot_colour('robot1_robot2')


def test_out_of_range_commands_are_400_with_the_reason_and_never_sent():
    from omnifleet_core.fleet.requests import check_dashboard_command
    commands = []
    srv = DashboardHttpServer(
        '127.0.0.1', 0, web_directory(), dict, dict,
        lambda kind, body: (commands.append((kind, body)) or True, 'sent'),
        check=lambda kind, body: check_dashboard_command(kind, body, ['robot1', 'robot2'],
                                                         (0.0, 0.0, 12.5, 6.5)))
    srv.start()
    try:
        for body, reason in [
                ('{"robot":"robot2","x":1e308,"y":0.25}',
                 'goal: (1e+308, 0.25) m is outside the map (12.5 x 6.5 m)'),
                ('{"robot":"robot2","x":1e999,"y":0.25}', 'goal.x: not a finite number (inf)'),
                ('{"robot":"robot2","x":NaN,"y":0.25}', 'goal.x: not a finite number (nan)'),
                ('{"robot":"robot2","x":"1","y":0.25}', "goal.x: expected a number, got '1'"),
                ('{"robot":"robot9","x":1,"y":0.25}', "robot: unknown 'robot9'"),
                ('{"robot":"' + 'r' * 3000 + '"}', 'robot: 3000 characters is longer'),
                ('[' * 2000 + ']' * 2000, 'body: not JSON')]:
            status, _, answer = request(srv, 'POST', '/api/goal', body)
            assert status == 400 and json.loads(answer)['message'].startswith(reason), answer
        status, _, _ = request(srv, 'POST', '/api/goal', '{}', {'Content-Length': 'many'})
        assert status == 400
        status, _, answer = request(srv, 'POST', '/api/goal', '{"robot":"robot2","x":1.25,"y":0.25}')
        assert status == 200 and commands == [('goal', {'robot': 'robot2', 'x': 1.25, 'y': 0.25})]
    finally:
        srv.stop()


def test_with_a_token_every_request_needs_it():
    token = 'k' * 12 + 'SeCrEt-_9'
    srv = DashboardHttpServer('127.0.0.1', 0, web_directory(), lambda: {'robots': []},
                              lambda: {'version': 1}, lambda kind, body: (True, 'sent'), token=token)
    srv.start()
    try:
        for method, path in (('GET', '/'), ('GET', '/api/state'), ('GET', '/events'),
                             ('GET', f'/?token={token}x'), ('POST', '/api/goal')):
            status, _, body = request(srv, method, path, body=b'{"robot": "robot1"}'
                                      if method == 'POST' else None,
                                      headers={'Authorization': 'Bearer wrong'})
            assert status == 401, (method, path, status)
            assert 'token: missing or wrong' in json.loads(body)['message']
        conn = http.client.HTTPConnection('127.0.0.1', srv.port, timeout=5)
        try:
            conn.request('GET', f'/?token={token}')
            resp = conn.getresponse()
            resp.read()
            cookie = resp.getheader('Set-Cookie')
        finally:
            conn.close()
        assert resp.status == 200 and cookie.startswith(f'omnifleet_token={token};'), cookie
        assert 'HttpOnly' in cookie and 'SameSite=Strict' in cookie
        # The page's own requests send the cookie; a client may send the bearer header instead.
        assert request(srv, 'GET', '/api/state',
                       headers={'Cookie': f'omnifleet_token={token}'})[0] == 200
        assert request(srv, 'GET', '/api/map', headers={'Authorization': f'Bearer {token}'})[0] == 200
        status, _, body = request(srv, 'POST', '/api/goal', body=b'{"robot": "robot1"}',
                                  headers={'Cookie': f'omnifleet_token={token}',
                                           'Content-Type': 'application/json'})
        assert status == 200 and json.loads(body) == {'ok': True, 'message': 'sent'}
    finally:
        srv.stop()


@pytest.mark.parametrize('token', ['short', 'a' * 20 + ' b', 'a' * 20 + ';b', 'é' * 20])
def test_a_bad_token_is_refused_by_name(token):
    with pytest.raises(ValueError, match='token: need at least 16 printable ASCII'):
        DashboardHttpServer('127.0.0.1', 0, web_directory(), dict, dict, lambda k, b: (True, ''),
                            token=token)
