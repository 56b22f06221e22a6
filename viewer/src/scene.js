// The 3D content of one replay. Every buffer is sized once from the replay's capacities
// (replayInfo) and only rewritten in place when the shown frame changes: no mesh or geometry is
// created during playback (corridor buffers grow in the rare case a frame needs more room).

import * as THREE from 'three';
import { polytopeBuffers } from './polytope.js';

export const COLORS = {
  background: 0x1b2029,
  ground: 0x323a44,
  grid: 0x47525f,
  gridMajor: 0x5b6878,
  bounds: 0x8a9bb0,
  statics: 0xb7ae9e,
  moving: 0xff9f1c,
  vehicle: 0xf2f2f2,
  rotorFront: 0xff4d4d,
  rotorBack: 0x2b2f36,
  trajectory: 0xffd54a,
  path: 0x3ddc84,
  mpc: 0xe36cff,
  track: 0x22d3ee,
  prediction: 0x67e8f9,
  dyn: 0xff5a5a,
  corridor: [0x3b9eff, 0xffb347],
  start: 0x3ddc84,
  goal: 0xffd54a,
  collision: 0xff2d2d,
  pointUnknown: 0x9aa3ad,
  pointStatic: 0x7cc4ff,
  pointDynamic: 0xff2d78,
};

export const LAYERS = [
  { key: 'points', label: 'Points', help: 'the frame\u2019s sensor points, coloured by the detector\u2019s label' },
  { key: 'truth', label: 'Truth colours', help: 'colour points by ground truth (on a moving object) instead' },
  { key: 'tracks', label: 'Tracks + predictions', help: 'tracked boxes and their predicted centres' },
  { key: 'dyn', label: 'Dynamic cells', help: 'the dynamic layer\u2019s swept voxels (frame.dyn)' },
  { key: 'path', label: 'A* path', help: 'the pruned reference path' },
  { key: 'corridors', label: 'Corridors', help: 'the safe-flight polytopes' },
  { key: 'mpc', label: 'MPC prediction', help: 'the MPC\u2019s predicted positions' },
  { key: 'trajectory', label: 'Flown trajectory', help: 'where the vehicle has been so far' },
  { key: 'objects', label: 'Moving objects', help: 'true positions of the moving objects' },
  { key: 'world', label: 'World', help: 'ground, static obstacles, flight bounds' },
];

const _c = new THREE.Color();

function hex(c) {
  return '#' + c.toString(16).padStart(6, '0');
}

/** A text label that keeps its size on screen. */
function makeLabel(text, color, bg = 'rgba(15,18,24,0.78)') {
  const font = 28;
  const pad = 10;
  const cv = document.createElement('canvas');
  const ctx = cv.getContext('2d');
  ctx.font = `600 ${font}px system-ui, sans-serif`;
  const w = Math.ceil(ctx.measureText(text).width) + 2 * pad;
  const h = font + 2 * pad;
  cv.width = w;
  cv.height = h;
  ctx.font = `600 ${font}px system-ui, sans-serif`;
  ctx.fillStyle = bg;
  ctx.beginPath();
  ctx.roundRect(0, 0, w, h, 8);
  ctx.fill();
  ctx.fillStyle = color;
  ctx.textBaseline = 'middle';
  ctx.fillText(text, pad, h / 2 + 1);
  const tex = new THREE.CanvasTexture(cv);
  tex.colorSpace = THREE.SRGBColorSpace;
  tex.minFilter = THREE.LinearFilter;
  const mat = new THREE.SpriteMaterial({ map: tex, depthTest: false, depthWrite: false, sizeAttenuation: false });
  const s = new THREE.Sprite(mat);
  const k = 0.045;
  s.scale.set((k * w) / h, k, 1);
  s.center.set(0.5, 0);
  s.renderOrder = 10;
  return s;
}

/**
 * Thick line segments as one InstancedMesh of unit cylinders (radius r, along each segment).
 * setPolyline/setSegments rewrite the instance matrices in place.
 */
class Tubes {
  constructor(capacity, radius, color, opts = {}) {
    this.radius = radius;
    this.capacity = Math.max(1, capacity);
    this.geo = new THREE.CylinderGeometry(1, 1, 1, opts.sides || 8, 1, false);
    this.geo.rotateX(Math.PI / 2);
    this.geo.translate(0, 0, 0.5);
    this.mat = new THREE.MeshLambertMaterial({
      color,
      emissive: color,
      emissiveIntensity: opts.emissive ?? 0.35,
      // late: drawn after the translucent corridors and cells, so those do not veil it
      transparent: !!opts.late || !!opts.opacity,
      opacity: opts.opacity ?? 1,
    });
    this.late = !!opts.late;
    this._make();
  }

  _make() {
    const old = this.mesh;
    this.mesh = new THREE.InstancedMesh(this.geo, this.mat, this.capacity);
    this.mesh.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
    this.mesh.count = 0;
    this.mesh.frustumCulled = false;
    if (this.late) this.mesh.renderOrder = 5;
    if (old) {
      this.mesh.instanceMatrix.array.set(old.instanceMatrix.array.subarray(0, Math.min(old.instanceMatrix.array.length, this.capacity * 16)));
      if (old.parent) old.parent.add(this.mesh);
      old.removeFromParent();
      old.dispose();
    }
    this.a = this.mesh.instanceMatrix.array;
  }

