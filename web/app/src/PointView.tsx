/** The capture's sparse points (and its cameras as small dots) in a small three.js view: drag to
 *  orbit, wheel to zoom. z is up, as in the captures. */

import { useEffect, useRef } from 'react';
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

import type { SceneSummary } from './api';

export function PointView({ scene }: { scene: SceneSummary }) {
  const box = useRef<HTMLDivElement>(null);
  useEffect(() => {
    const el = box.current;
    if (!el || !scene.points.length) return;
    if (!document.createElement('canvas').getContext('webgl2')) {
      el.textContent = 'No WebGL 2: the point view cannot be shown.';
      return;
    }
    const renderer = new THREE.WebGLRenderer({ antialias: true });
    renderer.setPixelRatio(window.devicePixelRatio || 1);
    renderer.setSize(el.clientWidth, el.clientHeight, false);
    renderer.domElement.className = 'points-canvas';
    el.appendChild(renderer.domElement);
    const three = new THREE.Scene();
    three.background = new THREE.Color(0x0b0c0f);
    const pos = new Float32Array(scene.points.length * 3);
    const col = new Float32Array(scene.points.length * 3);
    scene.points.forEach((p, i) => { pos.set(p.slice(0, 3), 3 * i); col.set(p.slice(3, 6), 3 * i); });
    const geo = new THREE.BufferGeometry();
    geo.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    geo.setAttribute('color', new THREE.BufferAttribute(col, 3));
    const mat = new THREE.PointsMaterial({ size: 2, sizeAttenuation: false, vertexColors: true });
    three.add(new THREE.Points(geo, mat));
    const camPos = new Float32Array(scene.cameras.length * 3);
    scene.cameras.forEach((m, i) => camPos.set([m[12], m[13], m[14]], 3 * i));
    const camGeo = new THREE.BufferGeometry();
    camGeo.setAttribute('position', new THREE.BufferAttribute(camPos, 3));
    const camMat = new THREE.PointsMaterial({ size: 6, sizeAttenuation: false, color: 0xffd34d });
    three.add(new THREE.Points(camGeo, camMat));
    geo.computeBoundingSphere();
    const sphere = geo.boundingSphere ?? new THREE.Sphere(new THREE.Vector3(), 1);
    const camera = new THREE.PerspectiveCamera(45, el.clientWidth / el.clientHeight, 0.01, 1000);
    camera.up.set(0, 0, 1);
    camera.position.copy(sphere.center).add(new THREE.Vector3(1, -1.2, 0.8).normalize().multiplyScalar(2.6 * sphere.radius + 1e-3));
    const controls = new OrbitControls(camera, renderer.domElement);
    controls.target.copy(sphere.center);
    const draw = () => renderer.render(three, camera);
    controls.addEventListener('change', draw); // OrbitControls call it from update(): never update here
    controls.update();
    draw();
    return () => {
      controls.dispose();
      geo.dispose(); mat.dispose(); camGeo.dispose(); camMat.dispose();
      renderer.dispose();
      renderer.domElement.remove();
    };
  }, [scene]);
  return (
    <figure className="points">
      <div ref={box} className="points-box" role="img"
           aria-label={`${scene.points.length} sparse points of the capture and ${scene.cameras.length} cameras; drag to orbit`} />
      <figcaption className="muted small">{scene.points.length} sparse points (a sample), cameras in yellow. Drag to orbit.</figcaption>
    </figure>
  );
}
