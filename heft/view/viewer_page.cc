// The viewer page: plain HTML + JS over three.js r111 (global THREE, from
// Debian's libjs-three, served by ServeViewer). MuJoCo is Z-up; the scene
// is too (camera.up = +Z).
#include <string>

#include "heft/view/viewer.h"

namespace heft {

const std::string& ViewerPageHtml() {
  static const std::string kPage = R"HTML(<!doctype html>
<html><head><meta charset="utf-8"><title>heft-view loading</title>
<style>
  html, body { margin: 0; height: 100%; background: #1e2226; color: #dde; font: 13px sans-serif; overflow: hidden; }
  #view { position: absolute; top: 0; left: 0; right: 0; bottom: 44px; }
  #bar { position: absolute; left: 0; right: 0; bottom: 0; height: 44px; display: flex; align-items: center;
         gap: 10px; padding: 0 10px; background: #15181b; box-sizing: border-box; }
  #slider { flex: 1; }
  #legend { position: absolute; top: 8px; left: 10px; line-height: 1.5; pointer-events: none; }
  #legend .swatch { display: inline-block; width: 10px; height: 10px; margin-right: 5px; }
  #msg { position: absolute; top: 40%; width: 100%; text-align: center; font-size: 16px; }
  button { width: 64px; }
</style></head>
<body>
<div id="view"></div>
<div id="legend"></div>
<div id="msg">loading scene.json...</div>
<div id="bar">
  <button id="play">play</button>
  <input id="slider" type="range" min="0" max="0" value="0" step="1">
  <span id="time">0.00 s</span>
  <span id="cap"></span>
</div>
<script src="/three/three.min.js"></script>
<script src="/three/OrbitControls.js"></script>
<script>
"use strict";
const params = new URLSearchParams(location.search);
const kTrackColors = [0x4a90d9, 0xe8743b, 0x6cc070, 0xc070c0];
const kMetersPerKg = 0.02;   // arrow length per kg of load on one hand
const kGravity = 9.81;
let framesDrawn = 0;

function fail(text) {
  document.getElementById('msg').textContent = text;
  document.title = 'heft-view error: ' + text;
}
window.onerror = function (m) { fail(String(m)); };

// A group holding one MJCF geom, in its body's frame.
function makeGeom(g, material) {
  const s = g.size;
  let obj = null;
  if (g.type === 'sphere') {
    obj = new THREE.Mesh(new THREE.SphereBufferGeometry(s[0], 16, 12), material);
  } else if (g.type === 'ellipsoid') {
    obj = new THREE.Mesh(new THREE.SphereBufferGeometry(1, 16, 12), material);
    obj.scale.set(s[0], s[1], s[2]);
  } else if (g.type === 'box') {
    obj = new THREE.Mesh(new THREE.BoxBufferGeometry(2 * s[0], 2 * s[1], 2 * s[2]), material);
  } else if (g.type === 'cylinder' || g.type === 'capsule') {
    // MuJoCo's axis is local z; three's cylinder axis is y.
    obj = new THREE.Group();
    const body = new THREE.Mesh(new THREE.CylinderBufferGeometry(s[0], s[0], 2 * s[1], 16), material);
    body.rotation.x = Math.PI / 2;
    obj.add(body);
    if (g.type === 'capsule') {
      for (const z of [-s[1], s[1]]) {
        const cap = new THREE.Mesh(new THREE.SphereBufferGeometry(s[0], 16, 10), material);
        cap.position.z = z;
        obj.add(cap);
      }
    }
  } else {
    return null;  // plane, mesh, hfield: not drawn
  }
  obj.position.set(g.pos[0], g.pos[1], g.pos[2]);
  obj.quaternion.set(g.quat[1], g.quat[2], g.quat[3], g.quat[0]);
  return obj;
}

function main(scene) {
  const robot = scene.robot;
  const tracks = scene.tracks;
  const numFrames = Math.max.apply(null, tracks.map(t => t.frames));
  const nbody = robot.bodies.length;
  const showCollision = params.get('collision') === '1';
  const overlay = params.get('overlay') === '1';
  // Draw the visual geoms; the collision ones (group 3) only if asked or if
  // there is nothing else.
  let geoms = robot.geoms.filter(g => g.body !== 0);
  const visual = geoms.filter(g => g.group !== 3);
  if (!showCollision && visual.length > 0) geoms = visual;

  const container = document.getElementById('view');
  let renderer;
  try {
    renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  } catch (e) {
    fail('WebGL is not available in this browser: ' + e.message);
    return;
  }
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(container.clientWidth, container.clientHeight);
  renderer.setClearColor(0x1e2226);
  container.appendChild(renderer.domElement);

  const world = new THREE.Scene();
  world.add(new THREE.HemisphereLight(0xffffff, 0x404050, 0.75));
  const sun = new THREE.DirectionalLight(0xffffff, 0.6);
  sun.position.set(3, -4, 6);
  world.add(sun);
  const grid = new THREE.GridHelper(20, 40, 0x555a60, 0x33383d);
  grid.rotation.x = Math.PI / 2;  // into the XY plane (Z-up)
  world.add(grid);

  const camera = new THREE.PerspectiveCamera(40, container.clientWidth / container.clientHeight, 0.05, 100);
  camera.up.set(0, 0, 1);
  const lateral = overlay ? 0 : 1.0;   // metres between tracks, along -Y
  const spread = (tracks.length - 1) * lateral;
  camera.position.set(3.4, -spread / 2 - 1.4, 1.4);  // front-left of the robots (they face +X)
  const controls = new THREE.OrbitControls(camera, renderer.domElement);
  controls.target.set(0, -spread / 2, 0.75);
  controls.update();

  // Per track: one group per body, the geoms under it, and two arrows.
  const legend = document.getElementById('legend');
  const views = tracks.map((t, i) => {
    const color = kTrackColors[i % kTrackColors.length];
    const material = new THREE.MeshLambertMaterial({ color: color, transparent: overlay && i > 0,
                                                     opacity: overlay && i > 0 ? 0.6 : 1 });
    const root = new THREE.Group();
    root.position.y = -i * lateral;
    world.add(root);
    const bodies = [];
    for (let b = 0; b < nbody; ++b) {
      const g = new THREE.Group();
      root.add(g);
      bodies.push(g);
    }
    for (const g of geoms) {
      const obj = makeGeom(g, material);
      if (obj) bodies[g.body].add(obj);
    }
    const arrows = robot.payload_bodies.map(() => {
      const a = new THREE.ArrowHelper(new THREE.Vector3(0, 0, -1), new THREE.Vector3(), 0.3, 0xff3030, 0.08, 0.05);
      a.visible = false;
      root.add(a);
      return a;
    });
    const row = document.createElement('div');
    const hex = '#' + color.toString(16).padStart(6, '0');
    let text = t.label;
    if (t.load_kg >= 0) text += ' (' + t.load_kg + ' kg' + (t.completed ? '' : ', terminated at frame ' + (t.frames - 1)) + ')';
    row.innerHTML = '<span class="swatch" style="background:' + hex + '"></span>';
    row.appendChild(document.createTextNode(text));
    legend.appendChild(row);
    return { track: t, root: root, bodies: bodies, arrows: arrows };
  });
  const capRow = document.createElement('div');
  legend.appendChild(capRow);
  document.getElementById('msg').textContent = '';

  // The current window's cap (Eq. window_load_sample), or null.
  function capAt(clipFrame) {
    if (!scene.caps) return null;
    const w = Math.floor(clipFrame / scene.fps / scene.caps.window_s + 1e-9);
    const cap = w < scene.caps.cap_kg.length ? scene.caps.cap_kg[w] : scene.caps.global_cap_kg;
    return { window: w, cap: cap, labeled: w < scene.caps.cap_kg.length };
  }

  const slider = document.getElementById('slider');
  const playButton = document.getElementById('play');
  slider.max = String(numFrames - 1);
  let frame = 0;
  let playing = params.get('play') === '1';
  let last = null;
  const center = new THREE.Vector3();

  function setFrame(f) {
    frame = Math.max(0, Math.min(numFrames - 1, f));
    const fi = Math.floor(frame);
    slider.value = String(fi);
    document.getElementById('time').textContent = (fi / scene.fps).toFixed(2) + ' s  frame ' + fi + '/' + (numFrames - 1);
    const ref = tracks[0];
    const cap = capAt(ref.first_clip_frame + fi);
    let capText = cap ? 'window ' + cap.window + ' cap ' + cap.cap + ' kg' + (cap.labeled ? '' : ' (global)')
                      : 'no caps file';
    // The load a rollout carries now (left + right), from its recorded forces.
    const loaded = tracks.find(t => t.wrist_force);
    if (loaded) {
      const k = Math.min(fi, loaded.frames - 1), w = loaded.wrist_force;
      const kg = side => Math.hypot(w[6 * k + 3 * side], w[6 * k + 3 * side + 1], w[6 * k + 3 * side + 2]) / kGravity;
      capText += ' | load ' + kg(0).toFixed(1) + ' + ' + kg(1).toFixed(1) + ' kg';
    }
    document.getElementById('cap').textContent = capText;
    capRow.textContent = cap ? 'caps: ' + scene.caps.source : '';
    center.set(0, 0, 0);
    for (const v of views) {
      const t = v.track;
      const k = Math.min(fi, t.frames - 1);  // a terminated rollout holds its last frame
      for (let b = 1; b < nbody; ++b) {
        const p = 3 * (k * nbody + b), q = 4 * (k * nbody + b);
        v.bodies[b].position.set(t.body_pos[p], t.body_pos[p + 1], t.body_pos[p + 2]);
        v.bodies[b].quaternion.set(t.body_quat[q + 1], t.body_quat[q + 2], t.body_quat[q + 3], t.body_quat[q]);
      }
      robot.payload_bodies.forEach((b, side) => {
        const a = v.arrows[side];
        const p = 3 * (k * nbody + b);
        let dir = new THREE.Vector3(0, 0, -1), kg = 0, color = 0xffd030;
        if (t.wrist_force) {
          // The recorded force on this hand (N), drawn as kg of load.
          const f = new THREE.Vector3().fromArray(t.wrist_force, 6 * k + 3 * side);
          kg = f.length() / kGravity;
          if (kg > 1e-6) dir = f.normalize();
          color = 0xff3030;
        } else if (cap) {
          kg = cap.cap / 2;  // the window's cap, split evenly
        }
        a.visible = kg > 1e-6;
        a.position.set(t.body_pos[p], t.body_pos[p + 1], t.body_pos[p + 2]);
        a.setDirection(dir);
        a.setLength(Math.max(0.05, kMetersPerKg * kg), 0.06, 0.04);
        a.setColor(new THREE.Color(color));
      });
      const r = 3 * (k * nbody + 1);
      center.x += t.body_pos[r] / views.length;
      center.y += (t.body_pos[r + 1] - (overlay ? 0 : views.indexOf(v) * lateral)) / views.length;
    }
    // Follow the robots: move target and camera together.
    const delta = new THREE.Vector3(center.x - controls.target.x, center.y - controls.target.y, 0);
    controls.target.add(delta);
    camera.position.add(delta);
  }

  playButton.onclick = () => { playing = !playing; last = null; };
  slider.oninput = () => setFrame(Number(slider.value));
  window.addEventListener('keydown', e => { if (e.key === ' ') { playing = !playing; last = null; e.preventDefault(); } });
  window.addEventListener('resize', () => {
    camera.aspect = container.clientWidth / container.clientHeight;
    camera.updateProjectionMatrix();
    renderer.setSize(container.clientWidth, container.clientHeight);
  });

  setFrame(0);
  let lastStep = -1;
  function step(now) {
    if (playing) {
      if (last !== null) {
        const next = frame + (now - last) / 1000 * scene.fps;
        if (next >= numFrames - 1) {
          setFrame(params.get('loop') === '0' ? numFrames - 1 : 0);
          if (params.get('loop') === '0') playing = false;
        } else {
          setFrame(next);
        }
      }
      last = now;
    }
    playButton.textContent = playing ? 'pause' : 'play';
    controls.update();
    renderer.render(world, camera);
    ++framesDrawn;
    lastStep = performance.now();
    document.title = 'heft-view ok frames_drawn=' + framesDrawn + ' frame=' + Math.floor(frame) + '/' + (numFrames - 1) +
        ' tracks=' + tracks.length + ' geoms=' + geoms.length;
  }
  function tick(now) {
    step(now);
    requestAnimationFrame(tick);
  }
  requestAnimationFrame(tick);
  // Where the browser gives no animation frames (headless --dump-dom, some
  // background tabs), a timer keeps playback going.
  setInterval(() => { if (performance.now() - lastStep > 100) step(performance.now()); }, 50);
}

fetch('/scene.json').then(r => {
  if (!r.ok) throw new Error('scene.json: HTTP ' + r.status);
  return r.json();
}).then(main).catch(e => fail(e.message));
</script>
</body></html>
)HTML";
  return kPage;
}

}  // namespace heft