  /** Room for at least n segments (a new, larger instance buffer when needed: rare). */
  reserve(n) {
    if (n <= this.capacity) return;
    this.capacity = Math.ceil(n * 1.5);
    this._make();
  }

  /** Write segment s from (ax,ay,az) to (bx,by,bz); returns whether it was written. */
  put(s, ax, ay, az, bx, by, bz) {
    if (s >= this.capacity) return false;
    const dx = bx - ax;
    const dy = by - ay;
    const dz = bz - az;
    const L = Math.hypot(dx, dy, dz);
    const m = this.a;
    const o = s * 16;
    const r = this.radius;
    if (L < 1e-9) {
      m.fill(0, o, o + 16);
      m[o + 15] = 1;
      return true;
    }
    const ex = dx / L;
    const ey = dy / L;
    const ez = dz / L;
    // u perpendicular to e, w = e x u
    let ux;
    let uy;
    let uz;
    if (Math.abs(ez) < 0.9) {
      ux = -ey;
      uy = ex;
      uz = 0;
    } else {
      ux = 0;
      uy = -ez;
      uz = ey;
    }
    const ul = Math.hypot(ux, uy, uz);
    ux /= ul;
    uy /= ul;
    uz /= ul;
    const wx = ey * uz - ez * uy;
    const wy = ez * ux - ex * uz;
    const wz = ex * uy - ey * ux;
    m[o] = ux * r;
    m[o + 1] = uy * r;
    m[o + 2] = uz * r;
    m[o + 3] = 0;
    m[o + 4] = wx * r;
    m[o + 5] = wy * r;
    m[o + 6] = wz * r;
    m[o + 7] = 0;
    m[o + 8] = dx;
    m[o + 9] = dy;
    m[o + 10] = dz;
    m[o + 11] = 0;
    m[o + 12] = ax;
    m[o + 13] = ay;
    m[o + 14] = az;
    m[o + 15] = 1;
    return true;
  }

  /** Segments between consecutive points of a flat xyz array, starting at segment s0. */
  addPolyline(xyz, s0 = 0) {
    let s = s0;
    for (let i = 3; i + 2 < xyz.length; i += 3) {
      if (!this.put(s, xyz[i - 3], xyz[i - 2], xyz[i - 1], xyz[i], xyz[i + 1], xyz[i + 2])) break;
      s++;
    }
    return s;
  }

  commit(count) {
    this.mesh.count = Math.min(count, this.capacity);
    this.mesh.instanceMatrix.clearUpdateRanges();
    this.mesh.instanceMatrix.addUpdateRange(0, this.mesh.count * 16);
    this.mesh.instanceMatrix.needsUpdate = true;
  }
}

export const VEHICLE_DRAW_SCALE = 1.5;

function makeVehicle() {
  const g = new THREE.Group();
  const body = new THREE.Mesh(
    new THREE.BoxGeometry(0.16, 0.12, 0.06),
    new THREE.MeshLambertMaterial({ color: COLORS.vehicle, emissive: 0x333333 }),
  );
  g.add(body);
  const armMat = new THREE.MeshLambertMaterial({ color: 0x9aa3ad });
  const arm = 0.18; // motor distance from centre
  for (const a of [Math.PI / 4, -Math.PI / 4]) {
    const m = new THREE.Mesh(new THREE.BoxGeometry(2 * arm, 0.025, 0.02), armMat);
    m.rotation.z = a;
    g.add(m);
  }
  const rotorGeo = new THREE.CylinderGeometry(0.1, 0.1, 0.012, 20);
  rotorGeo.rotateX(Math.PI / 2);
  const front = new THREE.MeshLambertMaterial({ color: COLORS.rotorFront, emissive: 0x551010 });
  const back = new THREE.MeshLambertMaterial({ color: COLORS.rotorBack, emissive: 0x111111 });
  for (const [sx, sy] of [
    [1, 1],
    [1, -1],
    [-1, 1],
    [-1, -1],
  ]) {
    const r = new THREE.Mesh(rotorGeo, sx > 0 ? front : back);
    r.position.set((sx * arm) / Math.SQRT2, (sy * arm) / Math.SQRT2, 0.03);
    g.add(r);
  }
  // drawn 1.5x its size so it reads at chase-camera distance; the faint sphere beside it is
  // the true collision radius (simulator: 0.25 m)
  g.scale.setScalar(VEHICLE_DRAW_SCALE);
  const outer = new THREE.Group();
  outer.add(g);
  const halo = new THREE.Mesh(
    new THREE.SphereGeometry(0.25, 20, 14),
    new THREE.MeshBasicMaterial({ color: 0xffffff, transparent: true, opacity: 0.12, depthWrite: false }),
  );
  outer.add(halo);
  return outer;
}

