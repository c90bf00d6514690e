// skin2gltf's page: plays the embedded rig with three.js the way our stills show it.
// Everything the page knows of the view (camera path, floor, lights, colours, weights) is
// computed by skin2gltf (skin2gltf/page.py) and arrives as `data`; this module draws it.
// The test contract is window.skin2gltf (docs/preview.md, "The page").
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const srgbToLinear = (c) => (c <= 0.04045 ? c / 12.92 : Math.pow((c + 0.055) / 1.055, 2.4));
const linear = (rgb) => new THREE.Color().setRGB(rgb[0], rgb[1], rgb[2], THREE.LinearSRGBColorSpace);
// Colours the stills draw unlit reach the image as they are: give three their linear value.
const unlit = (rgb) => linear(rgb.map(srgbToLinear));
const v3 = (a) => new THREE.Vector3(a[0], a[1], a[2]);

function lit(colour, extra = {}) {
  return new THREE.MeshStandardMaterial({ color: linear(colour), metalness: 0, roughness: 0.75,
    side: THREE.DoubleSide, ...extra });
}

function typed(arrays, name) {
  const [offset, length, type] = arrays.table[name];
  const T = { u8: Uint8Array, u16: Uint16Array, u32: Uint32Array, f32: Float32Array }[type];
  return new T(arrays.buffer, offset, length);
}

function floorGeometry(floor) {
  const { xs, zs, y, parity } = floor;
  const nz = zs.length - 1;
  const pos = [], tone = [], index = [];
  for (let i = 0; i + 1 < xs.length; i++) {
    for (let j = 0; j < nz; j++) {
      const b = pos.length / 3, t = parity[i * nz + j] === '1' ? 1 : 0;
      pos.push(xs[i], y, zs[j], xs[i], y, zs[j + 1], xs[i + 1], y, zs[j + 1], xs[i + 1], y, zs[j]);
      tone.push(t, t, t, t);
      index.push(b, b + 1, b + 2, b, b + 2, b + 3);
    }
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
  g.setAttribute('normal', new THREE.Float32BufferAttribute(pos.map((_, k) => (k % 3 === 1 ? 1 : 0)), 3));
  g.setIndex(index);
  g.userData.tone = tone;
  return g;
}

function floorColours(geometry, tones) {
  const c = [];
  for (const t of geometry.userData.tone) c.push(tones[t].r, tones[t].g, tones[t].b);
  geometry.setAttribute('color', new THREE.Float32BufferAttribute(c, 3));
}

// The skeleton as the stills draw it: a sphere per joint, an octahedron per bone.
class Bones {
  constructor(data, look, nodes) {
    this.nodes = data.skeleton.nodes.map((n) => nodes[n]);
    this.parents = data.skeleton.parents;
    this.sphere = new THREE.SphereGeometry(1, 12, 8);
    this.jointMat = new THREE.MeshStandardMaterial({ color: linear(look.joint), metalness: 0, roughness: 0.75 });
    this.boneMat = new THREE.MeshStandardMaterial({ color: linear(look.bone), metalness: 0, roughness: 0.75, flatShading: true });
    this.joints = new THREE.InstancedMesh(this.sphere, this.jointMat, Math.max(1, this.nodes.length));
    this.bones = new THREE.Mesh(new THREE.BufferGeometry(), this.boneMat);
    this.group = new THREE.Group();
    this.group.add(this.joints, this.bones);
    this.joints.frustumCulled = this.bones.frustumCulled = false;
  }

  update(scale) {
    const p = this.nodes.map((o) => o.getWorldPosition(new THREE.Vector3()));
    const r = 0.022 * scale, m = new THREE.Matrix4();
    p.forEach((q, k) => this.joints.setMatrixAt(k, m.makeScale(r, r, r).setPosition(q)));
    this.joints.count = p.length;
    this.joints.instanceMatrix.needsUpdate = true;
    const tri = [];
    this.parents.forEach((parent, k) => {
      if (parent < 0) return;
      const head = p[parent], tail = p[k], vec = tail.clone().sub(head), len = vec.length();
      if (!(len > 1e-6 * scale)) return;
      const axis = vec.clone().divideScalar(len);
      const helper = Math.abs(axis.y) < 0.9 ? new THREE.Vector3(0, 1, 0) : new THREE.Vector3(1, 0, 0);
      const e1 = axis.clone().cross(helper).normalize(), e2 = axis.clone().cross(e1);
      const w = Math.min(0.12 * len, 0.8 * r), waist = head.clone().addScaledVector(vec, 0.2);
      const ring = [e1, e2, e1.clone().negate(), e2.clone().negate()].map((e) => waist.clone().addScaledVector(e, w));
      for (let i = 0; i < 4; i++) {
        const n = (i + 1) % 4;
        tri.push(head, ring[n], ring[i], tail, ring[i], ring[n]);
      }
    });
    const g = new THREE.BufferGeometry().setFromPoints(tri);
    g.computeVertexNormals();
    this.bones.geometry.dispose();
    this.bones.geometry = g;
  }
}

// One deformer's baked vertex cache per clip (made with --method a,b): frames at a fixed rate,
// quantised to 16 bits over the clip's box.
class Baked {
  constructor(data, arrays, material) {
    this.data = data;
    this.arrays = arrays;
    const g = new THREE.BufferGeometry();
    g.setIndex(new THREE.BufferAttribute(typed(arrays, 'faces'), 1));
    this.vertices = data.vertices;
    g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(this.vertices * 3), 3));
    this.mesh = new THREE.Mesh(g, material);
    this.mesh.frustumCulled = false;
  }

  pose(clip, method, t) {
    const c = this.data.clips[clip][method];
    const q = typed(this.arrays, c.buffer), n = c.frames, v3n = this.vertices * 3;
    const f = Math.min(Math.max(t * c.fps, 0), n - 1);
    const k = Math.min(Math.floor(f), n - 2 < 0 ? 0 : n - 2), a = n > 1 ? f - k : 0;
    const out = this.mesh.geometry.attributes.position.array;
    for (let i = 0; i < v3n; i++) {
      const lo = c.lo[i % 3], step = c.step[i % 3];
      const x0 = q[k * v3n + i], x1 = n > 1 ? q[(k + 1) * v3n + i] : x0;
      out[i] = lo + step * (x0 + a * (x1 - x0));
    }
    this.mesh.geometry.attributes.position.needsUpdate = true;
    this.mesh.geometry.computeVertexNormals();
  }
}

