/**
 * True orthographic views (docs/viewer.md, "Section plane, views and surface shading"): a three.js
 * `OrthographicCamera` that the viewer draws with while its orthographic mode is on.
 *
 * The perspective camera stays the one the orbit controls, tours, camera paths and `getCamera`
 * move; the orthographic camera follows it every frame: the same orientation, a view height of
 * `2 · depth · tan(fovY / 2)` world units (`depth`: the orbit target's depth in the perspective
 * camera), so a wheel dolly still zooms and the picture matches the perspective one at the target.
 * Its eye sits `ORTHO_DISTANCE` radii behind the target on the same axis. The G-buffer pass and the
 * MLP are unchanged: they take the view direction `normalize(P − eye)`, which from that far is within
 * 0.23° of the camera's axis (a true orthographic ray would be the axis itself), and picking stays
 * `eye + dir · dist`, exact for any projection. The image scale is the same at every depth:
 * `h / (2 · halfHeight)` pixels per world unit, which the scale bar and the PNG export use.
 */

import * as THREE from 'three';

/** Radii between the orthographic eye and the orbit target. */
export const ORTHO_DISTANCE = 250;

/** Half the view height (world units) of the orthographic view that matches `persp` at `target`. */
export function orthoHalfHeight(persp: THREE.PerspectiveCamera, target: THREE.Vector3, radius: number): number {
  const fwd = new THREE.Vector3(0, 0, -1).applyQuaternion(persp.quaternion);
  const depth = Math.max(target.clone().sub(persp.position).dot(fwd), 1e-6 * radius);
  return depth * Math.tan(THREE.MathUtils.degToRad(persp.fov / 2));
}

/**
 * Put `ortho` on the axis of `persp` (its orientation and up, the eye `ORTHO_DISTANCE` radii behind
 * `target`), framing `2 · halfHeight` world units vertically at `aspect` (width / height), with near
 * and far planes hugging the bounding sphere (`centre`, `radius`) along the axis.
 */
export function syncOrtho(ortho: THREE.OrthographicCamera, persp: THREE.PerspectiveCamera, target: THREE.Vector3,
  centre: THREE.Vector3, radius: number, aspect: number): number {
  const half = orthoHalfHeight(persp, target, radius);
  const fwd = new THREE.Vector3(0, 0, -1).applyQuaternion(persp.quaternion);
  ortho.quaternion.copy(persp.quaternion);
  ortho.up.copy(persp.up);
  ortho.position.copy(target).addScaledVector(fwd, -ORTHO_DISTANCE * radius);
  const depth = centre.clone().sub(ortho.position).dot(fwd); // of the sphere's centre, along the axis
  ortho.left = -half * aspect;
  ortho.right = half * aspect;
  ortho.top = half;
  ortho.bottom = -half;
  ortho.zoom = 1;
  ortho.near = Math.max(depth - 1.02 * radius, 1e-3 * radius);
  ortho.far = Math.max(depth + 1.02 * radius, ortho.near * 2);
  ortho.updateProjectionMatrix();
  ortho.updateMatrixWorld(true);
  return half;
}
