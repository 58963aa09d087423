// omnifleet dashboard: draws the state the node streams (server-sent events) on a canvas and sends
// the user's goals. World coordinates are the map frame in metres (x right, y up on the screen).
'use strict';
(function () {
  const canvas = document.getElementById('map');
  const ctx = canvas.getContext('2d');
  const robotSelect = document.getElementById('robot');
  const sendButton = document.getElementById('send');
  const cancelButton = document.getElementById('cancel');
  const messageBox = document.getElementById('message');
  const cellText = document.getElementById('cell');
  const link = document.getElementById('link');
  const ROBOT_RADIUS_M = 0.12;
  const MIN_ROBOT_RADIUS_PX = 9;

  let state = null;             // the last snapshot from /events
  let map = null;               // the last /api/map answer with cells, or null
  let mapVersion = 0;
  let bounds = null;            // world view {minX, minY, maxX, maxY}; grows, never jumps back
  let view = { scale: 1, offsetX: 0, cssWidth: 0, cssHeight: 0 };
  let selectedCell = null;      // {x, y} centre of the chosen cell [m]

  function cellSize() { return map ? map.resolution : (state ? state.grid_cell_m : 0.5); }

  function growBounds(minX, minY, maxX, maxY) {
    if (!bounds) { bounds = { minX, minY, maxX, maxY }; return; }
    bounds.minX = Math.min(bounds.minX, minX); bounds.minY = Math.min(bounds.minY, minY);
    bounds.maxX = Math.max(bounds.maxX, maxX); bounds.maxY = Math.max(bounds.maxY, maxY);
  }

  function updateBounds() {
    if (map) {
      const [ox, oy] = map.origin;
      bounds = { minX: ox, minY: oy, maxX: ox + map.width * map.resolution,
                 maxY: oy + map.height * map.resolution };
      return;
    }
    // No map: whole cells around everything seen, two cells of margin, at least 4 x 3 cells.
    const s = cellSize();
    const xs = [], ys = [];
    for (const r of state.robots) if (r.seen) { xs.push(r.x); ys.push(r.y); }
    for (const p of state.paths) for (const [x, y] of p.points) { xs.push(x); ys.push(y); }
    if (!xs.length) { xs.push(0); ys.push(0); }
    let minX = (Math.floor(Math.min(...xs) / s) - 2) * s, maxX = (Math.ceil(Math.max(...xs) / s) + 2) * s;
    let minY = (Math.floor(Math.min(...ys) / s) - 2) * s, maxY = (Math.ceil(Math.max(...ys) / s) + 2) * s;
    if (maxX - minX < 4 * s) maxX = minX + 4 * s;
    if (maxY - minY < 3 * s) maxY = minY + 3 * s;
    growBounds(minX, minY, maxX, maxY);
  }

  function layout() {
    if (!bounds) return;
    const dpr = window.devicePixelRatio || 1;
    const cssWidth = canvas.parentElement.clientWidth;
    const worldW = bounds.maxX - bounds.minX, worldH = bounds.maxY - bounds.minY;
    const maxHeight = Math.max(200, window.innerHeight * 0.8);
    const scale = Math.min(cssWidth / worldW, maxHeight / worldH);
    const cssHeight = Math.round(worldH * scale);
    if (canvas.width !== Math.round(cssWidth * dpr) || canvas.height !== Math.round(cssHeight * dpr)) {
      canvas.width = Math.round(cssWidth * dpr);
      canvas.height = Math.round(cssHeight * dpr);
      canvas.style.height = cssHeight + 'px';
    }
    view = { scale, offsetX: (cssWidth - worldW * scale) / 2, cssWidth, cssHeight, dpr };
  }

  // Map frame [m] -> canvas CSS pixels, and back.
  function worldToCanvas(x, y) {
    return [view.offsetX + (x - bounds.minX) * view.scale, (bounds.maxY - y) * view.scale];
  }
  function canvasToWorld(px, py) {
    return [bounds.minX + (px - view.offsetX) / view.scale, bounds.maxY - py / view.scale];
  }
  function cellCentre(x, y) {
    const s = cellSize();
    const ox = map ? map.origin[0] : 0, oy = map ? map.origin[1] : 0;
    return { x: ox + (Math.floor((x - ox) / s) + 0.5) * s, y: oy + (Math.floor((y - oy) / s) + 0.5) * s };
  }

  function draw() {
    if (!state || !bounds) return;
    layout();
    ctx.setTransform(view.dpr, 0, 0, view.dpr, 0, 0);
    ctx.clearRect(0, 0, view.cssWidth, view.cssHeight);
    const s = cellSize(), px = s * view.scale;
    if (map) {
      const [ox, oy] = map.origin;
      for (let row = 0; row < map.height; row++) {
        for (let col = 0; col < map.width; col++) {
          const c = map.cells[row * map.width + col];
          ctx.fillStyle = c === '#' ? '#37474f' : (c === '?' ? '#cfd8dc' : '#ffffff');
          const [x0, y0] = worldToCanvas(ox + col * s, oy + (row + 1) * s);
          ctx.fillRect(x0, y0, px + 0.5, px + 0.5);
        }
      }
    } else {
      ctx.fillStyle = '#ffffff';
      const [x0, y0] = worldToCanvas(bounds.minX, bounds.maxY);
      ctx.fillRect(x0, y0, (bounds.maxX - bounds.minX) * view.scale, (bounds.maxY - bounds.minY) * view.scale);
    }
    // Grid lines on cell edges.
    ctx.strokeStyle = '#dfe5e8'; ctx.lineWidth = 1;
    ctx.beginPath();
    const gx0 = map ? map.origin[0] : 0, gy0 = map ? map.origin[1] : 0;
    for (let x = gx0 + Math.ceil((bounds.minX - gx0) / s - 1e-9) * s; x <= bounds.maxX + 1e-9; x += s) {
      const [cx] = worldToCanvas(x, 0); ctx.moveTo(cx, 0); ctx.lineTo(cx, view.cssHeight);
    }
    for (let y = gy0 + Math.ceil((bounds.minY - gy0) / s - 1e-9) * s; y <= bounds.maxY + 1e-9; y += s) {
      const [, cy] = worldToCanvas(0, y); ctx.moveTo(view.offsetX, cy); ctx.lineTo(view.cssWidth - view.offsetX, cy);
    }
    ctx.stroke();
    // Metre labels along the bottom and left edges (every 1, 2, 5 or 10 m, whatever is readable).
    const stepM = [1, 2, 5, 10, 20, 50].find(k => k * view.scale >= 40) || 100;
    ctx.fillStyle = '#78909c'; ctx.font = '10px system-ui, sans-serif'; ctx.textAlign = 'left';
    for (let x = Math.ceil(bounds.minX / stepM) * stepM; x < bounds.maxX; x += stepM) {
      const [cx] = worldToCanvas(x, 0); ctx.fillText(x + ' m', cx + 2, view.cssHeight - 3);
    }
    for (let y = Math.ceil(bounds.minY / stepM) * stepM; y < bounds.maxY; y += stepM) {
      if (y === 0) continue;
      const [, cy] = worldToCanvas(0, y); ctx.fillText(y + ' m', view.offsetX + 2, cy - 2);
    }
    // The axes of the map frame at its origin, if in view.
    const [ax, ay] = worldToCanvas(0, 0);
    ctx.lineWidth = 2;
    ctx.strokeStyle = '#e53935'; ctx.beginPath(); ctx.moveTo(ax, ay); ctx.lineTo(ax + 0.3 * view.scale, ay); ctx.stroke();
    ctx.strokeStyle = '#43a047'; ctx.beginPath(); ctx.moveTo(ax, ay); ctx.lineTo(ax, ay - 0.3 * view.scale); ctx.stroke();

    const colours = {};
    for (const r of state.robots) colours[r.name] = r.colour;
    // Planned paths.
    ctx.lineWidth = 3; ctx.lineJoin = 'round';
    for (const p of state.paths) {
      ctx.strokeStyle = colours[p.robot] || '#546e7a';
      ctx.globalAlpha = 0.7;
      ctx.beginPath();
      p.points.forEach(([x, y], i) => { const [cx, cy] = worldToCanvas(x, y); i ? ctx.lineTo(cx, cy) : ctx.moveTo(cx, cy); });
      ctx.stroke();
      ctx.globalAlpha = 1;
    }
    // The dashboard's goals: a cross in the robot's colour.
    for (const r of state.robots) {
      if (!r.goal || !['sending', 'active', 'canceling'].includes(r.goal.state)) continue;
      const [gx, gy] = worldToCanvas(r.goal.x, r.goal.y), k = Math.max(6, 0.08 * view.scale);
      ctx.strokeStyle = r.colour; ctx.lineWidth = 3;
      ctx.beginPath(); ctx.moveTo(gx - k, gy - k); ctx.lineTo(gx + k, gy + k); ctx.moveTo(gx - k, gy + k); ctx.lineTo(gx + k, gy - k); ctx.stroke();
    }
    // The chosen cell.
    if (selectedCell) {
      const [cx, cy] = worldToCanvas(selectedCell.x - s / 2, selectedCell.y + s / 2);
      ctx.strokeStyle = '#fbc02d'; ctx.lineWidth = 3; ctx.strokeRect(cx + 1.5, cy + 1.5, px - 3, px - 3);
    }
    // Coupled pairs: a thick bar between the members.
    const byName = {};
    for (const r of state.robots) byName[r.name] = r;
    ctx.strokeStyle = '#263238'; ctx.lineWidth = 6; ctx.lineCap = 'round';
    for (const [a, b] of state.pairs) {
      if (!byName[a] || !byName[b]) continue;
      const [x1, y1] = worldToCanvas(byName[a].x, byName[a].y), [x2, y2] = worldToCanvas(byName[b].x, byName[b].y);
      ctx.beginPath(); ctx.moveTo(x1, y1); ctx.lineTo(x2, y2); ctx.stroke();
    }
    ctx.lineCap = 'butt';
    // Robots: a disc in the robot's colour; the heading as a white tick from inside to past the rim
    // (the disc's centre stays the plain colour).
    const radius = Math.max(MIN_ROBOT_RADIUS_PX, ROBOT_RADIUS_M * view.scale);
    const labels = [];              // boxes of the names drawn so far [x0, y0, x1, y1] (CSS px)
    for (const r of state.robots) {
      if (!r.seen) continue;
      if (r.pair && r.stale) continue;      // a pair body no longer published: undocked
      const [cx, cy] = worldToCanvas(r.x, r.y);
      ctx.globalAlpha = r.stale ? 0.35 : 1;
      if (r.pair) {            // a docked pair's body: a ring around its reference point
        ctx.strokeStyle = '#263238'; ctx.lineWidth = 3;
        ctx.beginPath(); ctx.arc(cx, cy, 0.6 * radius, 0, 2 * Math.PI); ctx.stroke();
      } else {
        ctx.fillStyle = r.colour;
        ctx.beginPath(); ctx.arc(cx, cy, radius, 0, 2 * Math.PI); ctx.fill();
        ctx.strokeStyle = '#263238'; ctx.lineWidth = 1.5; ctx.stroke();
      }
      const hx = Math.cos(r.theta), hy = -Math.sin(r.theta);
      ctx.strokeStyle = '#ffffff'; ctx.lineWidth = 3;
      ctx.beginPath(); ctx.moveTo(cx + 0.45 * radius * hx, cy + 0.45 * radius * hy);
      ctx.lineTo(cx + radius * hx, cy + radius * hy); ctx.stroke();
      ctx.strokeStyle = '#263238'; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(cx + radius * hx, cy + radius * hy);
      ctx.lineTo(cx + 1.4 * radius * hx, cy + 1.4 * radius * hy); ctx.stroke();
      ctx.fillStyle = '#263238'; ctx.font = '12px system-ui, sans-serif'; ctx.textAlign = 'center';
      // The name above the marker, else below it, else left out where it would cover another.
      const half = ctx.measureText(r.name).width / 2 + 2;
      const lx = Math.min(Math.max(cx, half), view.cssWidth - half);
      for (const ly of [cy - radius - 6, cy + radius + 14]) {
        const box = [lx - half, ly - 11, lx + half, ly + 2];
        if (box[1] < 0 || box[3] > view.cssHeight) continue;
        if (labels.some(b => b[0] < box[2] && box[0] < b[2] && b[1] < box[3] && box[1] < b[3])) continue;
        labels.push(box);
        ctx.fillText(r.name, lx, ly);
        break;
      }
      ctx.globalAlpha = 1;
    }
  }

  function text(tag, content, cls) {
    const el = document.createElement(tag);
    el.textContent = content;
    if (cls) el.className = cls;
    return el;
  }

  function updateTables() {
    const names = state.robots.map(r => r.name);
    const current = robotSelect.value;
    if ([...robotSelect.options].map(o => o.value).join() !== names.join()) {
      robotSelect.replaceChildren(...names.map(n => { const o = text('option', n); o.value = n; return o; }));
      if (names.includes(current)) robotSelect.value = current;
    }
    sendButton.disabled = !(selectedCell && robotSelect.value);
    // The worst /diagnostics level of the robot, its status named in the tooltip.
    const health = d => {
      const td = text('td', d ? d.level : '-', d ? 'h-' + d.level : '');
      if (d) td.title = d.name + ': ' + d.message;
      return td;
    };
    const body = document.querySelector('#robots tbody');
    body.replaceChildren(...state.robots.map(r => {
      const tr = document.createElement('tr');
      if (r.stale) tr.className = 'stale';
      const sw = document.createElement('td');
      const dot = text('span', '', 'swatch'); dot.style.background = r.colour; sw.append(dot);
      const note = r.goal && r.goal.message && r.goal.message !== r.goal.state ? ': ' + r.goal.message : '';
      const goal = r.goal ? r.goal.state + note : (r.action || '-');
      const shown = r.fleet && r.goal && r.goal.state === 'active' ? 'fleet ' + r.fleet : goal;
      // The robot's mode from the fleet (who commands it), when it is not idle.
      // Its open task of the task dispatcher (/fleet/tasks), first.
      const moded = r.mode && r.mode !== 'idle' ? r.mode_text + ' | ' + shown : shown;
      const st = text('td', r.task ? 'task ' + r.task + ' | ' + moded : moded,
                      r.goal ? 's-' + r.goal.state : 's-' + r.action);
      tr.append(sw, text('td', r.pair ? r.name + ' (pair)' : r.name), text('td', r.x.toFixed(2), 'num'), text('td', r.y.toFixed(2), 'num'),
                text('td', String(Math.round(r.theta * 180 / Math.PI) || 0), 'num'), st,
                health(r.diagnostics));
      return tr;
    }));
    // The task dispatcher's queue (/fleet/tasks): open tasks in serving order, then the last finished.
    const tasks = state.tasks || { heard: false, list: [] };
    document.querySelector('#queue-summary').textContent = tasks.heard
      ? `tasks: ${tasks.open} open, ${tasks.delivered} delivered, ${tasks.failed} failed, ${tasks.canceled} canceled`
      : 'tasks: no task dispatcher heard';
    document.querySelector('#tasks tbody').replaceChildren(...tasks.list.map(t => {
      const tr = document.createElement('tr');
      const cell = text('td', t.state, 't-' + t.state);
      if (t.detail) cell.title = t.detail;
      tr.append(text('td', t.name + (t.pair ? ' (pair)' : '')), cell, text('td', t.robots.join(', ') || '-'),
                text('td', t.age_s.toFixed(0), 'num'));
      return tr;
    }));
    const actions = document.querySelector('#actions tbody');
    actions.replaceChildren(...state.actions.map(a => {
      const tr = document.createElement('tr');
      tr.append(text('td', a.name), text('td', a.status + (a.goal ? ' (' + a.goal + ')' : ''), 's-' + a.status),
                text('td', String(a.active), 'num'));
      return tr;
    }));
  }

  async function fetchMap(version) {
    try {
      const answer = await (await fetch('/api/map')).json();
      if (answer.version && answer.version >= version) {
        map = answer; mapVersion = answer.version;
        updateBounds(); draw();
      }
    } catch (e) { /* the next state event retries */ }
  }

  function onState(event) {
    state = JSON.parse(event.data);
    link.textContent = 'live'; link.className = 'link up';
    if (state.map_version && state.map_version !== mapVersion) fetchMap(state.map_version);
    updateBounds();
    updateTables();
    draw();
    window.omnifleetDashboard.frames += 1;
  }

  function say(message, isError) {
    messageBox.textContent = message;
    messageBox.className = isError ? 'error' : '';
  }

  async function post(path, body) {
    try {
      const reply = await fetch(path, { method: 'POST', headers: { 'Content-Type': 'application/json' },
                                        body: JSON.stringify(body) });
      const answer = await reply.json();
      say(answer.message, !answer.ok);
    } catch (e) {
      say('no answer from the dashboard: ' + e, true);
    }
  }

  canvas.addEventListener('click', event => {
    if (!bounds) return;
    const rect = canvas.getBoundingClientRect();
    const [x, y] = canvasToWorld(event.clientX - rect.left, event.clientY - rect.top);
    if (x < bounds.minX || x > bounds.maxX || y < bounds.minY || y > bounds.maxY) return;
    selectedCell = cellCentre(x, y);
    cellText.textContent = `cell at (${selectedCell.x.toFixed(2)}, ${selectedCell.y.toFixed(2)}) m`;
    sendButton.disabled = !robotSelect.value;
    draw();
  });
  sendButton.addEventListener('click', () => {
    if (selectedCell && robotSelect.value) post('/api/goal', { robot: robotSelect.value, x: selectedCell.x, y: selectedCell.y });
  });
  cancelButton.addEventListener('click', () => {
    if (robotSelect.value) post('/api/cancel', { robot: robotSelect.value });
  });
  robotSelect.addEventListener('change', () => { sendButton.disabled = !(selectedCell && robotSelect.value); });
  window.addEventListener('resize', draw);

  const events = new EventSource('/events');
  events.addEventListener('state', onState);
  events.onerror = () => { link.textContent = 'reconnecting'; link.className = 'link down'; };

  // For tests and the console: the live state and the canvas transform (CSS pixels).
  window.omnifleetDashboard = {
    frames: 0,
    get state() { return state; },
    get map() { return map; },
    get bounds() { return bounds; },
    worldToCanvas, canvasToWorld, cellCentre,
  };
})();