function boxEdges(center, half, yaw = 0) {
  const out = [];
  const c = Math.cos(yaw);
  const s = Math.sin(yaw);
  const corner = (sx, sy, sz) => {
    const x = sx * half[0];
    const y = sy * half[1];
    return [center[0] + c * x - s * y, center[1] + s * x + c * y, center[2] + sz * half[2]];
  };
  const E = [
    [[-1, -1, -1], [1, -1, -1]], [[1, -1, -1], [1, 1, -1]], [[1, 1, -1], [-1, 1, -1]], [[-1, 1, -1], [-1, -1, -1]],
    [[-1, -1, 1], [1, -1, 1]], [[1, -1, 1], [1, 1, 1]], [[1, 1, 1], [-1, 1, 1]], [[-1, 1, 1], [-1, -1, 1]],
    [[-1, -1, -1], [-1, -1, 1]], [[1, -1, -1], [1, -1, 1]], [[1, 1, -1], [1, 1, 1]], [[-1, 1, -1], [-1, 1, 1]],
  ];
  for (const [a, b] of E) out.push(...corner(...a), ...corner(...b));
  return out;
}

const UNIT_BOX_EDGES = new Float32Array(boxEdges([0, 0, 0], [1, 1, 1]));

/**
 * Screen-door fade of a material's fragments closer to the camera than fade.far (fully gone at
 * fade.near): obstacles between the camera and the vehicle stop hiding it, without the sorting
 * problems of real transparency.
 */
function addNearFade(mat, fade) {
  mat.onBeforeCompile = (shader) => {
    shader.uniforms.fadeNear = fade.near;
    shader.uniforms.fadeFar = fade.far;
    shader.vertexShader = shader.vertexShader
      .replace('void main() {', 'varying float vFadeDist;\nvoid main() {')
      .replace('#include <project_vertex>', '#include <project_vertex>\n\tvFadeDist = length(mvPosition.xyz);');
    shader.fragmentShader = shader.fragmentShader
      .replace('void main() {', 'uniform float fadeNear;\nuniform float fadeFar;\nvarying float vFadeDist;\nvoid main() {')
      .replace(
        '#include <clipping_planes_fragment>',
        `#include <clipping_planes_fragment>
        if (fadeFar > 0.0) {
          float keep = smoothstep(fadeNear, fadeFar, vFadeDist);
          // per-pixel threshold in [0, 1): interleaved gradient noise
          float thr = fract(52.9829189 * fract(dot(floor(gl_FragCoord.xy), vec2(0.06711056, 0.00583715))));
          if (keep < thr) discard;
        }`,
      );
  };
  mat.customProgramCacheKey = () => 'near-fade';
}

/**
 * Lighting baked into vertex colours (a fixed sun and sky), for an unlit material: software
 * WebGL (SwiftShader) spends most of a frame shading the obstacles, and an unlit shader costs
 * about half of a lit one per pixel.
 */
const SUN = new THREE.Vector3(-0.4, -0.6, 1).normalize();
function bakeLighting(geo, color) {
  const n = geo.attributes.normal;
  const base = new THREE.Color(color);
  const col = new Float32Array(n.count * 3);
  for (let i = 0; i < n.count; i++) {
    const nx = n.getX(i);
    const ny = n.getY(i);
    const nz = n.getZ(i);
    const sun = Math.max(0, nx * SUN.x + ny * SUN.y + nz * SUN.z);
    const sky = 0.5 + 0.5 * nz;
    const k = 0.38 + 0.22 * sky + 0.5 * sun;
    col[3 * i] = base.r * k;
    col[3 * i + 1] = base.g * k;
    col[3 * i + 2] = base.b * k;
  }
  geo.setAttribute('color', new THREE.BufferAttribute(col, 3));
  return geo;
}

export class RunView {
  constructor(run) {
    this.run = run;
    const { header, frames, info } = run;
    this.frames = frames;
    this.group = new THREE.Group();
    this.layerGroups = {};
    for (const l of LAYERS) {
      if (l.key === 'truth') continue;
      const g = new THREE.Group();
      g.name = l.key;
      this.layerGroups[l.key] = g;
      this.group.add(g);
    }
    this.markers = new THREE.Group();
    this.group.add(this.markers);
    this.truthColours = false;
    this.current = -1;
    // statics closer to the camera than the vehicle fade out (see addNearFade)
    this.fade = { near: { value: 0 }, far: { value: 0 } };
    this.polyCache = new Map();

    this.bmin = Array.isArray(header.bounds_min) ? header.bounds_min : null;
    this.bmax = Array.isArray(header.bounds_max) ? header.bounds_max : null;
    this.extent = this._extent();
    this.focus = this._focusExtent();

    this._buildWorld(header);
    this._buildMarkers(header, run.end);
    this._buildObjects(header);
    this._buildVehicle();
    this._buildTrajectory();
    this._buildPoints(info.maxPoints);
    this._buildTracks(info.maxTracks, info.maxPredPoints);
    this._buildDyn(info.maxDyn);
    this.path = new Tubes(Math.max(1, info.maxPath - 1), 0.045, COLORS.path, { late: true });
    this.layerGroups.path.add(this.path.mesh);
    this.mpc = new Tubes(Math.max(1, info.maxMpc - 1), 0.04, COLORS.mpc, { late: true });
    this.layerGroups.mpc.add(this.mpc.mesh);
    this._buildCorridors(Math.max(2, info.maxPolytopes), info.maxPlanes);
  }

