// scanimate viewer: the rigged avatar (GLB, vertex colours), its animations, the per-frame
// SCANimate surface and the evaluation's error colours, drawn with three.js (vendored, MIT).
//
// The page reads its manifest from <script id="manifest">, written by `scanimate view`.
// URL parameters (for links and screenshots): motion=NAME, t=SECONDS or frame=K, play=0|1,
// speed=X, mode=avatar|surface|error, skeleton=0|1, yaw=DEG, pitch=DEG, zoom=X, eval=K, ui=0|1.
// When everything is loaded and drawn: document.body.dataset.ready = "1", window.viewerReady.
// Errors (uncaught, rejected promises, console.error) are listed in #errors, counted in
// document.body.dataset.errors and logged as "scanimate-viewer-error ..."; when ready, the page
// logs "scanimate-viewer-ready {summary JSON}" (what the browser test reads).

import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const errors = [];
const errorBox = document.getElementById('errors');
const consoleError = console.error.bind(console);
function report(message) {
  errors.push(String(message));
  consoleError(`scanimate-viewer-error ${message}`);
  errorBox.textContent = errors.join('\n');
  errorBox.hidden = false;
  document.body.dataset.errors = String(errors.length);
}
window.addEventListener('error', (e) => report(e.message || e));
window.addEventListener('unhandledrejection', (e) => report(e.reason && e.reason.stack || e.reason));
console.error = (...args) => report(args.join(' '));

const manifest = JSON.parse(document.getElementById('manifest').textContent);
const params = new URLSearchParams(location.search);
const num = (key, fallback) => (params.has(key) && isFinite(parseFloat(params.get(key)))
  ? parseFloat(params.get(key)) : fallback);
const $ = (id) => document.getElementById(id);
if (params.get('ui') === '0') $('panel').hidden = true;

// ---------------------------------------------------------------- renderer, scene, camera
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
renderer.setSize(window.innerWidth, window.innerHeight);
document.body.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(manifest.background || '#f4f4f4');
scene.add(new THREE.HemisphereLight(0xffffff, 0x8d8d8d, 1.7));
const sun = new THREE.DirectionalLight(0xffffff, 1.3);
sun.position.set(1.5, 3, 2.5);
scene.add(sun);
const camera = new THREE.PerspectiveCamera(35, window.innerWidth / window.innerHeight, 0.01, 200);
const controls = new OrbitControls(camera, renderer.domElement);
controls.enableDamping = false;
// The avatar is centred in the part of the window the panel leaves free.
function fitView() {
  const w = window.innerWidth; const h = window.innerHeight;
  camera.aspect = w / h;
  const panel = $('panel');
  const shift = panel.hidden ? 0 : Math.min(panel.offsetWidth + 16, w / 2) / 2;
  if (shift > 0) camera.setViewOffset(w, h, -shift, 0, w, h); else camera.clearViewOffset();
  camera.updateProjectionMatrix();
  renderer.setSize(w, h);
}
window.addEventListener('resize', fitView);

const loader = new GLTFLoader();
const load = (url) => new Promise((resolve, reject) => loader.load(url, resolve, undefined,
  (e) => reject(new Error(`cannot load ${url}: ${e.message || e}`))));

// A file written with --up z / --scale is shown upright and in metres again.
function uprightGroup(gltf) {
  const group = new THREE.Group();
  const extras = (gltf.parser && gltf.parser.json.asset.extras) || {};
  const s = 1 / (extras.scale || 1);
  if (extras.up === 'z') group.rotation.x = -Math.PI / 2;
  group.scale.setScalar(s);
  group.add(gltf.scene);
  scene.add(group);
  return group;
}

function frameNodes(root) {
  const nodes = [];
  root.traverse((o) => { if (/^frame_\d+$/.test(o.name)) nodes.push(o); });
  nodes.sort((a, b) => a.name.localeCompare(b.name));
  nodes.forEach((n) => n.scale.set(1, 1, 1));
  return nodes;
}

const state = {
  mode: 'avatar', clip: null, action: null, t: 0, playing: params.get('play') !== '0',
  speed: num('speed', 1), evalIndex: Math.round(num('eval', 0)),
};
let avatar = null; let mixer = null; let skeleton = null; let pelvis = null;
let surface = null; let surfaceFrames = []; let errorFrames = [];
const clips = {};

// ---------------------------------------------------------------- timeline
function clipFps(name) {
  const info = (manifest.clips || {})[name];
  if (info && info.fps) return info.fps;
  const clip = clips[name];
  const times = clip && clip.tracks.length ? clip.tracks[0].times : [0];
  return times.length > 1 ? (times.length - 1) / (times[times.length - 1] - times[0]) : 30;
}
function timeline() {  // {frames, fps} of what is shown
  if (state.mode === 'surface' && surfaceFrames.length) {
    return { frames: surfaceFrames.length, fps: manifest.surface.fps };
  }
  if (state.clip) {
    const fps = clipFps(state.clip.name);
    return { frames: Math.round(state.clip.duration * fps) + 1, fps };
  }
  return { frames: 1, fps: 30 };
}
function frameOf(t, fps) { return Math.floor(t * fps + 1e-4); }

