// densesfm report page: header, 3D view (three.js, own orbit control) and SVG
// plots, all built from the JSON in #report-data. Sets data-report-status on
// <html> ("ok", or why the 3D view is missing) for the headless browser test.
(function () {
  'use strict';

  const root = document.documentElement;
  const data = JSON.parse(document.getElementById('report-data').textContent);
  const summary = data.summary || {};
  const stats = data.stats || {};
  const SVG_NS = 'http://www.w3.org/2000/svg';

  // ---------- small DOM utilities ----------
  function el(tag, attrs, parent, text) {
    const e = document.createElement(tag);
    for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    if (parent) parent.appendChild(e);
    return e;
  }
  function svg(tag, attrs, parent, text) {
    const e = document.createElementNS(SVG_NS, tag);
    for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    if (parent) parent.appendChild(e);
    return e;
  }
  function isNum(v) { return typeof v === 'number' && isFinite(v); }
  function fmt(v, digits) {
    if (!isNum(v)) return '–';
    if (Number.isInteger(v) && digits === undefined) return v.toLocaleString('en-US');
    return v.toLocaleString('en-US', { maximumFractionDigits: digits === undefined ? 2 : digits });
  }
  function first() {
    for (const v of arguments) if (isNum(v)) return v;
    return undefined;
  }
  function decode(base64, Type) {
    const bin = atob(base64 || '');
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; ++i) bytes[i] = bin.charCodeAt(i);
    return new Type(bytes.buffer);
  }

  // ---------- header ----------
  const stages = Array.isArray(summary.stages) ? summary.stages : [];
  const totalSeconds = stages.reduce((s, st) => s + (isNum(st.wall_seconds) ? st.wall_seconds : 0), 0);
  const peakRss = stages.reduce((m, st) => Math.max(m, isNum(st.peak_rss_mb) ? st.peak_rss_mb : 0), 0);
  const header = el('header', {}, document.body);
  el('h1', {}, header, data.title || 'densesfm reconstruction');
  el('div', { class: 'sub' }, header,
    'densesfm ' + (summary.version || '(version unknown)') + ' · report generated offline, no network needed');
  const cards = el('div', { class: 'cards' }, header);
  function card(label, value) {
    const c = el('div', { class: 'card' }, cards);
    el('div', { class: 'v' }, c, value);
    el('div', { class: 'k' }, c, label);
  }
  const registered = first(summary.registered_images, stats.registered_images);
  card('registered images', fmt(registered) +
    (isNum(summary.num_images) ? ' / ' + fmt(summary.num_images) : ''));
  card('3D points', fmt(first(summary.points, stats.points)));
  card('observations', fmt(first(summary.observations, stats.observations)));
  card('mean track length', fmt(first(summary.mean_track_length, stats.mean_track_length), 2));
  const reproj = Array.isArray(summary.reprojection_error_per_iteration)
    ? summary.reprojection_error_per_iteration.filter(isNum) : [];
  card('mean reprojection error', fmt(first(stats.points > 0 ? stats.mean_reprojection_error : undefined,
    reproj.length ? reproj[reproj.length - 1] : undefined), 3) + ' px');
  if (stages.length) card('wall time', fmt(totalSeconds, 1) + ' s');
  if (peakRss > 0) card('peak memory', fmt(peakRss, 0) + ' MB');

  const main = el('main', {}, document.body);

  // ---------- 3D view ----------
  const viewPanel = el('section', { class: 'panel' }, main);
  el('h2', {}, viewPanel, '3D view');
  const viewer = el('div', { id: 'viewer' }, viewPanel);
  const toolbar = el('div', { class: 'toolbar' }, viewPanel);
  const shown = data.points_shown || 0, total = data.points_total || 0;
  el('span', { id: 'points-note' }, toolbar, shown < total
    ? 'Showing ' + fmt(shown) + ' of ' + fmt(total) + ' points (uniform subsample).'
    : 'Showing all ' + fmt(total) + ' points.');
  el('span', {}, toolbar, 'Drag: rotate · right-drag or shift-drag: pan · wheel: zoom.');

  function initViewer() {
    if (typeof THREE === 'undefined') return 'three.js missing';
    let renderer;
    try {
      renderer = new THREE.WebGLRenderer({ antialias: true });
    } catch (e) {
      return 'no WebGL';
    }
    const radius = data.radius > 0 ? data.radius : 1;
    const width = viewer.clientWidth, height = viewer.clientHeight;
    renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    renderer.setSize(width, height);
    const background = new THREE.Color(0x1b1e25);
    renderer.setClearColor(background, 1);
    viewer.appendChild(renderer.domElement);

    const scene = new THREE.Scene();
    const camera = new THREE.PerspectiveCamera(50, width / height, radius * 1e-3, radius * 200);
    const up = new THREE.Vector3().fromArray(data.up || [0, 1, 0]).normalize();
    camera.up.copy(up);

    const positions = decode(data.positions, Float32Array);
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
    const material = new THREE.PointsMaterial({ size: 2, sizeAttenuation: false });
    if (data.has_colors) {
      geometry.setAttribute('color', new THREE.BufferAttribute(decode(data.colors, Uint8Array), 3, true));
      material.vertexColors = true;
    } else {
      material.color = new THREE.Color(0xd8dce6);
    }
    const points = new THREE.Points(geometry, material);
    scene.add(points);

    const frustumGeometry = new THREE.BufferGeometry();
    frustumGeometry.setAttribute('position', new THREE.BufferAttribute(decode(data.frustums, Float32Array), 3));
    const frustums = new THREE.LineSegments(frustumGeometry,
      new THREE.LineBasicMaterial({ color: 0xff5a4f }));
    scene.add(frustums);

    // Initial view: from beyond the mean camera position, towards the centre.
    const target = new THREE.Vector3(0, 0, 0);
    const from = new THREE.Vector3().fromArray(data.view_from || [0, 0, 0]);
    let offset = from.clone();
    if (offset.length() < 1e-6 * radius || Math.abs(offset.clone().normalize().dot(up)) > 0.99) {
      offset = new THREE.Vector3(0, 0, 1).cross(up).length() > 1e-3
        ? new THREE.Vector3(0, 0, 1) : new THREE.Vector3(1, 0, 0);
    }
    offset.normalize().multiplyScalar(Math.max(from.length() * 1.4, radius * 2.2,
      isNum(data.camera_radius) ? data.camera_radius * 1.3 : 0));
    const home = { target: target.clone(), offset: offset.clone() };
    camera.position.copy(target).add(offset);
    camera.lookAt(target);

    let pending = false;
    function render() { renderer.render(scene, camera); }
    function requestRender() {
      if (pending) return;
      pending = true;
      requestAnimationFrame(() => { pending = false; render(); });
    }
    const orbit = new OrbitControl(camera, renderer.domElement, target, up, radius, requestRender);

    const reset = el('button', { type: 'button' }, toolbar, 'Reset view');
    reset.addEventListener('click', () => {
      target.copy(home.target);
      camera.position.copy(home.target).add(home.offset);
      camera.lookAt(target);
      requestRender();
    });
    const sizeLabel = el('label', {}, toolbar, 'Point size ');
    const size = el('input', { type: 'range', min: '1', max: '8', step: '0.5', value: '2' }, sizeLabel);
    size.addEventListener('input', () => { material.size = Number(size.value); requestRender(); });
    const camLabel = el('label', {}, toolbar);
    const camBox = el('input', { type: 'checkbox', checked: '' }, camLabel);
    camLabel.appendChild(document.createTextNode(' cameras (' + (data.images || []).length + ')'));
    camBox.addEventListener('change', () => { frustums.visible = camBox.checked; requestRender(); });

    window.addEventListener('resize', () => {
      const w = viewer.clientWidth, h = viewer.clientHeight;
      renderer.setSize(w, h);
      camera.aspect = w / h;
      camera.updateProjectionMatrix();
      requestRender();
    });

    // Render once now (so a screenshot taken at load sees it) and count the
    // pixels that differ from the background while the buffer is still valid.
    render();
    const gl = renderer.getContext();
    const bw = gl.drawingBufferWidth, bh = gl.drawingBufferHeight;
    const pixels = new Uint8Array(bw * bh * 4);
    gl.readPixels(0, 0, bw, bh, gl.RGBA, gl.UNSIGNED_BYTE, pixels);
    const bg = [background.r * 255, background.g * 255, background.b * 255];
    let drawn = 0;
    for (let i = 0; i < pixels.length; i += 4) {
      if (Math.abs(pixels[i] - bg[0]) + Math.abs(pixels[i + 1] - bg[1]) + Math.abs(pixels[i + 2] - bg[2]) > 12) ++drawn;
    }
    root.setAttribute('data-canvas-drawn-pixels', String(drawn));
    const rect = renderer.domElement.getBoundingClientRect();
    root.setAttribute('data-canvas-rect', [rect.left + window.scrollX, rect.top + window.scrollY,
      rect.width, rect.height].map(Math.round).join(','));
    window.__report = { renderer, scene, camera, orbit };
    return 'ok';
  }

  // Orbit around a target about the scene's up axis; pan in the view plane;
  // zoom by moving along the view ray. Renders only on change.
  function OrbitControl(camera, dom, target, up, radius, onChange) {
    let mode = null, lastX = 0, lastY = 0;
    const minDistance = radius * 1e-3, maxDistance = radius * 100;
    function rotate(dx, dy) {
      const offset = camera.position.clone().sub(target);
      offset.applyQuaternion(new THREE.Quaternion().setFromAxisAngle(up, -dx * 0.006));
      const axis = new THREE.Vector3().crossVectors(offset, up);
      if (axis.lengthSq() > 0) {
        const tilted = offset.clone().applyQuaternion(
          new THREE.Quaternion().setFromAxisAngle(axis.normalize(), dy * 0.006));
        const angle = tilted.angleTo(up);
        if (angle > 0.02 && angle < Math.PI - 0.02) offset.copy(tilted);
      }
      camera.position.copy(target).add(offset);
      camera.lookAt(target);
    }
    function pan(dx, dy) {
      const distance = camera.position.distanceTo(target);
      const scale = 2 * distance * Math.tan(camera.fov * Math.PI / 360) / Math.max(dom.clientHeight, 1);
      const right = new THREE.Vector3(1, 0, 0).applyQuaternion(camera.quaternion);
      const camUp = new THREE.Vector3(0, 1, 0).applyQuaternion(camera.quaternion);
      const shift = right.multiplyScalar(-dx * scale).add(camUp.multiplyScalar(dy * scale));
      target.add(shift);
      camera.position.add(shift);
    }
    dom.addEventListener('contextmenu', (e) => e.preventDefault());
    dom.addEventListener('pointerdown', (e) => {
      mode = (e.button === 2 || e.shiftKey) ? 'pan' : 'rotate';
      lastX = e.clientX; lastY = e.clientY;
      dom.setPointerCapture(e.pointerId);
    });
    dom.addEventListener('pointermove', (e) => {
      if (!mode) return;
      const dx = e.clientX - lastX, dy = e.clientY - lastY;
      lastX = e.clientX; lastY = e.clientY;
      if (mode === 'rotate') rotate(dx, dy); else pan(dx, dy);
      onChange();
    });
    const stop = (e) => { mode = null; if (dom.hasPointerCapture(e.pointerId)) dom.releasePointerCapture(e.pointerId); };
    dom.addEventListener('pointerup', stop);
    dom.addEventListener('pointercancel', stop);
    dom.addEventListener('wheel', (e) => {
      e.preventDefault();
      const offset = camera.position.clone().sub(target);
      const distance = Math.min(maxDistance, Math.max(minDistance, offset.length() * Math.exp(e.deltaY * 0.0015)));
      camera.position.copy(target).add(offset.setLength(distance));
      onChange();
    }, { passive: false });
    this.rotate = rotate;
    this.pan = pan;
  }

  let status;
  try {
    status = initViewer();
  } catch (e) {
    status = 'viewer failed: ' + e.message;
    window.__reportRecord('error', status);
  }
  if (status !== 'ok') {
    el('div', { class: 'msg' }, viewer, '3D view unavailable (' + status + '); the plots below still work.');
  }

  // ---------- plots ----------
  const grid = el('div', { class: 'grid' }, main);
  function panel(title) {
    const p = el('section', { class: 'panel' }, grid);
    el('h2', {}, p, title);
    return p;
  }
  function empty(parent, text) { el('div', { class: 'empty' }, parent, text); }

  // Round tick steps (1, 2, 5 × 10^k) covering [0, max].
  function ticks(max, count) {
    if (!(max > 0)) return [0, 1];
    const raw = max / count;
    const mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw);
    const out = [];
    for (let v = 0; v <= max + step * 1e-9; v += step) out.push(v);
    if (out[out.length - 1] < max) out.push(out[out.length - 1] + step);
    return out;
  }
  function tickLabel(v) {
    if (Math.abs(v) >= 1e6) return (v / 1e6).toLocaleString('en-US', { maximumFractionDigits: 1 }) + 'M';
    if (Math.abs(v) >= 1e4) return (v / 1e3).toLocaleString('en-US', { maximumFractionDigits: 1 }) + 'k';
    return v.toLocaleString('en-US', { maximumFractionDigits: 3 });
  }
  function legend(parent, series) {
    if (series.length < 2) return;
    const l = el('div', { class: 'legend' }, parent);
    for (const s of series) {
      const item = el('span', {}, l);
      el('i', { style: 'background:' + s.color }, item);
      item.appendChild(document.createTextNode(s.name));
    }
  }
  // Vertical bars, one group per category; <title> gives hover tooltips.
  function barChart(parent, opts) {
    const W = 640, H = 260, L = 56, R = 10, T = 10, B = 42;
    legend(parent, opts.series);
    const s = svg('svg', { class: 'chart', viewBox: '0 0 ' + W + ' ' + H }, parent);
    let max = 0;
    for (const se of opts.series) for (const v of se.values) if (isNum(v)) max = Math.max(max, v);
    const yt = ticks(max, 5), ymax = yt[yt.length - 1];
    const y = (v) => T + (H - T - B) * (1 - v / ymax);
    for (const t of yt) {
      svg('line', { class: 'gridline', x1: L, x2: W - R, y1: y(t), y2: y(t) }, s);
      svg('text', { x: L - 6, y: y(t) + 4, 'text-anchor': 'end' }, s, tickLabel(t));
    }
    const n = opts.categories.length, slot = (W - L - R) / Math.max(n, 1);
    const bw = Math.max(slot * 0.8 / opts.series.length, 0.5);
    const every = Math.max(1, Math.ceil(n / 16));
    opts.categories.forEach((c, i) => {
      opts.series.forEach((se, k) => {
        const v = se.values[i];
        if (!isNum(v) || v <= 0) return;
        const x = L + slot * i + slot * 0.1 + bw * k;
        const r = svg('rect', { x: x, y: y(v), width: bw, height: y(0) - y(v), fill: se.color }, s);
        svg('title', {}, r, (opts.tooltip ? opts.tooltip(i) : c) + (opts.series.length > 1 ? ' · ' + se.name : '') + ': ' + fmt(v));
      });
      if (i % every === 0) {
        svg('text', { x: L + slot * (i + 0.5), y: H - B + 14, 'text-anchor': 'middle' }, s, String(c));
      }
    });
    svg('line', { class: 'axis', x1: L, x2: W - R, y1: y(0), y2: y(0) }, s);
    svg('line', { class: 'axis', x1: L, x2: L, y1: T, y2: y(0) }, s);
    svg('text', { x: (L + W - R) / 2, y: H - 6, 'text-anchor': 'middle' }, s, opts.xlabel);
    svg('text', { x: 12, y: (T + H - B) / 2, 'text-anchor': 'middle', transform: 'rotate(-90 12 ' + (T + H - B) / 2 + ')' }, s, opts.ylabel);
    return s;
  }
  function lineChart(parent, opts) {
    const W = 640, H = 260, L = 56, R = 14, T = 10, B = 42;
    const s = svg('svg', { class: 'chart', viewBox: '0 0 ' + W + ' ' + H }, parent);
    const ys = opts.values;
    const max = Math.max.apply(null, ys.filter(isNum).concat([0]));
    const yt = ticks(max, 5), ymax = yt[yt.length - 1];
    const n = ys.length;
    const x = (i) => L + (n > 1 ? (W - L - R) * i / (n - 1) : (W - L - R) / 2);
    const y = (v) => T + (H - T - B) * (1 - v / ymax);
    for (const t of yt) {
      svg('line', { class: 'gridline', x1: L, x2: W - R, y1: y(t), y2: y(t) }, s);
      svg('text', { x: L - 6, y: y(t) + 4, 'text-anchor': 'end' }, s, tickLabel(t));
    }
    let d = '';
    ys.forEach((v, i) => { if (isNum(v)) d += (d ? 'L' : 'M') + x(i).toFixed(1) + ',' + y(v).toFixed(1); });
    svg('path', { d: d, fill: 'none', stroke: opts.color, 'stroke-width': 2 }, s);
    const every = Math.max(1, Math.ceil(n / 16));
    ys.forEach((v, i) => {
      if (isNum(v)) {
        const c = svg('circle', { cx: x(i), cy: y(v), r: 3.5, fill: opts.color }, s);
        svg('title', {}, c, opts.xlabel + ' ' + (i + opts.x0) + ': ' + fmt(v, 4));
      }
      if (i % every === 0) svg('text', { x: x(i), y: H - B + 14, 'text-anchor': 'middle' }, s, String(i + opts.x0));
    });
    svg('line', { class: 'axis', x1: L, x2: W - R, y1: y(0), y2: y(0) }, s);
    svg('line', { class: 'axis', x1: L, x2: L, y1: T, y2: y(0) }, s);
    svg('text', { x: (L + W - R) / 2, y: H - 6, 'text-anchor': 'middle' }, s, opts.xlabel);
    svg('text', { x: 12, y: (T + H - B) / 2, 'text-anchor': 'middle', transform: 'rotate(-90 12 ' + (T + H - B) / 2 + ')' }, s, opts.ylabel);
  }
  // Horizontal bars with a text annotation per row (stage timings).
  function hbarChart(parent, opts) {
    const W = 640, row = 24, L = 150, R = 150, T = 6;
    const H = T + row * opts.labels.length + 24;
    const s = svg('svg', { class: 'chart', viewBox: '0 0 ' + W + ' ' + H }, parent);
    const max = Math.max.apply(null, opts.values.filter(isNum).concat([0])) || 1;
    opts.labels.forEach((label, i) => {
      const yy = T + row * i;
      const v = opts.values[i];
      svg('text', { x: L - 8, y: yy + row / 2 + 4, 'text-anchor': 'end' }, s,
        label.length > 22 ? label.slice(0, 21) + '…' : label);
      if (isNum(v) && v > 0) {
        const r = svg('rect', { x: L, y: yy + 3, width: (W - L - R) * v / max, height: row - 6, fill: opts.color }, s);
        svg('title', {}, r, label + ': ' + opts.notes[i]);
      }
      svg('text', { x: L + (W - L - R) * (isNum(v) ? v : 0) / max + 6, y: yy + row / 2 + 4 }, s, opts.notes[i]);
    });
    svg('line', { class: 'axis', x1: L, x2: L, y1: T, y2: T + row * opts.labels.length }, s);
    svg('text', { x: L, y: H - 6 }, s, opts.xlabel);
  }

  // Track length: summary's before/after extension, else the model's own.
  {
    const p = panel('Track length histogram');
    const series = [];
    const before = summary.track_length_histogram_before_extension;
    const after = summary.track_length_histogram_after_extension;
    if (Array.isArray(before)) series.push({ name: 'before extension', bins: before, color: '#8aa4d6' });
    if (Array.isArray(after)) series.push({ name: 'after extension', bins: after, color: '#2f6fdf' });
    if (!series.length && Array.isArray(stats.track_length_histogram) && stats.track_length_histogram.length) {
      series.push({ name: 'final model', bins: stats.track_length_histogram, color: '#2f6fdf' });
    }
    let maxLen = 0, minLen = Infinity;
    for (const se of series) for (const b of se.bins) { maxLen = Math.max(maxLen, b[0]); minLen = Math.min(minLen, b[0]); }
    if (!series.length || maxLen === 0) {
      empty(p, 'No track lengths (no points and none in summary.json).');
    } else {
      // Long tails go into one last bin so the common lengths stay readable.
      const cap = Math.min(maxLen, minLen + 39);
      const categories = [];
      for (let l = minLen; l <= cap; ++l) categories.push(l === cap && cap < maxLen ? cap + '+' : String(l));
      for (const se of series) {
        se.values = categories.map(() => 0);
        for (const b of se.bins) se.values[Math.min(b[0], cap) - minLen] += b[1];
      }
      barChart(p, { categories, series, xlabel: 'track length (images)', ylabel: 'points',
        tooltip: (i) => 'length ' + categories[i] });
    }
  }
  // Reprojection error by stage. Extension adds observations at the points'
  // projections, so the model's mean error rises there; a refinement stage is
  // judged by the error of the observations it kept, before and after it.
  {
    const p = panel('Reprojection error by stage');
    const byStage = Array.isArray(summary.reprojection_error) ? summary.reprojection_error : [];
    const perStage = Array.isArray(summary.reprojection_error_per_iteration)
      ? summary.reprojection_error_per_iteration.map((v) => (isNum(v) ? v : null)) : [];
    if (byStage.some((e) => isNum(e.mean_px))) {
      stageErrors(p, byStage);
    } else if (perStage.some(isNum)) {
      lineChart(p, { values: perStage, x0: 1, xlabel: 'stage', ylabel: 'mean error (px)', color: '#e0772f' });
    } else {
      empty(p, 'Not in summary.json.');
    }
  }
  function stageErrors(p, entries) {
    const same = (e) => (e.same_observations && isNum(e.same_observations.count) ? e.same_observations : null);
    const series = [{ name: 'all observations of the model', color: '#e0772f',
      values: entries.map((e) => e.mean_px) }];
    if (entries.some(same)) {
      series.unshift({ name: 'kept observations, before the stage', color: '#c9c2b8',
        values: entries.map((e) => (same(e) ? same(e).before_px : null)) });
      series.push({ name: 'kept observations, after the stage', color: '#2f6fdf',
        values: entries.map((e) => (same(e) ? same(e).after_px : null)) });
    }
    barChart(p, { categories: entries.map((e) => e.stage), series, xlabel: 'stage', ylabel: 'mean error (px)',
      tooltip: (i) => entries[i].stage });
    const table = el('table', { class: 'stages' }, p);
    const head = el('tr', {}, el('thead', {}, table));
    for (const h of ['stage', 'observations', 'change', 'mean error', 'kept observations: before → after']) {
      el('th', {}, head, h);
    }
    const body = el('tbody', {}, table);
    entries.forEach((e, i) => {
      const row = el('tr', {}, body);
      el('td', {}, row, e.stage);
      el('td', {}, row, fmt(e.observations));
      let change = '';
      if (isNum(e.observations_added)) change = '+' + fmt(e.observations_added) + ' added';
      else if (i > 0 && isNum(e.observations) && isNum(entries[i - 1].observations)) {
        const d = e.observations - entries[i - 1].observations;
        change = (d >= 0 ? '+' : '−') + fmt(Math.abs(d));
      }
      el('td', {}, row, change);
      el('td', {}, row, isNum(e.mean_px) ? fmt(e.mean_px, 3) + ' px' : '–');
      const s = same(e);
      el('td', {}, row, s ? fmt(s.before_px, 3) + ' → ' + fmt(s.after_px, 3) + ' px on ' + fmt(s.count) : '');
    });
  }
  {
    const p = panel('Stage timings');
    if (!stages.length) {
      empty(p, 'Not in summary.json.');
    } else {
      hbarChart(p, {
        labels: stages.map((st) => String(st.name)),
        values: stages.map((st) => st.wall_seconds),
        notes: stages.map((st) => (isNum(st.wall_seconds) ? fmt(st.wall_seconds, 1) + ' s' : '– s') +
          (isNum(st.cpu_seconds) ? ' · ' + fmt(st.cpu_seconds, 1) + ' CPU-s' : '') +
          (isNum(st.peak_rss_mb) ? ' · ' + fmt(st.peak_rss_mb, 0) + ' MB peak' : '')),
        color: '#2f9f7f',
        xlabel: 'wall time (total ' + fmt(totalSeconds, 1) + ' s)' + (peakRss > 0 ? ', peak memory ' + fmt(peakRss, 0) + ' MB' : ''),
      });
    }
  }
  {
    const p = panel('Observations per image');
    const images = data.images || [];
    if (!images.length) {
      empty(p, 'No registered images.');
    } else {
      barChart(p, {
        categories: images.map((im) => im.id),
        series: [{ name: 'observations', values: images.map((im) => im.observations), color: '#7a5bd0' }],
        xlabel: 'image id', ylabel: 'observations',
        tooltip: (i) => images[i].name + ' (id ' + images[i].id + ', ' + fmt(images[i].keypoints) + ' keypoints)',
      });
    }
  }
  {
    // Each camera's starting focal length and its source (EXIF, the default
    // guess or --camera-params), as the initial stage recorded it.
    const cameras = Array.isArray(summary.camera_setup) ? summary.camera_setup : [];
    if (cameras.length) {
      const p = panel('Camera setup');
      const table = el('table', { class: 'stages' }, p);
      const head = el('tr', {}, el('thead', {}, table));
      for (const h of ['camera', 'size', 'images', 'starting focal length', 'source', 'from']) {
        el('th', {}, head, h);
      }
      const body = el('tbody', {}, table);
      for (const c of cameras) {
        const row = el('tr', {}, body);
        el('td', {}, row, String(c.camera_id));
        el('td', {}, row, isNum(c.width) && isNum(c.height) ? c.width + '×' + c.height : '–');
        el('td', {}, row, fmt(c.images));
        el('td', {}, row, isNum(c.focal_px) ? fmt(c.focal_px, 1) + ' px' : '–');
        el('td', {}, row, String(c.focal_source || ''));
        // Models often repeat the make ("Canon" + "Canon EOS 6D").
        const make = String(c.exif_make || ''), model = String(c.exif_model || '');
        const device = model.toLowerCase().startsWith(make.toLowerCase()) ? model
          : [make, model].filter((v) => v).join(' ');
        el('td', {}, row, c.exif_image ? c.exif_image + (device ? ' (' + device + ')' : '') : '');
      }
    }
  }
  if (summary.options !== undefined) {
    const p = el('section', { class: 'panel' }, main);
    const d = el('details', {}, p);
    el('summary', {}, d, 'Options used');
    el('pre', {}, d, JSON.stringify(summary.options, null, 2));
  }
  el('footer', {}, document.body, 'Interactive view uses three.js ' + data.three_version +
    ' (MIT License), embedded in this file.');

  root.setAttribute('data-report-status', status);
})();