  _extent() {
    const lo = [Infinity, Infinity, Infinity];
    const hi = [-Infinity, -Infinity, -Infinity];
    const add = (p) => {
      if (!p) return;
      for (let i = 0; i < 3; i++) {
        lo[i] = Math.min(lo[i], p[i]);
        hi[i] = Math.max(hi[i], p[i]);
      }
    };
    add(this.bmin);
    add(this.bmax);
    add(this.run.header.start);
    add(this.run.header.goal);
    for (const f of this.frames) add(f.p);
    if (!Number.isFinite(lo[0])) return { lo: [-5, -5, 0], hi: [5, 5, 3] };
    return { lo, hi };
  }

  /** What the overview frames: start, goal, the flight and the static obstacles. */
  _focusExtent() {
    const lo = [Infinity, Infinity, Infinity];
    const hi = [-Infinity, -Infinity, -Infinity];
    const add = (p, r = 0) => {
      if (!p) return;
      for (let i = 0; i < 3; i++) {
        lo[i] = Math.min(lo[i], p[i] - r);
        hi[i] = Math.max(hi[i], p[i] + r);
      }
    };
    const h = this.run.header;
    add(h.start, 1);
    add(h.goal, 1);
    for (const f of this.frames) add(f.p, 1);
    for (const s of Array.isArray(h.statics) ? h.statics : []) if (s && Array.isArray(s.center)) add(s.center);
    if (!Number.isFinite(lo[0])) return this.extent;
    // stay inside the flight bounds (statics outside them do not matter)
    for (let i = 0; i < 3; i++) {
      if (this.bmin) lo[i] = Math.max(lo[i], this.bmin[i]);
      if (this.bmax) hi[i] = Math.min(hi[i], this.bmax[i]);
      if (!(hi[i] > lo[i])) return this.extent;
    }
    return { lo, hi };
  }

  _buildWorld(h) {
    const g = this.layerGroups.world;
    const { lo, hi } = this.extent;
    const cx = 0.5 * (lo[0] + hi[0]);
    const cy = 0.5 * (lo[1] + hi[1]);
    const size = Math.max(hi[0] - lo[0], hi[1] - lo[1]) + 20;
    const z0 = h.ground ? 0 : lo[2];
    if (h.ground) {
      // Flat and lit the same everywhere: an unlit colour looks the same and costs less.
      // Subdivided: one huge two-triangle quad gets wrong depth in software rasterisers
      // (SwiftShader drew it in front of everything from some viewpoints).
      const seg = Math.max(1, Math.ceil(size / 4));
      const plane = new THREE.Mesh(new THREE.PlaneGeometry(size, size, seg, seg), new THREE.MeshBasicMaterial({ color: COLORS.ground }));
      plane.position.set(cx, cy, 0);
      g.add(plane);
    }
    const step = 1;
    const div = Math.round(size / step);
    const grid = new THREE.GridHelper(div * step, div, COLORS.gridMajor, COLORS.grid);
    grid.rotation.x = Math.PI / 2;
    grid.position.set(cx, cy, z0 + 0.003);
    grid.material.transparent = true;
    grid.material.opacity = h.ground ? 0.55 : 0.3;
    g.add(grid);
    // 5 m grid on top, brighter
    const div5 = Math.round(size / 5);
    const grid5 = new THREE.GridHelper(div5 * 5, div5, COLORS.gridMajor, COLORS.gridMajor);
    grid5.rotation.x = Math.PI / 2;
    grid5.position.set(cx, cy, z0 + 0.005);
    g.add(grid5);

    if (this.bmin && this.bmax) {
      const c = [0, 1, 2].map((i) => 0.5 * (this.bmin[i] + this.bmax[i]));
      const hs = [0, 1, 2].map((i) => 0.5 * (this.bmax[i] - this.bmin[i]));
      const geo = new THREE.BufferGeometry();
      geo.setAttribute('position', new THREE.Float32BufferAttribute(boxEdges(c, hs), 3));
      g.add(new THREE.LineSegments(geo, new THREE.LineBasicMaterial({ color: COLORS.bounds, transparent: true, opacity: 0.7 })));
    }

    const statics = Array.isArray(h.statics) ? h.statics : [];
    const boxes = [];
    const cyls = [];
    const spheres = [];
    for (const s of statics) {
      if (!s || !Array.isArray(s.center)) continue;
      if (s.type === 'box' && Array.isArray(s.size)) boxes.push(s);
      else if (s.type === 'cylinder' && s.radius > 0 && s.height > 0) cyls.push(s);
      else if (s.type === 'sphere' && s.radius > 0) spheres.push(s);
    }
    const mat = new THREE.MeshBasicMaterial({ vertexColors: true });
    addNearFade(mat, this.fade);
    const m4 = new THREE.Matrix4();
    const q = new THREE.Quaternion();
    const z = new THREE.Vector3(0, 0, 1);
    const v = new THREE.Vector3();
    const sc = new THREE.Vector3();
    const add = (geo, list, fill) => {
      if (!list.length) return;
      const im = new THREE.InstancedMesh(geo, mat, list.length);
      list.forEach((s, i) => {
        fill(s);
        m4.compose(v, q, sc);
        im.setMatrixAt(i, m4);
      });
      im.computeBoundingSphere();
      g.add(im);
    };
    add(bakeLighting(new THREE.BoxGeometry(1, 1, 1), COLORS.statics), boxes, (s) => {
      v.fromArray(s.center);
      q.setFromAxisAngle(z, s.yaw_rad || 0);
      sc.fromArray(s.size);
    });
    const cg = new THREE.CylinderGeometry(1, 1, 1, 16);
    cg.rotateX(Math.PI / 2);
    add(bakeLighting(cg, COLORS.statics), cyls, (s) => {
      v.fromArray(s.center);
      q.identity();
      sc.set(s.radius, s.radius, s.height);
    });
    add(bakeLighting(new THREE.SphereGeometry(1, 20, 14), COLORS.statics), spheres, (s) => {
      v.fromArray(s.center);
      q.identity();
      sc.setScalar(s.radius);
    });
    if (boxes.length) {
      const e = [];
      for (const s of boxes) e.push(...boxEdges(s.center, s.size.map((x) => x / 2), s.yaw_rad || 0));
      const geo = new THREE.BufferGeometry();
      geo.setAttribute('position', new THREE.Float32BufferAttribute(e, 3));
      g.add(new THREE.LineSegments(geo, new THREE.LineBasicMaterial({ color: 0x6f675a })));
    }
  }