class Page {
  constructor(data, arrays, gltf, canvas) {
    this.data = data;
    this.arrays = arrays;
    this.gltf = gltf;
    this.canvas = canvas;
    this.look = data.look;
    this.clipIndex = data.clip;
    this.timeNow = 0;
    this.rate = 1;
    this.running = false;
    this.modeName = data.mode;
    this.jointIndex = data.joint;
    this.userCamera = false;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(1);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color().setRGB(...this.look.background.map((c) => c / 255), THREE.SRGBColorSpace);
    this.camera = new THREE.PerspectiveCamera(35, 1, 0.01, 100);
    this.camera.up.copy(v3(data.camera_up));
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.enableDamping = false;
    this.controls.addEventListener('start', () => { this.userCamera = true; });
    this.controls.addEventListener('change', () => this.draw());
    this.addLights();
    this.addRig();
    this.mixer = new THREE.AnimationMixer(gltf.scene);
    this.setClip(this.clipIndex);
    this.seek(data.time);
  }

  addLights() {
    const L = this.look;
    for (const [direction, intensity] of L.lights) {
      const light = new THREE.DirectionalLight(0xffffff, intensity);
      light.position.copy(v3(direction).normalize().negate());
      this.scene.add(light, light.target);
    }
    // three's ambient term is irradiance * albedo / pi; the stills' is ambient * albedo.
    this.scene.add(new THREE.AmbientLight(linear(L.ambient), Math.PI));
    this.floorLit = lit([1, 1, 1], { vertexColors: true });
    this.floorUnlit = new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide });
    this.floor = new THREE.Mesh(new THREE.BufferGeometry(), this.floorLit);
    this.scene.add(this.floor);
  }

  addRig() {
    const { data, gltf, look } = this;
    const parser = gltf.parser;
    this.meshes = [];
    const nodes = [];
    gltf.scene.traverse((o) => {
      const a = parser.associations.get(o);
      if (a && a.nodes !== undefined && nodes[a.nodes] === undefined) nodes[a.nodes] = o;
      if (o.isMesh) this.meshes.push(o);
    });
    const clay = lit(look.clay, { side: THREE.FrontSide });  // as the stills: glTF's default material
    const heatLut = typed(this.arrays, 'heat_lut');
    this.lut = Array.from({ length: 256 }, (_, k) => [0, 1, 2].map((c) => srgbToLinear(heatLut[k * 3 + c] / 255)));
    for (const mesh of this.meshes) {
      const a = parser.associations.get(mesh) || {};
      const key = `${a.meshes}/${a.primitives ?? 0}`;
      const info = data.primitives[key];
      const shaded = data.clay ? clay : this.stillMaterial(mesh.material);
      const weightsGeometry = new THREE.BufferGeometry();
      for (const [name, attr] of Object.entries(mesh.geometry.attributes)) {
        if (name !== 'color') weightsGeometry.setAttribute(name, attr);
      }
      weightsGeometry.setIndex(mesh.geometry.index);
      weightsGeometry.morphAttributes = mesh.geometry.morphAttributes;
      weightsGeometry.morphTargetsRelative = mesh.geometry.morphTargetsRelative;
      const v = mesh.geometry.attributes.position.count;
      weightsGeometry.setAttribute('color', new THREE.BufferAttribute(new Float32Array(v * 3), 3));
      mesh.userData.s2g = { info, shaded, geometry: mesh.geometry, weightsGeometry };
      mesh.frustumCulled = false;
    }
    this.materials = {
      weights: new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide }),
      fill: lit(look.faint, { polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1 }),
      wire: lit(look.wire, { wireframe: true }),
      ghost: lit(look.ghost.slice(0, 3), { transparent: true, opacity: look.ghost[3], side: THREE.FrontSide }),
    };
    this.scene.add(gltf.scene);
    this.bones = new Bones(data, look, nodes);
    this.scene.add(this.bones.group);
    this.baked = data.methods ? data.methods.names.map(() => new Baked(data.methods, this.arrays, clay)) : [];
    for (const b of this.baked) this.scene.add(b.mesh);
    this.colourWeights();
  }

  // The stills' look of a glTF material: its base colour, texture, vertex colours and alpha,
  // dielectric (a preview has no environment for metals to reflect).
  stillMaterial(m) {
    return new THREE.MeshStandardMaterial({ color: m.color, map: m.map, vertexColors: m.vertexColors,
      transparent: m.transparent, opacity: m.opacity, alphaTest: m.alphaTest, side: m.side,
      depthWrite: m.depthWrite, metalness: 0, roughness: 0.75 });
  }

  // Equation 17's colours, or the heat map of one joint's weight, on every mesh.
  colourWeights() {
    for (const mesh of this.meshes) {
      const { info, weightsGeometry } = mesh.userData.s2g;
      const out = weightsGeometry.attributes.color.array;
      if (!info) { out.fill(0); continue; }
      if (this.jointIndex === null) {
        const c = typed(this.arrays, info.colours);
        for (let i = 0; i < out.length; i++) out[i] = srgbToLinear(c[i] / 255);
      } else {
        const j = typed(this.arrays, info.joints), w = typed(this.arrays, info.weights), k = info.influences;
        for (let i = 0; i < out.length / 3; i++) {
          let s = 0;
          for (let q = 0; q < k; q++) if (j[i * k + q] === this.jointIndex) s += w[i * k + q] / 65535;
          const rgb = this.lut[Math.round(Math.min(Math.max(s, 0), 1) * 255)];
          out.set(rgb, i * 3);
        }
      }
      weightsGeometry.attributes.color.needsUpdate = true;
    }
  }

  clipData() { return this.data.clips[this.clipIndex]; }

  setClip(k) {
    this.clipIndex = k;
    this.mixer.stopAllAction();
    const c = this.clipData();
    if (c && c.gltf !== null) {
      const clip = this.gltf.animations[c.gltf];
      clip.duration = c.duration;
      this.action = this.mixer.clipAction(clip);
      this.action.play();
    } else {
      this.action = null;
    }
    const cam = this.view();
    const g = floorGeometry(cam.floor);
    floorColours(g, this.modeName === 'weights' ? this.look.floor_unlit.map(unlit) : this.look.floor_lit.map(linear));
    this.floor.geometry.dispose();
    this.floor.geometry = g;
    this.userCamera = false;
    this.timeNow = 0;
  }

  view() { return this.clipData() ? this.clipData().camera : this.data.rest_camera; }

  duration() { return this.clipData() ? this.clipData().duration : 0; }

  step() { return this.clipData() ? this.clipData().step : 1 / 30; }

  // The still's eye at time t: one pose (fixed), or the path sampled over the clip (follow).
  eye(t) {
    const { times, eyes } = this.view();
    if (eyes.length === 1 || t <= times[0]) return v3(eyes[0]);
    const n = times.length - 1;
    if (t >= times[n]) return v3(eyes[n]);
    let k = 0;
    while (times[k + 1] < t) k++;
    const a = (t - times[k]) / (times[k + 1] - times[k]);
    return v3(eyes[k]).lerp(v3(eyes[k + 1]), a);
  }

  placeCamera() {
    const view = this.view(), cam = this.camera;
    const panels = this.modeName === 'methods' ? this.baked.length : 1;
    const aspect = this.canvas.width / panels / this.canvas.height;
    // Fitted for the still's aspect: a narrower window keeps its width in view.
    const tan = Math.tan(view.yfov / 2) * Math.max(1, view.aspect / aspect);
    cam.fov = THREE.MathUtils.radToDeg(2 * Math.atan(tan));
    cam.aspect = aspect;
    const eye = this.eye(this.timeNow);
    if (!this.userCamera) {
      cam.near = view.near;
      cam.far = view.far;
      cam.position.copy(eye);
      cam.quaternion.setFromRotationMatrix(new THREE.Matrix4().makeBasis(v3(view.right), v3(view.up), v3(view.forward).negate()));
      this.controls.target.copy(eye).addScaledVector(v3(view.forward), view.depth);
    } else {
      if (this.lastEye) {
        const moved = eye.clone().sub(this.lastEye);
        cam.position.add(moved);
        this.controls.target.add(moved);
      }
      const d = cam.position.distanceTo(this.controls.target);
      cam.near = Math.min(view.near, 0.02 * d);
      cam.far = Math.max(view.far, 20 * d);
      cam.lookAt(this.controls.target);
    }
    this.lastEye = eye;
    cam.updateProjectionMatrix();
  }

  pose() {
    if (this.action) {
      this.action.time = this.timeNow;
      this.mixer.update(0);
    }
    this.gltf.scene.updateMatrixWorld(true);
    if (this.modeName === 'skeleton') this.bones.update(this.view().scale);
    if (this.modeName === 'methods') this.baked.forEach((b, k) => b.pose(this.clipIndex, k, this.timeNow));
  }

  setMeshes(which) {
    for (const mesh of this.meshes) {
      const s = mesh.userData.s2g;
      mesh.geometry = which === 'weights' ? s.weightsGeometry : s.geometry;
      mesh.material = which === 'shaded' ? s.shaded : this.materials[which];
    }
  }

  draw() {
    if (!this.meshes) return;
    const r = this.renderer, mode = this.modeName;
    this.resize();
    this.pose();
    this.placeCamera();
    this.floor.material = mode === 'weights' ? this.floorUnlit : this.floorLit;
    this.gltf.scene.visible = mode !== 'methods';
    this.bones.group.visible = mode === 'skeleton';
    this.baked.forEach((b) => { b.mesh.visible = false; });
    r.autoClear = true;
    r.setScissorTest(false);
    const w = this.canvas.width, h = this.canvas.height;
    r.setViewport(0, 0, w, h);
    if (mode === 'methods') {
      r.clear();
      r.autoClear = false;
      r.setScissorTest(true);
      const pw = w / this.baked.length;
      this.baked.forEach((b, k) => {
        this.baked.forEach((o, q) => { o.mesh.visible = q === k; });
        r.setViewport(k * pw, 0, pw, h);
        r.setScissor(k * pw, 0, pw, h);
        r.render(this.scene, this.camera);
      });
      r.setScissorTest(false);
      return;
    }
    this.setMeshes({ shaded: 'shaded', weights: 'weights', wireframe: 'fill', skeleton: 'ghost' }[mode]);
    r.render(this.scene, this.camera);
    if (mode === 'wireframe') {  // the edges over the fill, in a second pass
      const background = this.scene.background;
      r.autoClear = false;
      this.scene.background = null;  // a colour background would clear the first pass
      this.setMeshes('wire');
      this.floor.visible = false;
      r.render(this.scene, this.camera);
      this.floor.visible = true;
      this.scene.background = background;
    }
  }

  resize() {
    const c = this.canvas, w = c.clientWidth || window.innerWidth, h = c.clientHeight || window.innerHeight;
    if (c.width !== w || c.height !== h) this.renderer.setSize(w, h, false);
  }

  seek(t) {
    this.timeNow = Math.min(Math.max(Number(t) || 0, 0), this.duration());
    this.draw();
  }

  setMode(name) {
    if (!this.data.modes.includes(name)) throw new Error(`no mode ${name}: ${this.data.modes.join(', ')}`);
    this.modeName = name;
    this.setClipFloor();
    this.draw();
  }

  setClipFloor() {
    const g = this.floor.geometry;
    if (g.userData.tone) floorColours(g, this.modeName === 'weights' ? this.look.floor_unlit.map(unlit) : this.look.floor_lit.map(linear));
  }

  setJoint(j) {
    if (j === null || j === undefined) this.jointIndex = null;
    else if (typeof j === 'number') {
      if (!(j >= 0 && j < this.data.joints.length)) throw new Error(`no joint ${j}`);
      this.jointIndex = j;
    } else {
      const k = this.data.joints.indexOf(String(j));
      if (k < 0) throw new Error(`no joint named ${j}`);
      this.jointIndex = k;
    }
    this.colourWeights();
    this.draw();
  }
}

