// Convex polytope {x : n_i . x <= d_i} from its half-spaces: vertices by enumerating plane
// triples and keeping the intersection points that satisfy every half-space, then one face
// polygon per plane (the vertices on it, ordered by angle about their centroid).
// Pure JS; the corridors of a frame have a few to a few tens of planes.

const TOL_INSIDE = 1e-6; // metres: slack when testing a vertex against the half-spaces
const TOL_ON = 1e-5; // metres: a vertex lies on a plane
const TOL_SAME = 1e-6; // metres: two vertices are one

/** Normalised planes, duplicates and parallel looser copies removed. rows: flat [nx,ny,nz,d]*. */
export function normalisePlanes(rows) {
  const out = [];
  for (let i = 0; i + 3 < rows.length; i += 4) {
    const nx = rows[i];
    const ny = rows[i + 1];
    const nz = rows[i + 2];
    const len = Math.hypot(nx, ny, nz);
    if (!(len > 1e-12)) continue;
    const p = [nx / len, ny / len, nz / len, rows[i + 3] / len];
    let merged = false;
    for (const q of out) {
      if (Math.abs(q[0] - p[0]) < 1e-9 && Math.abs(q[1] - p[1]) < 1e-9 && Math.abs(q[2] - p[2]) < 1e-9) {
        q[3] = Math.min(q[3], p[3]); // same direction: the tighter one bounds
        merged = true;
        break;
      }
    }
    if (!merged) out.push(p);
  }
  return out;
}

/**
 * @param {ArrayLike<number>} rows flat [nx, ny, nz, d] per half-space (n . x <= d)
 * @returns {{vertices: number[][], faces: number[][]}} faces as ordered vertex indices; empty
 *   when the polytope is empty, degenerate or unbounded in a way no three planes close.
 */
export function polytope(rows) {
  const P = normalisePlanes(rows);
  const m = P.length;
  const vertices = [];
  for (let i = 0; i < m; i++) {
    const a = P[i];
    for (let j = i + 1; j < m; j++) {
      const b = P[j];
      // b x c etc. for Cramer's rule
      for (let k = j + 1; k < m; k++) {
        const c = P[k];
        const bcx = b[1] * c[2] - b[2] * c[1];
        const bcy = b[2] * c[0] - b[0] * c[2];
        const bcz = b[0] * c[1] - b[1] * c[0];
        const det = a[0] * bcx + a[1] * bcy + a[2] * bcz;
        if (Math.abs(det) < 1e-9) continue;
        const cax = c[1] * a[2] - c[2] * a[1];
        const cay = c[2] * a[0] - c[0] * a[2];
        const caz = c[0] * a[1] - c[1] * a[0];
        const abx = a[1] * b[2] - a[2] * b[1];
        const aby = a[2] * b[0] - a[0] * b[2];
        const abz = a[0] * b[1] - a[1] * b[0];
        const x = (a[3] * bcx + b[3] * cax + c[3] * abx) / det;
        const y = (a[3] * bcy + b[3] * cay + c[3] * aby) / det;
        const z = (a[3] * bcz + b[3] * caz + c[3] * abz) / det;
        let inside = true;
        for (let l = 0; l < m; l++) {
          const q = P[l];
          if (q[0] * x + q[1] * y + q[2] * z > q[3] + TOL_INSIDE * (1 + Math.abs(q[3]))) {
            inside = false;
            break;
          }
        }
        if (!inside) continue;
        let dup = false;
        for (const v of vertices) {
          if (Math.abs(v[0] - x) < TOL_SAME && Math.abs(v[1] - y) < TOL_SAME && Math.abs(v[2] - z) < TOL_SAME) {
            dup = true;
            break;
          }
        }
        if (!dup) vertices.push([x, y, z]);
      }
    }
  }
  const faces = [];
  if (vertices.length < 4) return { vertices, faces };
  for (const q of P) {
    const on = [];
    for (let v = 0; v < vertices.length; v++) {
      const p = vertices[v];
      if (Math.abs(q[0] * p[0] + q[1] * p[1] + q[2] * p[2] - q[3]) < TOL_ON * (1 + Math.abs(q[3]))) on.push(v);
    }
    if (on.length < 3) continue;
    let cx = 0;
    let cy = 0;
    let cz = 0;
    for (const v of on) {
      cx += vertices[v][0];
      cy += vertices[v][1];
      cz += vertices[v][2];
    }
    cx /= on.length;
    cy /= on.length;
    cz /= on.length;
    // Orthonormal basis (u, w) of the plane, with u x w = n so the order is counter-clockwise
    // seen from outside.
    const n = q;
    const ref = Math.abs(n[0]) < 0.9 ? [1, 0, 0] : [0, 1, 0];
    let ux = ref[1] * n[2] - ref[2] * n[1];
    let uy = ref[2] * n[0] - ref[0] * n[2];
    let uz = ref[0] * n[1] - ref[1] * n[0];
    const ul = Math.hypot(ux, uy, uz);
    ux /= ul;
    uy /= ul;
    uz /= ul;
    const wx = n[1] * uz - n[2] * uy;
    const wy = n[2] * ux - n[0] * uz;
    const wz = n[0] * uy - n[1] * ux;
    const ang = new Map();
    for (const v of on) {
      const dx = vertices[v][0] - cx;
      const dy = vertices[v][1] - cy;
      const dz = vertices[v][2] - cz;
      ang.set(v, Math.atan2(dx * wx + dy * wy + dz * wz, dx * ux + dy * uy + dz * uz));
    }
    on.sort((p, r) => ang.get(p) - ang.get(r));
    faces.push(on);
  }
  return { vertices, faces };
}

/**
 * Flat triangle and edge buffers of a polytope, ready for a BufferGeometry.
 * @returns {{tris: Float32Array, edges: Float32Array}} tris: 9 floats per triangle, edges: 6 per segment
 */
export function polytopeBuffers(rows) {
  const { vertices, faces } = polytope(rows);
  let nt = 0;
  let ne = 0;
  for (const f of faces) {
    nt += f.length - 2;
    ne += f.length;
  }
  const tris = new Float32Array(nt * 9);
  const edges = new Float32Array(ne * 6);
  let it = 0;
  let ie = 0;
  for (const f of faces) {
    const a = vertices[f[0]];
    for (let i = 1; i + 1 < f.length; i++) {
      const b = vertices[f[i]];
      const c = vertices[f[i + 1]];
      tris.set(a, it);
      tris.set(b, it + 3);
      tris.set(c, it + 6);
      it += 9;
    }
    for (let i = 0; i < f.length; i++) {
      edges.set(vertices[f[i]], ie);
      edges.set(vertices[f[(i + 1) % f.length]], ie + 3);
      ie += 6;
    }
  }
  return { tris, edges };
}