  _buildMarkers(h, end) {
    const g = this.markers;
    const pole = (p, color, text, radius) => {
      const grp = new THREE.Group();
      const ring = new THREE.Mesh(
        new THREE.TorusGeometry(radius, 0.04, 8, 40),
        new THREE.MeshBasicMaterial({ color }),
      );
      grp.add(ring);
      const ball = new THREE.Mesh(new THREE.SphereGeometry(0.12, 16, 12), new THREE.MeshBasicMaterial({ color }));
      grp.add(ball);
      const stickGeo = new THREE.CylinderGeometry(0.015, 0.015, 1, 6);
      stickGeo.rotateX(Math.PI / 2);
      stickGeo.translate(0, 0, -0.5);
      const stick = new THREE.Mesh(stickGeo, new THREE.MeshBasicMaterial({ color, transparent: true, opacity: 0.6 }));
      stick.scale.z = Math.max(0.01, p[2]);
      grp.add(stick);
      const lab = makeLabel(text, hex(color));
      lab.position.set(0, 0, radius + 0.2);
      grp.add(lab);
      grp.position.fromArray(p);
      g.add(grp);
      return grp;
    };
    if (Array.isArray(h.start)) pole(h.start, COLORS.start, 'start', 0.35);
    if (Array.isArray(h.goal)) pole(h.goal, COLORS.goal, 'goal', Math.max(0.2, h.goal_tolerance_m || 0.5));
    this.collision = null;
    if (end && !end.success && end.endP) {
      const grp = new THREE.Group();
      const s = new THREE.Mesh(
        new THREE.SphereGeometry(0.45, 24, 16),
        new THREE.MeshBasicMaterial({ color: COLORS.collision, transparent: true, opacity: 0.35, depthWrite: false }),
      );
      grp.add(s);
      const core = new THREE.Mesh(new THREE.SphereGeometry(0.08, 12, 8), new THREE.MeshBasicMaterial({ color: COLORS.collision }));
      grp.add(core);
      for (const ax of ['x', 'y', 'z']) {
        const r = new THREE.Mesh(new THREE.TorusGeometry(0.45, 0.025, 6, 40), new THREE.MeshBasicMaterial({ color: COLORS.collision }));
        if (ax === 'x') r.rotation.y = Math.PI / 2;
        if (ax === 'y') r.rotation.x = Math.PI / 2;
        grp.add(r);
      }
      const what = end.outcome && end.outcome.startsWith('collision') ? 'collision' : end.outcome || 'end';
      const lab = makeLabel(`\u2716 ${what}`, '#ff6b6b');
      lab.position.set(0, 0, 0.6);
      grp.add(lab);
      grp.position.fromArray(end.endP);
      g.add(grp);
      this.collision = grp;
    }
  }

  _buildObjects(h) {
    const g = this.layerGroups.objects;
    this.objects = new Map();
    const mat = new THREE.MeshLambertMaterial({ color: COLORS.moving, emissive: 0x5a2a00 });
    const edgeMat = new THREE.LineBasicMaterial({ color: 0xffd29a });
    for (const o of Array.isArray(h.moving) ? h.moving : []) {
      if (!o) continue;
      let mesh;
      if (o.type === 'sphere') mesh = new THREE.Mesh(new THREE.SphereGeometry(o.radius || 0.3, 24, 16), mat);
      else if (o.type === 'cylinder') {
        const geo = new THREE.CylinderGeometry(o.radius || 0.3, o.radius || 0.3, o.height || 1, 20);
        geo.rotateX(Math.PI / 2);
        mesh = new THREE.Mesh(geo, mat);
      } else if (o.type === 'box') {
        const s = Array.isArray(o.size) ? o.size : [1, 1, 1];
        mesh = new THREE.Mesh(new THREE.BoxGeometry(s[0], s[1], s[2]), mat);
        mesh.rotation.z = o.yaw_rad || 0;
        const eg = new THREE.BufferGeometry();
        eg.setAttribute('position', new THREE.Float32BufferAttribute(boxEdges([0, 0, 0], s.map((x) => x / 2)), 3));
        mesh.add(new THREE.LineSegments(eg, edgeMat));
      } else mesh = new THREE.Mesh(new THREE.SphereGeometry(0.3, 16, 12), mat);
      mesh.visible = false;
      mesh.name = String(o.name || o.id);
      g.add(mesh);
      this.objects.set(o.id, mesh);
    }
  }