function controlsFor(page, api) {
  const $ = (id) => document.getElementById(id);
  const data = page.data;
  const clipSel = $('clip'), modeSel = $('mode'), jointSel = $('joint'), line = $('timeline');
  data.clips.forEach((c, k) => clipSel.add(new Option(c.name, String(k))));
  clipSel.disabled = data.clips.length < 2;
  data.modes.forEach((m) => modeSel.add(new Option(m, m)));
  jointSel.add(new Option('every joint (equation 17)', ''));
  data.joints.forEach((n, k) => jointSel.add(new Option(n || `joint ${k}`, String(k))));
  const labels = $('labels');
  (data.methods ? data.methods.names : []).forEach((n) => { const s = document.createElement('span'); s.textContent = n; labels.append(s); });
  const show = () => {
    const d = page.duration();
    line.max = String(d);
    line.step = 'any';
    line.value = String(page.timeNow);
    line.disabled = d <= 0;
    $('time').textContent = `t = ${page.timeNow.toFixed(2)} s / ${d.toFixed(2)} s`;
    $('play').textContent = page.running ? 'pause' : 'play';
    clipSel.value = String(page.clipIndex);
    modeSel.value = page.modeName;
    jointSel.value = page.jointIndex === null ? '' : String(page.jointIndex);
    jointSel.hidden = page.modeName !== 'weights';
    labels.hidden = page.modeName !== 'methods';
  };
  page.onChange = show;
  $('play').addEventListener('click', () => (page.running ? api.pause() : api.play()));
  line.addEventListener('input', () => api.seek(Number(line.value)));
  $('speed').addEventListener('change', (e) => api.setSpeed(Number(e.target.value)));
  clipSel.addEventListener('change', () => api.setClip(Number(clipSel.value)));
  modeSel.addEventListener('change', () => api.setMode(modeSel.value));
  jointSel.addEventListener('change', () => api.setJoint(jointSel.value === '' ? null : Number(jointSel.value)));
  $('reset').addEventListener('click', () => api.resetCamera());
  window.addEventListener('keydown', (e) => {
    if (e.key === ' ' || e.code === 'Space') { e.preventDefault(); page.running ? api.pause() : api.play(); }
    else if (e.key === 'ArrowLeft' || e.key === 'ArrowRight') {
      e.preventDefault();
      const s = page.step(), n = Math.round(page.timeNow / s) + (e.key === 'ArrowRight' ? 1 : -1);
      api.seek(n * s);
    }
  }, true);
  window.addEventListener('resize', () => page.draw());
  show();
}