function selectClip(name) {
  const clip = clips[name];
  if (!clip) { report(`no animation named ${name}`); return; }
  mixer.stopAllAction();
  state.clip = clip;
  state.action = mixer.clipAction(clip);
  state.action.play();
  $('motion').value = name;
  updateScrubber();
}

function setMode(mode) {
  if (mode === 'surface' && !surfaceFrames.length) mode = 'avatar';
  if (mode === 'error' && !errorFrames.length) mode = 'avatar';
  state.mode = mode;
  $('mode').value = mode;
  if (mode === 'surface' && manifest.surface.clip && clips[manifest.surface.clip]) {
    selectClip(manifest.surface.clip);
  }
  avatar.visible = mode === 'avatar';
  if (surface) surface.visible = mode === 'surface';
  if (errorGroup) errorGroup.visible = mode === 'error';
  $('evalRow').hidden = mode !== 'error';
  $('legend').hidden = mode !== 'error';
  $('timeRow').hidden = mode === 'error';
  updateScrubber();
}

function updateScrubber() {
  const { frames, fps } = timeline();
  $('scrub').max = String(Math.max(frames - 1, 0));
  $('scrub').value = String(Math.min(frameOf(state.t, fps), frames - 1));
  $('frameLabel').textContent = `frame ${$('scrub').value} / ${frames - 1}, `
    + `${state.t.toFixed(2)} s`;
}

// ---------------------------------------------------------------- camera framing
const framing = { box: new THREE.Box3(), centreY: 1, height: 1.7, width: 0.5 };
const tmp = new THREE.Vector3();
function placeCamera() {
  const yaw = THREE.MathUtils.degToRad(num('yaw', 0));
  const pitch = THREE.MathUtils.degToRad(num('pitch', 8));
  const fov = THREE.MathUtils.degToRad(camera.fov);
  const extent = Math.max(framing.height, framing.width / camera.aspect);
  const distance = num('zoom', 1) * 1.2 * extent / (2 * Math.tan(fov / 2));
  const target = focus();
  controls.target.copy(target);
  camera.position.set(target.x + distance * Math.sin(yaw) * Math.cos(pitch),
    target.y + distance * Math.sin(pitch), target.z + distance * Math.cos(yaw) * Math.cos(pitch));
  camera.near = distance / 100; camera.far = distance * 100;
  fitView();
  controls.update();
}
function focus() {  // what the camera looks at: the pelvis (x, z) at the body's mid height
  let object = null;
  if (state.mode === 'avatar' && pelvis) {
    pelvis.getWorldPosition(tmp);
    return new THREE.Vector3(tmp.x, framing.centreY + (tmp.y - framing.pelvisY), tmp.z);
  }
  if (state.mode === 'surface') object = surfaceFrames.find((n) => n.visible);
  if (state.mode === 'error') object = errorFrames[state.evalIndex];
  if (object) return new THREE.Box3().setFromObject(object).getCenter(new THREE.Vector3());
  return controls.target.clone();
}
function follow() {  // keep the camera's offset while the body walks
  const target = focus();
  const delta = target.sub(controls.target);
  camera.position.add(delta);
  controls.target.add(delta);
  controls.update();
}

// ---------------------------------------------------------------- per frame
let errorGroup = null;
function apply() {
  const { frames, fps } = timeline();
  if (state.mode !== 'error') {
    const last = (frames - 1) / fps;
    if (state.t > last + 1e-9) state.t = last > 0 ? state.t % (last + 1 / fps) : 0;
    if (frameOf(state.t, fps) > frames - 1) state.t = 0;
  }
  if (state.action) { state.action.time = Math.min(state.t, state.clip.duration); mixer.update(0); }
  if (surfaceFrames.length) {
    const k = Math.min(frameOf(state.t, manifest.surface.fps), surfaceFrames.length - 1);
    surfaceFrames.forEach((n, i) => { n.visible = i === k; });
  }
  errorFrames.forEach((n, i) => { n.visible = i === state.evalIndex; });
  if (skeleton) skeleton.visible = $('skeleton').checked && state.mode === 'avatar';
}

// Draw only when something changed (a paused page costs nothing, and headless screenshots
// with a virtual time budget do not spend it on redrawing the same frame).
let last = performance.now();
let dirty = true;
const redraw = () => { dirty = true; };
controls.addEventListener('change', redraw);
window.addEventListener('resize', redraw);
document.addEventListener('input', redraw);
document.addEventListener('click', redraw);
function tick(now) {
  const dt = Math.min((now - last) / 1000, 0.1);
  last = now;
  const moving = state.playing && state.mode !== 'error';
  if (moving) {
    state.t += dt * state.speed;
    updateScrubber();
  }
  if (moving || dirty) {
    dirty = false;
    apply();
    follow();
    renderer.render(scene, camera);
  }
  requestAnimationFrame(tick);
}