  _buildVehicle() {
    this.vehicle = makeVehicle();
    this.group.add(this.vehicle);
  }

  _buildTrajectory() {
    // One tube per consecutive pair of vehicle positions, all written once; playback only
    // changes how many are drawn.
    const pts = [];
    this.trajCount = new Int32Array(this.frames.length);
    for (let i = 0; i < this.frames.length; i++) {
      const p = this.frames[i].p;
      if (p) {
        pts.push(p);
      }
      this.trajCount[i] = Math.max(0, pts.length - 1);
    }
    this.traj = new Tubes(Math.max(1, pts.length - 1), 0.03, COLORS.trajectory, { sides: 6, emissive: 0.5, late: true });
    for (let i = 1; i < pts.length; i++) {
      const a = pts[i - 1];
      const b = pts[i];
      this.traj.put(i - 1, a[0], a[1], a[2], b[0], b[1], b[2]);
    }
    this.traj.mesh.instanceMatrix.needsUpdate = true;
    this.traj.mesh.count = 0;
    this.layerGroups.trajectory.add(this.traj.mesh);
  }

  _buildPoints(cap) {
    // Two clouds: static/unknown points small, dynamic ones (by label, or by truth) larger and
    // drawn late so that the translucent cells and corridors do not hide them.
    cap = Math.max(1, cap);
    const cloud = (size, vertexColors, late) => {
      const geo = new THREE.BufferGeometry();
      const pos = new THREE.BufferAttribute(new Float32Array(cap * 3), 3).setUsage(THREE.DynamicDrawUsage);
      geo.setAttribute('position', pos);
      let col = null;
      if (vertexColors) {
        col = new THREE.BufferAttribute(new Float32Array(cap * 3), 3).setUsage(THREE.DynamicDrawUsage);
        geo.setAttribute('color', col);
      }
      geo.setDrawRange(0, 0);
      const mat = new THREE.PointsMaterial({
        size,
        sizeAttenuation: false,
        vertexColors,
        color: vertexColors ? 0xffffff : COLORS.pointDynamic,
        transparent: late,
      });
      const pts = new THREE.Points(geo, mat);
      pts.frustumCulled = false;
      if (late) pts.renderOrder = 6;
      this.layerGroups.points.add(pts);
      return { pts, pos, col };
    };
    this.cloud = cloud(3.5, true, false);
    this.hiCloud = cloud(6, false, true);
    this.points = this.cloud.pts;
    const lin = (c) => _c.set(c).toArray([]);
    this.palette = [lin(COLORS.pointUnknown), lin(COLORS.pointStatic), lin(COLORS.pointDynamic)];
  }

  /** Split the frame's points into the two clouds, coloured by label or by truth. */
  _updatePoints(f) {
    const pts = f.points;
    const src = this.truthColours ? pts.truth : pts.label;
    const P = pts.pos;
    const a = this.cloud.pos.array;
    const c = this.cloud.col.array;
    const h = this.hiCloud.pos.array;
    const pal = this.palette;
    const cap = this.cloud.pos.count;
    let n = 0;
    let m = 0;
    for (let i = 0; i < pts.count; i++) {
      const k = this.truthColours ? (src[i] ? 2 : 1) : src[i];
      if (k === 2) {
        if (m >= cap) continue;
        h[3 * m] = P[3 * i];
        h[3 * m + 1] = P[3 * i + 1];
        h[3 * m + 2] = P[3 * i + 2];
        m++;
      } else {
        if (n >= cap) continue;
        a[3 * n] = P[3 * i];
        a[3 * n + 1] = P[3 * i + 1];
        a[3 * n + 2] = P[3 * i + 2];
        const col = pal[k] || pal[0];
        c[3 * n] = col[0];
        c[3 * n + 1] = col[1];
        c[3 * n + 2] = col[2];
        n++;
      }
    }
    for (const [attr, count] of [
      [this.cloud.pos, n],
      [this.cloud.col, n],
      [this.hiCloud.pos, m],
    ]) {
      attr.clearUpdateRanges();
      attr.addUpdateRange(0, count * 3);
      attr.needsUpdate = true;
    }
    this.cloud.pts.geometry.setDrawRange(0, n);
    this.hiCloud.pts.geometry.setDrawRange(0, m);
  }

  _buildTracks(maxTracks, maxPred) {
    // edges of the tracked boxes (12 per box) and the predicted centres, as thick lines; a faint
    // fill per box
    this.trackEdges = new Tubes(12 * Math.max(1, maxTracks), 0.022, COLORS.track, { sides: 6, emissive: 0.6, late: true });
    this.layerGroups.tracks.add(this.trackEdges.mesh);
    this.trackFills = [];
    this.trackFillMat = new THREE.MeshBasicMaterial({ color: COLORS.track, transparent: true, opacity: 0.1, depthWrite: false });
    this.trackFillGeo = new THREE.BoxGeometry(2, 2, 2);
    this._growTracks(Math.max(1, maxTracks));
    this.pred = new Tubes(Math.max(1, maxPred), 0.03, COLORS.prediction, { sides: 6, emissive: 0.6, late: true });
    this.layerGroups.tracks.add(this.pred.mesh);
  }

