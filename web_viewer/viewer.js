// UMSD Live viewer: input and styled skeletons side by side, live from the server's /ws.
// Wire format (JSON): hello {styles, stylizer, avatars}, skeleton {joints, parents, offsets (cm)},
// pose {avatar, seq, lat_ms, fps, style, stale, rot (J*4, w x y z), root (cm), in_rot, in_root},
// avatars, stats, ack, error. Controls go back as {op: "style"|"strength"|..., ...}.
// Views: sticks (two skeletons), avatar (the styled motion on a VRM, vrm_view.js, the input as a
// ghost skeleton) or two avatars. It renders only when something changed (a new frame, the
// camera, a BVH playing) and not at all while the page is hidden.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { BVHLoader } from 'three/addons/loaders/BVHLoader.js';
import { AvatarView, parseVrm } from './vrm_view.js';

const $ = (id) => document.getElementById(id);
const SIDE_CM = 70; // each skeleton this far left/right of the centre

const ui = {
  skeleton: null, avatar: null, avatars: [], styles: [], stylizer: '', latest: {}, drawnSeq: -1,
  arrivals: [], received: 0, lastLatency: null, errors: [], bvh: null, connected: false, connects: 0,
  contactFrames: 0, renders: 0, mode: 'avatar', vrm: null, outputs: [], recording: null, recordings: [],
  acks: [], serverErrors: [], uploads: [],
};
window.addEventListener('error', (e) => ui.errors.push(String(e.message || e)));
window.addEventListener('unhandledrejection', (e) => ui.errors.push(String(e.reason)));

// ---- scene ------------------------------------------------------------------------------
const canvas = $('view');
let renderer = null;
// Software WebGL (SwiftShader, llvmpipe: no GPU) draws every pixel on the CPU, where 4x MSAA
// about doubles a frame's cost (benchmarks/bench_viewer_cpu.py): off there. ?aa=1 / ?aa=0 forces it.
function softwareGl() {
  try {
    const gl = document.createElement('canvas').getContext('webgl2');
    const ext = gl && gl.getExtension('WEBGL_debug_renderer_info');
    const name = ext ? String(gl.getParameter(ext.UNMASKED_RENDERER_WEBGL)) : '';
    if (gl) { const lose = gl.getExtension('WEBGL_lose_context'); if (lose) lose.loseContext(); }
    return /swiftshader|llvmpipe|softpipe|software/i.test(name);
  } catch (e) { return false; }
}
const aaParam = new URLSearchParams(location.search).get('aa');
ui.softwareGl = softwareGl();
ui.antialias = aaParam === null ? !ui.softwareGl : aaParam === '1';
try {
  renderer = new THREE.WebGLRenderer({ canvas, antialias: ui.antialias, preserveDrawingBuffer: true });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
} catch (e) {
  ui.errors.push('WebGL unavailable: ' + e.message);
  $('msg').textContent = 'WebGL is not available in this browser: ' + e.message;
}
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x14171c);
const camera = new THREE.PerspectiveCamera(40, 1, 1, 10000);
camera.position.set(0, 130, 380);
const controls = renderer ? new OrbitControls(camera, canvas) : null;
if (controls) { controls.target.set(0, 85, 0); controls.update(); }
const grid = new THREE.GridHelper(800, 16, 0x3a4350, 0x262c35);
scene.add(grid);