function loop(page) {
  let last = performance.now();
  const tick = (now) => {
    const dt = (now - last) / 1000;
    last = now;
    if (page.running) {
      const d = page.duration();
      page.timeNow = d > 0 ? (page.timeNow + dt * page.rate) % d : 0;
      page.draw();
      page.onChange();
    }
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
}

function api(page) {
  const changed = (f) => (...a) => { const r = f(...a); page.onChange && page.onChange(); return r; };
  const v = (a) => [a.x, a.y, a.z];
  return {
    clips: () => page.data.clips.map((c) => c.name),
    clip: () => (page.clipData() ? page.clipData().name : null),
    setClip: changed((c) => {
      const k = typeof c === 'number' ? c : page.data.clips.findIndex((x) => x.name === c);
      if (!(k >= 0 && k < page.data.clips.length)) throw new Error(`no clip ${c}`);
      page.setClip(k);
      page.draw();
    }),
    duration: () => page.duration(),
    time: () => page.timeNow,
    seek: changed((t) => { page.running = false; page.seek(t); }),
    play: changed(() => { page.running = page.duration() > 0; }),
    pause: changed(() => { page.running = false; }),
    playing: () => page.running,
    speed: () => page.rate,
    setSpeed: changed((x) => {
      if (!(Number(x) > 0)) throw new Error(`speed ${x} is not above 0`);
      page.rate = Number(x);
      document.getElementById('speed').value = String(page.rate);
    }),
    modes: () => page.data.modes.slice(),
    mode: () => page.modeName,
    setMode: changed((m) => page.setMode(m)),
    joint: () => (page.jointIndex === null ? null : page.data.joints[page.jointIndex]),
    setJoint: changed((j) => page.setJoint(j)),
    snapshot: () => { page.draw(); return page.renderer.domElement.toDataURL('image/png'); },
    camera: () => ({ position: v(page.camera.position), target: v(page.controls.target),
      up: v(new THREE.Vector3(0, 1, 0).applyQuaternion(page.camera.quaternion)),
      yfov: THREE.MathUtils.degToRad(page.camera.fov) }),
    resetCamera: changed(() => { page.userCamera = false; page.draw(); }),
  };
}

export async function start(target, { data, glb, arrays }) {
  const gltf = await new Promise((resolve, reject) => new GLTFLoader().parse(glb, '', resolve, reject));
  const page = new Page(data, arrays, gltf, document.getElementById('view'));
  Object.assign(target, api(page));
  controlsFor(page, target);
  page.draw();
  loop(page);
}