  _growTracks(n) {
    while (this.trackFills.length < n) {
      const b = new THREE.Mesh(this.trackFillGeo, this.trackFillMat);
      b.visible = false;
      this.layerGroups.tracks.add(b);
      this.trackFills.push(b);
    }
    this.trackEdges.reserve(12 * n);
  }

  _buildDyn(cap) {
    this.dynCap = Math.max(1, cap);
    const mat = new THREE.MeshLambertMaterial({
      color: COLORS.dyn,
      emissive: 0x661818,
      transparent: true,
      // a swept volume is many cells deep: faint cells still add up to a solid-looking region
      opacity: 0.09,
      depthWrite: false,
    });
    this.dynMat = mat;
    this.dynGeo = new THREE.BoxGeometry(1, 1, 1);
    this._makeDynMesh();
  }

  _makeDynMesh() {
    if (this.dyn) {
      this.layerGroups.dyn.remove(this.dyn);
      this.dyn.dispose();
    }
    this.dyn = new THREE.InstancedMesh(this.dynGeo, this.dynMat, this.dynCap);
    this.dyn.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
    this.dyn.count = 0;
    this.dyn.frustumCulled = false;
    this.layerGroups.dyn.add(this.dyn);
  }

  _buildCorridors(nPoly, maxPlanes) {
    this.corr = [];
    for (let i = 0; i < nPoly; i++) {
      const color = COLORS.corridor[i % 2];
      const faceGeo = new THREE.BufferGeometry();
      const edgeGeo = new THREE.BufferGeometry();
      const faces = new THREE.Mesh(
        faceGeo,
        new THREE.MeshBasicMaterial({ color, transparent: true, opacity: 0.1, side: THREE.DoubleSide, depthWrite: false }),
      );
      const edges = new THREE.LineSegments(edgeGeo, new THREE.LineBasicMaterial({ color, transparent: true, opacity: 0.85 }));
      faces.frustumCulled = false;
      edges.frustumCulled = false;
      faces.renderOrder = 2;
      const c = { faces, edges, faceGeo, edgeGeo, triCap: 0, edgeCap: 0 };
      this._sizeCorridor(c, 4 * maxPlanes + 8, 6 * maxPlanes + 12);
      this.layerGroups.corridors.add(faces, edges);
      this.corr.push(c);
    }
  }

  _sizeCorridor(c, tris, segs) {
    if (tris > c.triCap) {
      c.triCap = tris;
      c.triAttr = new THREE.BufferAttribute(new Float32Array(tris * 9), 3).setUsage(THREE.DynamicDrawUsage);
      c.faceGeo.setAttribute('position', c.triAttr);
    }
    if (segs > c.edgeCap) {
      c.edgeCap = segs;
      c.edgeAttr = new THREE.BufferAttribute(new Float32Array(segs * 6), 3).setUsage(THREE.DynamicDrawUsage);
      c.edgeGeo.setAttribute('position', c.edgeAttr);
    }
  }

  corridorBuffers(i) {
    let v = this.polyCache.get(i);
    if (!v) {
      v = this.frames[i].corridor.map((rows) => polytopeBuffers(rows));
      this.polyCache.set(i, v);
    }
    return v;
  }

  setTruthColours(on) {
    this.truthColours = !!on;
    if (this.current >= 0) this._updatePoints(this.frames[this.current]);
  }

  setLayerVisible(key, on) {
    if (key === 'truth') return this.setTruthColours(on);
    const g = this.layerGroups[key];
    if (g) g.visible = !!on;
  }