class SkeletonView {
  constructor(color, x) {
    this.x = x;
    this.color = color;
    this.group = new THREE.Group();
    scene.add(this.group);
    this.dotGroup = new THREE.Group(); // outside the group: the dots stay under an avatar too
    scene.add(this.dotGroup);
    this.positions = null; // (J, 3) world, cm, after the display offset
  }
  build(parents) {
    this.parents = parents;
    const J = parents.length;
    this.lineGeo = new THREE.BufferGeometry();
    this.lineGeo.setAttribute('position', new THREE.BufferAttribute(new Float32Array((J - 1) * 6), 3));
    this.lines = new THREE.LineSegments(this.lineGeo, new THREE.LineBasicMaterial({ color: this.color }));
    this.joints = new THREE.InstancedMesh(new THREE.SphereGeometry(2.4, 10, 8),
      new THREE.MeshBasicMaterial({ color: this.color }), J);
    this.group.clear();
    this.dotGroup.clear();
    this.group.add(this.lines, this.joints);
    // a flat dot on the floor under each planted foot joint (the grounding stage's contacts)
    this.dots = CONTACT_JOINTS.map(() => {
      const d = new THREE.Mesh(new THREE.CircleGeometry(3.2, 20),
        new THREE.MeshBasicMaterial({ color: 0x3ddc84, transparent: true, opacity: 0.85 }));
      d.rotation.x = -Math.PI / 2;
      d.visible = false;
      this.dotGroup.add(d);
      return d;
    });
  }
  // contacts: 4 booleans (Foot_L, Toes_L, Foot_R, Toes_R) or null
  showContacts(contacts) {
    if (!this.dots || !this.positions) return;
    CONTACT_JOINTS.forEach((j, k) => {
      const on = !!(contacts && contacts[k]);
      this.dots[k].visible = on;
      if (on) this.dots[k].position.set(this.positions[j][0], 0.3, this.positions[j][2]);
    });
  }
  // rot: flat J*4 (w, x, y, z) local, joint 0 world; root: Hips position (cm)
  update(skel, rot, root, inPlace) {
    const J = skel.parents.length;
    const wq = new Array(J), wp = new Array(J);
    const off = new THREE.Vector3();
    for (let j = 0; j < J; j++) {
      const q = new THREE.Quaternion(rot[4 * j + 1], rot[4 * j + 2], rot[4 * j + 3], rot[4 * j]);
      const p = skel.parents[j];
      if (p < 0) {
        wq[j] = q;
        wp[j] = new THREE.Vector3(root[0], root[1], root[2]);
      } else {
        wq[j] = wq[p].clone().multiply(q);
        off.set(skel.offsets[3 * j], skel.offsets[3 * j + 1], skel.offsets[3 * j + 2]).applyQuaternion(wq[p]);
        wp[j] = wp[p].clone().add(off);
      }
    }
    const dx = this.x - (inPlace ? root[0] : 0), dz = inPlace ? -root[2] : 0;
    const pos = this.lineGeo.attributes.position.array;
    const m = new THREE.Matrix4();
    this.positions = wp.map((v) => [v.x + dx, v.y, v.z + dz]);
    let k = 0;
    for (let j = 0; j < J; j++) {
      const [x, y, z] = this.positions[j];
      m.makeTranslation(x, y, z);
      this.joints.setMatrixAt(j, m);
      const p = skel.parents[j];
      if (p < 0) continue;
      pos.set(this.positions[p], 6 * k);
      pos.set(this.positions[j], 6 * k + 3);
      k++;
    }
    this.lineGeo.attributes.position.needsUpdate = true;
    this.joints.instanceMatrix.needsUpdate = true;
    this.lineGeo.computeBoundingSphere();
  }
}
const CONTACT_JOINTS = [15, 16, 19, 20]; // Foot_L, Toes_L, Foot_R, Toes_R on the canonical skeleton
const inputView = new SkeletonView(0x6fa8dc, -SIDE_CM);
const styledView = new SkeletonView(0xf6a04d, SIDE_CM);
const styledAvatar = new AvatarView(scene, SIDE_CM);
const inputAvatar = new AvatarView(scene, -SIDE_CM);
scene.add(new THREE.HemisphereLight(0xffffff, 0x334455, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(150, 300, 250);
scene.add(sun);

// ---- BVH files (written by the project, or any BVH three.js reads) ------------------------
const bvhGroup = new THREE.Group();
bvhGroup.position.set(0, 0, 0); // between the live pair; 'in place' applies to it too
scene.add(bvhGroup);
let mixer = null, bvhRoot = null;
function loadBvhText(text, name) {
  try {
    const result = new BVHLoader().parse(text);
    // BVHLoader adds a joint's OFFSET to its position channels; the project's reader (and
    // Blender) take position channels as the joint's whole translation, so the root would
    // stand twice as high. Subtract each animated bone's rest offset from its track.
    const withPos = new Set();
    let joint = null;
    for (const line of text.split('\n', 4000)) {
      const t = line.trim().split(/\s+/);
      if (t[0] === 'ROOT' || t[0] === 'JOINT') joint = t.slice(1).join(' ');
      else if (t[0] === 'CHANNELS' && joint && /position/i.test(line)) withPos.add(joint);
      else if (t[0] === 'MOTION') break;
    }
    for (const track of result.clip.tracks) {
      if (!track.name.endsWith('.position')) continue;
      const name = track.name.slice(0, -'.position'.length);
      const bone = result.skeleton.getBoneByName(name);
      if (!bone || !withPos.has(name)) continue;
      const v = track.values;
      for (let i = 0; i < v.length; i += 3) { v[i] -= bone.position.x; v[i + 1] -= bone.position.y; v[i + 2] -= bone.position.z; }
    }
    bvhGroup.clear();
    const root = result.skeleton.bones[0];
    bvhGroup.add(root);
    bvhRoot = root;
    const helper = new THREE.SkeletonHelper(root);
    helper.material.color = new THREE.Color(0x7ed491);
    helper.material.linewidth = 2;
    bvhGroup.add(helper);
    mixer = new THREE.AnimationMixer(root);
    mixer.clipAction(result.clip).play();
    ui.bvh = { name, bones: result.skeleton.bones.length, duration: result.clip.duration,
      tracks: result.clip.tracks.length, error: null };
    $('bvh-legend').hidden = false;
    $('bvh-name').textContent = `${name} (${result.clip.duration.toFixed(1)} s)`;
  } catch (e) {
    ui.bvh = { name, error: String(e.message || e) };
    ui.errors.push('BVH: ' + ui.bvh.error);
    $('msg').textContent = `could not load ${name}: ${ui.bvh.error}`;
  }
}
$('bvh-file').addEventListener('change', async (ev) => {
  const f = ev.target.files[0];
  if (f) loadBvhText(await f.text(), f.name);
});

// ---- connection -----------------------------------------------------------------------------
let ws = null, retryMs = 500;
function connect() {
  ws = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`);
  ws.onopen = () => { ui.connected = true; ui.connects++; retryMs = 500; setConn(true); };
  ws.onclose = () => {
    ui.connected = false;
    setConn(false);
    setTimeout(connect, retryMs); // reconnect after a server restart
    retryMs = Math.min(5000, retryMs * 1.5);
  };
  ws.onmessage = (ev) => {
    let msg;
    try { msg = JSON.parse(ev.data); } catch (e) { return; }
    handle(msg);
  };
}
function setConn(on) {
  $('conn').textContent = on ? 'connected' : 'reconnecting…';
  $('conn').className = 'badge ' + (on ? 'on' : 'off');
}
function send(obj) { if (ws && ws.readyState === 1) ws.send(JSON.stringify(obj)); }

function handle(msg) {
  switch (msg.type) {
    case 'hello':
      ui.styles = msg.styles; ui.stylizer = msg.stylizer;
      fillSelect($('style'), msg.styles);
      $('stylizer').textContent = msg.stylizer === 'passthrough'
        ? 'stylizer: pass-through (no model loaded: output = input)' : `stylizer: ${msg.stylizer}`;
      setAvatars(msg.avatars);
      ui.outputs = msg.outputs || [];
      $('outputs').textContent = ui.outputs.length ? 'output → ' + ui.outputs.join(' · ') : 'output → none';
      fillSelect($('blend-a'), msg.styles); fillSelect($('blend-b'), msg.styles);
      if (msg.styles.length > 1 && $('blend-b').value === $('blend-a').value) $('blend-b').value = msg.styles[1];
      setRecording(msg.recording || null);
      break;
    case 'skeleton':
      ui.skeleton = msg;
      inputView.build(msg.parents);
      styledView.build(msg.parents);
      break;
    case 'avatars': setAvatars(msg.avatars); break;
    case 'pose':
      ui.latest[msg.avatar] = msg;
      if (!ui.avatar) { ui.avatar = msg.avatar; }
      if (msg.avatar === ui.avatar) {
        ui.received++;
        ui.arrivals.push(performance.now());
        ui.lastLatency = msg.lat_ms;
        requestRender();
      }
      break;
    case 'error':
      ui.serverErrors.push(msg.error);
      if (msg.op === 'upload') ui.uploads.push(msg);
      $('msg').textContent = 'server: ' + msg.error;
      if (msg.op === 'record') setRecording(null);
      break;
    case 'ack': ui.acks.push(msg); if (msg.op === 'upload') ui.uploads.push(msg); $('msg').textContent = ''; onAck(msg); break;
    default: break;
  }
}
function fillSelect(sel, values, current) {
  const keep = current ?? sel.value;
  sel.innerHTML = '';
  for (const v of values) { const o = document.createElement('option'); o.value = o.textContent = v; sel.appendChild(o); }
  if (values.includes(keep)) sel.value = keep;
}
function setAvatars(list) {
  ui.avatars = list;
  const names = list.map((a) => a.avatar);
  if (!names.includes(ui.avatar)) ui.avatar = names[0] || null;
  fillSelect($('avatar'), names, ui.avatar);
  syncAvatarUi();
}
function syncAvatarUi() {
  const a = ui.avatars.find((x) => x.avatar === ui.avatar);
  $('test-signal').hidden = !(a && a.test_signal);
  if (a) {
    if (ui.styles.includes(a.style)) $('style').value = a.style;
    $('strength').value = a.strength;
    $('strength-val').textContent = Number(a.strength).toFixed(2);
  }
}
$('avatar').addEventListener('change', (e) => { ui.avatar = e.target.value; ui.arrivals = []; syncAvatarUi(); });
$('ground').addEventListener('change', (e) => send({ op: 'ground', avatar: ui.avatar || '*', on: e.target.checked }));
$('style').addEventListener('change', (e) => send({ op: 'style', avatar: ui.avatar || '*', style: e.target.value, crossfade: 0.5 }));
let strengthTimer = null;
$('strength').addEventListener('input', (e) => {
  $('strength-val').textContent = Number(e.target.value).toFixed(2);
  clearTimeout(strengthTimer); // at most one control message per 50 ms while dragging
  strengthTimer = setTimeout(() => send({ op: 'strength', avatar: ui.avatar || '*', value: Number(e.target.value) }), 50);
});

// ---- render loop ----------------------------------------------------------------------------
const clock = new THREE.Clock();
function resize() {
  const w = window.innerWidth, h = window.innerHeight;
  if (renderer) renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

// Render only when something changed: a new frame of the shown avatar, the camera, the window,
// the view; continuously only while a BVH plays. Hidden pages render nothing (and
// requestAnimationFrame is not even asked), so a background tab costs the server nothing.
let rafPending = false;
function requestRender() {
  if (rafPending || document.hidden) return;
  rafPending = true;
  requestAnimationFrame(frame);
}
document.addEventListener('visibilitychange', () => { if (!document.hidden) requestRender(); });
if (controls) controls.addEventListener('change', requestRender);
window.addEventListener('resize', requestRender);

function frame() {
  rafPending = false;
  const dt = clock.getDelta();
  if (mixer) {
    mixer.update(dt);
    if ($('in-place').checked && bvhRoot) { bvhRoot.position.x = 0; bvhRoot.position.z = 0; }
    requestRender();
  }
  const msg = ui.avatar ? ui.latest[ui.avatar] : null;
  if (msg && ui.skeleton && msg.seq !== ui.drawnSeq) {
    const inPlace = $('in-place').checked;
    inputView.update(ui.skeleton, msg.in_rot, msg.in_root, inPlace);
    styledView.update(ui.skeleton, msg.rot, msg.root, inPlace);
    if (ui.mode !== 'sticks') styledAvatar.update(ui.skeleton, msg.rot, msg.root, inPlace, msg.seq);
    if (ui.mode === 'avatars') inputAvatar.update(ui.skeleton, msg.in_rot, msg.in_root, inPlace, msg.seq);
    const contacts = $('contacts').checked ? msg.contacts : null;
    styledView.showContacts(contacts);
    if (contacts && contacts.some(Boolean)) ui.contactFrames += 1;
    ui.drawnSeq = msg.seq;
    $('stale').hidden = !msg.stale;
    $('style-name').textContent = `(${msg.style}, strength ${Number(msg.strength).toFixed(2)})`;
  }
  if (renderer) renderer.render(scene, camera);
  ui.renders++;
}
// the readouts need no render: twice a second
setInterval(() => {
  const t = performance.now();
  while (ui.arrivals.length && ui.arrivals[0] < t - 1000) ui.arrivals.shift();
  $('fps').textContent = ui.arrivals.length ? String(ui.arrivals.length) : '–';
  $('latency').textContent = ui.lastLatency == null ? '–' : ui.lastLatency.toFixed(2);
}, 500);

// ---- VRM avatars ------------------------------------------------------------------------------
async function loadVrmBuffer(buffer, name) {
  try {
    const a = await parseVrm(buffer, name);
    styledAvatar.set(a.vrm, a.version, name);
    const b = await parseVrm(buffer, name); // the input's copy: a second parse, drawn translucent
    inputAvatar.set(b.vrm, b.version, name, true);
    ui.vrm = { name, version: a.version, bones: Object.keys(styledAvatar.readBack().normalized).length, error: null };
    $('vrm-name').textContent = `· ${name} (VRM ${a.version === '0' ? '0.x' : '1.0'})`;
    ui.drawnSeq = -1; // pose it with the newest frame now
    applyMode();
  } catch (e) {
    ui.vrm = { name, error: String(e.message || e) };
    $('msg').textContent = `could not load ${name}: ${ui.vrm.error}`;
  }
  return ui.vrm;
}
async function loadVrmUrl(url) {
  const r = await fetch(url);
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
  return loadVrmBuffer(await r.arrayBuffer(), url.split('/').pop());
}
function applyMode() {
  ui.mode = $('mode').value;
  const avatar = ui.mode !== 'sticks';
  styledView.group.visible = !avatar;
  inputView.group.visible = ui.mode !== 'avatars';
  styledAvatar.visible = avatar;
  inputAvatar.visible = ui.mode === 'avatars';
  ui.drawnSeq = -1;
  requestRender();
}
$('mode').addEventListener('change', applyMode);
$('vrm-builtin').addEventListener('change', (e) => { if (e.target.value) loadVrmUrl(e.target.value); });
$('vrm-file').addEventListener('change', async (ev) => {
  const f = ev.target.files[0];
  if (f) { $('vrm-builtin').value = ''; await loadVrmBuffer(await f.arrayBuffer(), f.name); }
});
// drag and drop: a .vrm becomes the avatar, a .bvh plays between the two
window.addEventListener('dragover', (e) => { e.preventDefault(); document.body.classList.add('drop'); });
window.addEventListener('dragleave', () => document.body.classList.remove('drop'));
window.addEventListener('drop', async (e) => {
  e.preventDefault();
  document.body.classList.remove('drop');
  const f = e.dataTransfer && e.dataTransfer.files[0];
  if (!f) return;
  if (/\.vrm$/i.test(f.name)) { $('vrm-builtin').value = ''; await loadVrmBuffer(await f.arrayBuffer(), f.name); }
  else if (/\.bvh$/i.test(f.name)) loadBvhText(await f.text(), f.name);
  else $('msg').textContent = `${f.name}: drop a .vrm avatar or a .bvh clip`;
});

// ---- show controls: record, blend, add / remove an avatar ------------------------------------
function setRecording(file) {
  ui.recording = file;
  $('rec').classList.toggle('on', !!file);
  $('rec').textContent = file ? '■ stop' : '● record';
  if (file) $('rec-state').textContent = `recording ${file}…`;
}
function onAck(msg) {
  if (msg.op === 'record') {
    if (msg.on) { setRecording(msg.file); $('rec-link').hidden = true; return; }
    setRecording(null);
    ui.recordings.push({ file: msg.file, frames: msg.frames, url: msg.url || null });
    $('rec-state').textContent = msg.frames ? `${msg.file}: ${msg.frames} frames` : `${msg.file}: no frames recorded`;
    if (msg.url) {
      $('rec-link').href = msg.url; $('rec-link').download = msg.file;
      $('rec-link').textContent = 'download'; $('rec-link').hidden = false;
    }
  } else if ((msg.op === 'add_avatar' || msg.op === 'upload') && msg.avatar) {
    ui.avatar = msg.avatar; ui.arrivals = [];
    fillSelect($('avatar'), ui.avatars.map((a) => a.avatar), ui.avatar);
    if (msg.op === 'upload') $('msg').textContent = `added ${msg.avatar} from ${msg.file}`;
  }
}
$('rec').addEventListener('click', () => {
  if (!ui.avatar) { $('msg').textContent = 'no avatar to record'; return; }
  send({ op: 'record', avatar: ui.recording ? (ui.recordingAvatar || ui.avatar) : ui.avatar, on: !ui.recording });
  if (!ui.recording) ui.recordingAvatar = ui.avatar;
});
function sendBlend() {
  send({ op: 'blend', avatar: ui.avatar || '*', a: $('blend-a').value, b: $('blend-b').value, w: Number($('blend-w').value) });
}
let blendTimer = null;
$('blend-w').addEventListener('input', (e) => {
  $('blend-w-val').textContent = Number(e.target.value).toFixed(2);
  clearTimeout(blendTimer);
  blendTimer = setTimeout(sendBlend, 50);
});
$('blend-apply').addEventListener('click', sendBlend);
const ADD_HINT = { demo: '(nothing needed)', bvh: '/path/to/clip.bvh', vmc: 'port, e.g. 39541' };
$('add-kind').addEventListener('change', (e) => {
  const file = e.target.value === 'file';
  $('add-arg').hidden = file; $('add-file').hidden = !file;
  if (!file) $('add-arg').placeholder = ADD_HINT[e.target.value];
});
// A BVH file from this computer becomes an avatar: sent over the socket as binary chunks (the
// server's HTTP side answers only GET), each [2-byte header length][JSON header][<= 48 KiB],
// reassembled and checked by adapters/upload.py; the reply is an 'upload' ack or error.
const UPLOAD_CHUNK = 48 * 1024, UPLOAD_MAX = 32 * 1024 * 1024;
let uploads = 0;
async function uploadBvh(file) {
  const sock = ws;
  if (!sock || sock.readyState !== 1) { $('msg').textContent = 'add: not connected'; return; }
  if (file.size > UPLOAD_MAX) { $('msg').textContent = `add: ${file.name} is over 32 MiB`; return; }
  const id = `p${Date.now().toString(36)}${(uploads++).toString(36)}`;
  const data = new Uint8Array(await file.arrayBuffer());
  const n = Math.max(1, Math.ceil(data.length / UPLOAD_CHUNK));
  for (let k = 0; k < n; k++) {
    const h = { upload: id, seq: k, last: k === n - 1 };
    if (k === 0) { h.name = file.name.slice(-100); h.size = data.length; } // the server takes at most 128 characters
    const head = new TextEncoder().encode(JSON.stringify(h));
    const part = data.subarray(k * UPLOAD_CHUNK, (k + 1) * UPLOAD_CHUNK);
    const m = new Uint8Array(2 + head.length + part.length);
    m[0] = head.length >> 8; m[1] = head.length & 255;
    m.set(head, 2); m.set(part, 2 + head.length);
    while (sock.readyState === 1 && sock.bufferedAmount > (1 << 20)) await new Promise((r) => setTimeout(r, 20));
    if (sock.readyState !== 1) { $('msg').textContent = `add: the connection closed while sending ${file.name}`; return; }
    sock.send(m);
    $('msg').textContent = `sending ${file.name}: ${Math.round((100 * (k + 1)) / n)} %`;
  }
}
$('add').addEventListener('click', () => {
  const kind = $('add-kind').value, arg = $('add-arg').value.trim();
  if (kind === 'file') {
    const f = $('add-file').files[0];
    if (!f) { $('msg').textContent = 'add: choose a .bvh file'; return; }
    uploadBvh(f).catch((e) => { $('msg').textContent = `add: ${e.message || e}`; });
    return;
  }
  let spec = 'demo';
  if (kind === 'bvh') {
    if (!arg) { $('msg').textContent = 'add: give the BVH file\'s path on the server'; return; }
    spec = 'bvh:' + arg;
  } else if (kind === 'vmc') {
    const port = Number(arg);
    if (!Number.isInteger(port) || port < 1 || port > 65535) { $('msg').textContent = 'add: a VMC port is 1-65535'; return; }
    spec = `vmc:127.0.0.1:${port}`;
  }
  send({ op: 'add_avatar', spec });
});
$('remove').addEventListener('click', () => { if (ui.avatar) send({ op: 'remove_avatar', avatar: ui.avatar }); });

applyMode();
loadVrmUrl($('vrm-builtin').value).catch((e) => { ui.errors.push(String(e.message || e)); });
requestRender();
connect();

// for tests and the curious: window.__umsd.jointPositions() etc.
window.__umsd = {
  ui,
  jointPositions: () => ({ input: inputView.positions, styled: styledView.positions }),
  contactDots: () => (styledView.dots || []).filter((d) => d.visible).map((d) => d.position.toArray()),
  loadBvhText,
  bvhJointWorld: () => { // world positions of the loaded BVH's bones (cm), for tests
    if (!bvhRoot) return null;
    const out = [];
    bvhRoot.traverse((b) => { if (b.isBone) out.push(b.getWorldPosition(new THREE.Vector3()).toArray()); });
    return out;
  },
  webgl: !!renderer,
  loadVrmUrl, loadVrmBuffer,
  vrmBones: () => ({ styled: styledAvatar.readBack(), input: inputAvatar.readBack() }),
  views: () => ({ inputSticks: inputView.group.visible, styledSticks: styledView.group.visible,
    styledAvatar: styledAvatar.group.visible, inputAvatar: inputAvatar.group.visible }),
  send,
};