// ---------------------------------------------------------------- controls
function wireControls() {
  const motion = $('motion');
  for (const name of Object.keys(clips)) {
    const option = document.createElement('option');
    option.value = name;
    option.textContent = (manifest.clips[name] && manifest.clips[name].label) || name;
    motion.appendChild(option);
  }
  motion.addEventListener('change', () => { state.t = 0; selectClip(motion.value); });
  const mode = $('mode');
  mode.querySelector('[value=surface]').disabled = !surfaceFrames.length;
  mode.querySelector('[value=error]').disabled = !errorFrames.length;
  mode.addEventListener('change', () => { setMode(mode.value); placeCamera(); });
  $('play').addEventListener('click', () => {
    state.playing = !state.playing;
    $('play').textContent = state.playing ? 'pause' : 'play';
  });
  $('play').textContent = state.playing ? 'pause' : 'play';
  $('scrub').addEventListener('input', () => {
    state.playing = false;
    $('play').textContent = 'play';
    state.t = parseInt($('scrub').value, 10) / timeline().fps;
    updateScrubber();
  });
  $('speed').value = String(state.speed);
  $('speed').addEventListener('input', () => {
    state.speed = parseFloat($('speed').value);
    $('speedLabel').textContent = `${state.speed.toFixed(2)}x`;
  });
  $('speedLabel').textContent = `${state.speed.toFixed(2)}x`;
  $('skeleton').checked = params.get('skeleton') === '1';
  const evalSelect = $('eval');
  (manifest.eval ? manifest.eval.frames : []).forEach((f, i) => {
    const option = document.createElement('option');
    option.value = String(i);
    option.textContent = `${f.split} ${f.id}: ${f.mean_mm.toFixed(1)} mm`;
    evalSelect.appendChild(option);
  });
  evalSelect.value = String(state.evalIndex);
  evalSelect.addEventListener('change', () => {
    state.evalIndex = parseInt(evalSelect.value, 10);
    apply();
    placeCamera();
  });
  $('reset').addEventListener('click', placeCamera);
  if (manifest.eval) $('legendMax').textContent = `${manifest.eval.max_mm} mm`;
}

// ---------------------------------------------------------------- start
async function main() {
  const gltf = await load(manifest.avatar);
  avatar = uprightGroup(gltf);
  mixer = new THREE.AnimationMixer(gltf.scene);
  for (const clip of gltf.animations) clips[clip.name] = clip;
  let skinned = null;
  gltf.scene.traverse((o) => { if (o.isSkinnedMesh && !skinned) skinned = o; });
  if (!skinned) throw new Error(`${manifest.avatar} has no skinned mesh`);
  pelvis = skinned.skeleton.bones[0];
  skeleton = new THREE.SkeletonHelper(gltf.scene);
  skeleton.visible = false;
  scene.add(skeleton);
  scene.updateMatrixWorld(true);
  framing.box.setFromObject(skinned);
  framing.height = framing.box.getSize(tmp).y || 1.7;
  framing.width = Math.max(tmp.x, tmp.z) || 0.5;
  framing.centreY = framing.box.getCenter(tmp).y;
  framing.pelvisY = pelvis.getWorldPosition(tmp).y;
  if (manifest.surface) {
    const seq = await load(manifest.surface.file);
    surface = uprightGroup(seq);
    surfaceFrames = frameNodes(seq.scene);
    surface.visible = false;
  }
  if (manifest.eval) {
    const ev = await load(manifest.eval.file);
    errorGroup = uprightGroup(ev);
    errorFrames = frameNodes(ev.scene);
    errorGroup.visible = false;
  }
  state.evalIndex = Math.max(0, Math.min(state.evalIndex, errorFrames.length - 1));
  wireControls();
  const names = Object.keys(clips);
  const wanted = params.get('motion') || manifest.default_clip || names[0];
  if (names.length) selectClip(clips[wanted] ? wanted : names[0]);
  if (params.has('motion') && !clips[params.get('motion')]) {
    report(`no animation named ${params.get('motion')}`);
  }
  setMode(params.get('mode') || 'avatar');
  state.t = params.has('frame') ? num('frame', 0) / timeline().fps : num('t', 0);
  updateScrubber();
  apply();
  placeCamera();
  renderer.render(scene, camera);
  const summary = JSON.stringify({
    clips: names, mode: state.mode, clip: state.clip && state.clip.name,
    surfaceFrames: surfaceFrames.length, evalFrames: errorFrames.length,
    vertices: skinned.geometry.attributes.position.count, bones: skinned.skeleton.bones.length,
    vertexColors: Boolean(skinned.geometry.attributes.color), errors: errors.length,
  });
  $('state').textContent = summary;
  requestAnimationFrame((now) => {
    last = now;
    tick(now);
    document.body.dataset.ready = '1';
    window.viewerReady = true;
    console.log(`scanimate-viewer-ready ${summary}`);
  });
}

main().catch((e) => report(e && e.stack || e));