  /** Show frame i. */
  update(i) {
    const f = this.frames[i];
    if (!f) return;
    this.current = i;

    // vehicle
    if (f.p) {
      this.vehicle.visible = true;
      this.vehicle.position.fromArray(f.p);
      if (f.q) this.vehicle.quaternion.set(f.q[1], f.q[2], f.q[3], f.q[0]).normalize();
    } else this.vehicle.visible = false;

    // trajectory
    this.traj.mesh.count = this.trajCount[i];

    // points
    this._updatePoints(f);

    // moving objects
    for (const m of this.objects.values()) m.visible = false;
    for (const o of f.objects) {
      const m = this.objects.get(o.id);
      if (m) {
        m.position.fromArray(o.center);
        m.visible = true;
      }
    }

    // tracks and predictions
    if (f.tracks.length > this.trackFills.length) this._growTracks(f.tracks.length);
    let s = 0;
    let e = 0;
    for (let k = 0; k < this.trackFills.length; k++) {
      const b = this.trackFills[k];
      const t = f.tracks[k];
      if (!t) {
        b.visible = false;
        continue;
      }
      const hx = Math.max(t.half[0], 0.01);
      const hy = Math.max(t.half[1], 0.01);
      const hz = Math.max(t.half[2], 0.01);
      b.visible = true;
      b.position.fromArray(t.center);
      b.scale.set(hx, hy, hz);
      const E = UNIT_BOX_EDGES;
      const [cx, cy, cz] = t.center;
      for (let j = 0; j < 24; j += 2) {
        const a = 3 * j;
        this.trackEdges.put(e++, cx + E[a] * hx, cy + E[a + 1] * hy, cz + E[a + 2] * hz, cx + E[a + 3] * hx, cy + E[a + 4] * hy, cz + E[a + 5] * hz);
      }
      // first prediction segment starts at the track's centre
      const pr = t.pred;
      if (pr.length >= 3) {
        this.pred.reserve(s + pr.length / 3);
        if (this.pred.put(s, cx, cy, cz, pr[0], pr[1], pr[2])) s++;
        s = this.pred.addPolyline(pr, s);
      }
    }
    this.trackEdges.commit(e);
    this.pred.commit(s);

    // dynamic cells
    const d = f.dyn;
    const nc = d ? d.cells.length / 3 : 0;
    if (nc > this.dynCap) {
      this.dynCap = Math.ceil(nc * 1.5);
      this._makeDynMesh();
    }
    if (nc > 0) {
      const R = d.res;
      const a = this.dyn.instanceMatrix.array;
      const c = d.cells;
      for (let k = 0; k < nc; k++) {
        const o = 16 * k;
        a[o] = R;
        a[o + 1] = 0;
        a[o + 2] = 0;
        a[o + 3] = 0;
        a[o + 4] = 0;
        a[o + 5] = R;
        a[o + 6] = 0;
        a[o + 7] = 0;
        a[o + 8] = 0;
        a[o + 9] = 0;
        a[o + 10] = R;
        a[o + 11] = 0;
        a[o + 12] = (c[3 * k] + 0.5) * R;
        a[o + 13] = (c[3 * k + 1] + 0.5) * R;
        a[o + 14] = (c[3 * k + 2] + 0.5) * R;
        a[o + 15] = 1;
      }
      this.dyn.instanceMatrix.clearUpdateRanges();
      this.dyn.instanceMatrix.addUpdateRange(0, nc * 16);
      this.dyn.instanceMatrix.needsUpdate = true;
    }
    this.dyn.count = nc;

    // path and MPC
    this.path.commit(this.path.addPolyline(f.path));
    this.mpc.commit(this.mpc.addPolyline(f.mpc));

    // corridors
    const bufs = this.layerGroups.corridors.visible ? this.corridorBuffers(i) : [];
    this._corrFrame = this.layerGroups.corridors.visible ? i : -1;
    for (let k = 0; k < this.corr.length; k++) {
      const c = this.corr[k];
      const b = bufs[k];
      if (!b) {
        c.faceGeo.setDrawRange(0, 0);
        c.edgeGeo.setDrawRange(0, 0);
        continue;
      }
      this._sizeCorridor(c, b.tris.length / 9, b.edges.length / 6);
      c.triAttr.array.set(b.tris);
      c.triAttr.clearUpdateRanges();
      c.triAttr.addUpdateRange(0, b.tris.length);
      c.triAttr.needsUpdate = true;
      c.edgeAttr.array.set(b.edges);
      c.edgeAttr.clearUpdateRanges();
      c.edgeAttr.addUpdateRange(0, b.edges.length);
      c.edgeAttr.needsUpdate = true;
      c.faceGeo.setDrawRange(0, b.tris.length / 3);
      c.edgeGeo.setDrawRange(0, b.edges.length / 3);
    }
  }

  /** Call after the corridor layer is switched on: corridors are skipped while hidden. */
  refreshCorridors() {
    if (this.current >= 0 && this._corrFrame !== this.current) this.update(this.current);
  }

  /** Fade statics nearer to the camera than the given distances [m]; far <= 0 turns it off. */
  setNearFade(near, far) {
    this.fade.near.value = near;
    this.fade.far.value = far;
  }

  /** What is drawn now (for tests): instance/vertex counts of the per-frame layers. */
  drawnCounts() {
    return {
      frame: this.current,
      points: this.cloud.pts.geometry.drawRange.count + this.hiCloud.pts.geometry.drawRange.count,
      dynamicPoints: this.hiCloud.pts.geometry.drawRange.count,
      trajectorySegments: this.traj.mesh.count,
      trackBoxes: this.trackFills.filter((b) => b.visible).length,
      trackEdgeSegments: this.trackEdges.mesh.count,
      predictionSegments: this.pred.mesh.count,
      dynCells: this.dyn.count,
      pathSegments: this.path.mesh.count,
      mpcSegments: this.mpc.mesh.count,
      corridorTriangles: this.corr.map((c) => Math.min(c.faceGeo.drawRange.count, 1e9) / 3),
      movingObjects: [...this.objects.values()].filter((m) => m.visible).length,
      collisionMarker: !!this.collision,
      layers: Object.fromEntries(Object.entries(this.layerGroups).map(([k, g]) => [k, g.visible])),
    };
  }

  /** Counts shown in the HUD. */
  frameStats(i) {
    const f = this.frames[i];
    let dynPts = 0;
    const lab = f.points.label;
    for (let k = 0; k < f.points.count; k++) if (lab[k] === 2) dynPts++;
    return {
      points: f.points.count,
      dynPoints: dynPts,
      tracks: f.tracks.length,
      cells: f.dyn ? f.dyn.cells.length / 3 : null,
      polytopes: f.corridor.length,
    };
  }

  dispose() {
    this.group.traverse((o) => {
      if (o.geometry) o.geometry.dispose();
      if (o.material) {
        const ms = Array.isArray(o.material) ? o.material : [o.material];
        for (const m of ms) {
          if (m.map) m.map.dispose();
          m.dispose();
        }
      }
      if (o.isInstancedMesh) o.dispose();
    });
    if (this.group.parent) this.group.parent.remove(this.group);
  }
}
