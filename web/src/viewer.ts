/**
 * The viewer core: a baked asset drawn with deferred neural shading (docs/asset-format.md).
 *
 * Pass 1 rasterises every page into a G-buffer `supersample` times the output resolution
 * (WebGLRenderTarget with count 3: feat0, feat1, view direction + distance); pass 2 is a
 * full-screen pass that averages the covered sub-samples and runs the colour MLP once per pixel.
 * The output is written as is (no sRGB encoding, colour management off): the canvas holds
 * round(255 * MLP output), like the reference renderer's PNGs.
 *
 * Plain TypeScript around three.js, no framework: `new Viewer(container)`, `setAsset(asset)`,
 * `start()`. The canvas fills its container.
 */

import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

import { texelFilter, type LoadedAsset } from './asset';
import type { Pose } from './camera-path';
import { orthoHalfHeight, syncOrtho } from './ortho';
import { GBUFFER_FRAG, GBUFFER_VERT, QUAD_VERT, resolveFrag } from './shaders';
import { orbitLimits, orderedViews, pivotFor, type OrbitLimits, type SceneView, type ViewsJSON } from './views';

export type OutputMode = 'rgb' | 'depth' | 'plain' | 'surface';
/** `surface`: grey shading of normals from the depth buffer under a movable light (section.ts). */
export const OUTPUT_MODES: OutputMode[] = ['rgb', 'depth', 'plain', 'surface'];

/** A camera as the test API gives it: column-major camera-to-world (OpenGL axes), vertical fov. */
export interface CameraSpec {
  c2w: number[];
  fovY: number;
}

export interface ViewerStats {
  fps: number;
  frameMs: number;
  triangles: number;
  drawCalls: number;
  width: number;
  height: number;
  output: OutputMode;
  resolutionScale: number;
}

THREE.ColorManagement.enabled = false;

export class Viewer {
  readonly canvas: HTMLCanvasElement;
  readonly renderer: THREE.WebGLRenderer;
  /** The pose every tool moves (orbit, tours, paths, `getCamera`); drawn through unless orthographic. */
  readonly camera: THREE.PerspectiveCamera;
  /** The camera of the orthographic mode (ortho.ts): follows `camera`'s axis, drawn through while on. */
  readonly orthoCamera = new THREE.OrthographicCamera(-1, 1, 1, -1, 0.01, 100);
  /** Draw through `orthoCamera` (true orthographic projection) instead of `camera`. */
  orthographic = false;
  readonly controls: OrbitControls;
  asset: LoadedAsset | null = null;
  output: OutputMode = 'rgb';
  resolutionScale = 1;
  /** Called before each frame of the render loop with the seconds since the last one. */
  readonly beforeFrame: Array<(dt: number) => void> = [];
  /** Called after each rendered frame. */
  readonly afterFrame: Array<() => void> = [];
  /** The capture's cameras (views.json), training views first; empty without one. */
  views: SceneView[] = [];
  /** The scene kind and target of the views, when set. */
  viewsInfo: ViewsJSON | null = null;
  /** The view last jumped to (-1: none). */
  currentView = -1;
  /** Called after goToView with the view's index. */
  readonly onView: Array<(i: number) => void> = [];
  /** Called after the G-buffer pass, before the resolve (the evidence overlay draws its pass here). */
  readonly beforeResolve: Array<(r: THREE.WebGLRenderer) => void> = [];
  /** The section plane's uniforms, shared by every page material (section.ts sets them). */
  readonly clipUniforms = {
    clipMode: { value: 0 }, clipPlane: { value: new THREE.Vector4(0, 0, 1, 0) }, clipSlab: { value: 0 },
  };
  /** The resolve's extra uniforms: the light of `surface` mode (a unit world direction towards
   *  it) and the evidence overlay (`evidence` 1: tint by the texture `ev`, overlay.ts). */
  readonly shadeUniforms = {
    light: { value: new THREE.Vector3(0.3, -0.3, 0.9).normalize() },
    normalStep: { value: 2 },
    evidence: { value: 0 }, ev: { value: null as THREE.Texture | null },
  };
  /** One mesh per page of the asset (its geometry and G-buffer material). */
  readonly pageMeshes: THREE.Mesh[] = [];
  /** The sky's meshes (G-buffer and plain) and their box: drawn only from inside it, in perspective
   *  (from outside, or orthographically from far behind, its cube would hide the scene). */
  private readonly skyMeshes: THREE.Mesh[] = [];
  private readonly skyBox = new THREE.Box3();

  private readonly container: HTMLElement;
  private readonly gScene = new THREE.Scene();
  private readonly plainScene = new THREE.Scene();
  private readonly quadScene = new THREE.Scene();
  private readonly quadCamera = new THREE.Camera();
  private gbuffer: THREE.WebGLRenderTarget | null = null;
  // the features' G-buffer targets: 8 bits hold a texel exactly, a bilinear blend needs floats
  private featureType: THREE.TextureDataType = THREE.UnsignedByteType;
  private resolve: THREE.RawShaderMaterial | null = null;
  private pageMaterials: THREE.RawShaderMaterial[] = [];
  private readonly disposables: Array<{ dispose(): void }> = [];
  private supersample = 2;
  private background = new THREE.Color(1, 1, 1);
  private readonly centre = new THREE.Vector3();
  private radius = 1;
  private running = false;
  private lastTick = 0;
  private readonly frameStamps: number[] = [];
  private lastTriangles = 0;
  private lastCalls = 0;
  /** A drawing-buffer size that overrides the container's (PNG export), or null. */
  private fixedSize: [number, number] | null = null;

  constructor(container: HTMLElement, opts: { up?: [number, number, number] } = {}) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: false, alpha: false, powerPreference: 'high-performance' });
    this.renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
    this.renderer.info.autoReset = false;
    this.canvas = this.renderer.domElement;
    this.canvas.className = 'hv-canvas';
    container.appendChild(this.canvas);
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.01, 100);
    this.camera.up.set(...(opts.up ?? [0, 0, 1]));
    this.controls = new OrbitControls(this.camera, this.canvas);
    const quad = new THREE.BufferGeometry();
    quad.setAttribute('position', new THREE.Float32BufferAttribute([-1, -1, 0, 3, -1, 0, -1, 3, 0], 3));
    this.disposables.push(quad);
    this.quadMesh = new THREE.Mesh(quad);
    this.quadMesh.frustumCulled = false;
    this.quadScene.add(this.quadMesh);
    this.resize();
  }

  private readonly quadMesh: THREE.Mesh;

  /** Build the GPU objects of a loaded asset and frame it. */
  setAsset(asset: LoadedAsset): void {
    this.asset = asset;
    const man = asset.manifest;
    this.supersample = man.supersample;
    const ftype = texelFilter(man) === 'bilinear' ? THREE.FloatType : THREE.UnsignedByteType;
    if (ftype !== this.featureType && this.gbuffer) {
      this.gbuffer.dispose();
      const i = this.disposables.indexOf(this.gbuffer);
      if (i >= 0) this.disposables.splice(i, 1);
      this.gbuffer = null;
    }
    this.featureType = ftype;
    this.background.setRGB(man.background[0], man.background[1], man.background[2]);
    const box = new THREE.Box3();
    for (const page of asset.pages) {
      const geo = new THREE.BufferGeometry();
      geo.setAttribute('position', new THREE.BufferAttribute(page.positions, 3));
      geo.setAttribute('uv', new THREE.BufferAttribute(page.uvs, 2));
      if (page.index) geo.setIndex(new THREE.BufferAttribute(page.index, 1));
      geo.computeBoundingBox();
      geo.computeBoundingSphere();
      const sky = page.info.sky === true;
      // the asset's extent (framing, orthographic views, depth range) is the scene's, not the sky's
      (sky ? this.skyBox : box).union(geo.boundingBox!);
      const [t0, t1] = [page.feat0, page.feat1].map((bmp) => this.featureTexture(bmp));
      const mat = new THREE.RawShaderMaterial({
        glslVersion: THREE.GLSL3, vertexShader: GBUFFER_VERT, fragmentShader: GBUFFER_FRAG,
        uniforms: {
          feat0: { value: t0 }, feat1: { value: t1 },
          pageSize: { value: new THREE.Vector2(page.info.width, page.info.height) },
          eye: { value: new THREE.Vector3() },
          patchSize: { value: man.patch },
          bilinear: { value: texelFilter(man) === 'bilinear' ? 1 : 0 },
          ...this.clipUniforms,
        },
        side: THREE.DoubleSide, depthFunc: THREE.LessDepth, blending: THREE.NoBlending,
      });
      this.pageMaterials.push(mat);
      const mesh = new THREE.Mesh(geo, mat);
      this.pageMeshes.push(mesh);
      this.gScene.add(mesh);
      if (sky) this.skyMeshes.push(mesh);
      // the benchmark ceiling: the same triangles as a plain textured mesh, one pass, no MLP
      const plainTex = t0.clone();
      plainTex.repeat.set(1, -1);
      plainTex.offset.set(0, 1);
      plainTex.needsUpdate = true;
      const plain = new THREE.MeshBasicMaterial({ map: plainTex, side: THREE.DoubleSide });
      const plainMesh = new THREE.Mesh(geo, plain);
      this.plainScene.add(plainMesh);
      if (sky) this.skyMeshes.push(plainMesh);
      this.disposables.push(geo, mat, t0, t1, plainTex, plain);
    }
    this.resolve = new THREE.RawShaderMaterial({
      glslVersion: THREE.GLSL3, vertexShader: QUAD_VERT,
      fragmentShader: resolveFrag(asset.mlp, this.supersample),
      uniforms: {
        g0: { value: null }, g1: { value: null }, g2: { value: null },
        background: { value: new THREE.Vector3(man.background[0], man.background[1], man.background[2]) },
        mode: { value: 0 }, depthRange: { value: new THREE.Vector2(0, 1) },
        ...this.shadeUniforms,
      },
      depthTest: false, depthWrite: false, blending: THREE.NoBlending,
    });
    this.disposables.push(this.resolve);
    this.quadMesh.material = this.resolve;
    this.plainScene.background = this.background;
    if (box.isEmpty()) box.set(new THREE.Vector3(-1, -1, -1), new THREE.Vector3(1, 1, 1));
    box.getCenter(this.centre);
    this.radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, 1e-6);
    this.frameAll();
    this.resize(true);
  }

  private featureTexture(bmp: ImageBitmap): THREE.Texture {
    const t = new THREE.Texture(bmp as unknown as HTMLImageElement);
    t.flipY = false; // texelFetch reads row floor((1 - v) H) from the PNG's top (see shaders.ts)
    t.premultiplyAlpha = false;
    t.colorSpace = THREE.NoColorSpace;
    t.generateMipmaps = false;
    t.magFilter = THREE.NearestFilter;
    t.minFilter = THREE.NearestFilter;
    t.wrapS = THREE.ClampToEdgeWrapping;
    t.wrapT = THREE.ClampToEdgeWrapping;
    t.needsUpdate = true;
    return t;
  }

  /** Look at the asset from the front-left, slightly above (world up: camera.up). */
  frameAll(): void {
    const up = this.camera.up.clone().normalize();
    const side = Math.abs(up.z) > 0.9 ? new THREE.Vector3(0.8, -1, 0) : new THREE.Vector3(0.8, 0, 1);
    const dir = side.normalize().addScaledVector(up, 0.6).normalize();
    const fov = THREE.MathUtils.degToRad(this.camera.fov);
    const dist = (1.1 * this.radius) / Math.sin(fov / 2);
    this.camera.position.copy(this.centre).addScaledVector(dir, dist);
    this.controls.target.copy(this.centre);
    this.camera.lookAt(this.centre);
    this.controls.update();
  }

  /**
   * The capture's cameras: keep them for the views menu, open at the first training view and
   * limit the orbit to fit the scene kind (views.ts). Without views the whole asset is framed.
   */
  setViews(views: ViewsJSON | null): void {
    this.viewsInfo = views;
    this.views = views ? orderedViews(views) : [];
    if (this.views.length) this.goToView(0);
    else {
      this.setOrbitLimits(null);
      this.frameAll();
    }
  }

  /** Jump to view `i` of `views` exactly (its pose and field of view); the orbit then pivots on
   *  the point of its axis nearest the scene's target, within the kind's limits. */
  goToView(i: number): void {
    const view = this.views[i];
    if (!view || !this.viewsInfo) throw new Error(`no view ${i}: there are ${this.views.length}`);
    const m = new THREE.Matrix4().fromArray(view.c2w);
    const pos = new THREE.Vector3();
    const q = new THREE.Quaternion();
    m.decompose(pos, q, new THREE.Vector3());
    this.camera.position.copy(pos);
    this.camera.quaternion.copy(q).normalize();
    this.camera.fov = view.fovY;
    this.camera.updateProjectionMatrix();
    this.camera.updateMatrixWorld(true);
    const pivot = pivotFor(view, this.viewsInfo);
    this.controls.target.copy(pivot);
    this.setOrbitLimits(orbitLimits(this.viewsInfo, pivot, this.camera.up));
    this.currentView = i;
    for (const f of this.onView) f(i);
  }

  /** Apply orbit limits (null: none). The camera is not moved: the next drag honours them. */
  setOrbitLimits(l: OrbitLimits | null): void {
    const c = this.controls;
    c.minPolarAngle = l ? l.minPolar : 0;
    c.maxPolarAngle = l ? l.maxPolar : Math.PI;
    c.minAzimuthAngle = l ? l.minAzimuth : -Infinity;
    c.maxAzimuthAngle = l ? l.maxAzimuth : Infinity;
    c.minDistance = l ? l.minDistance : 0;
    c.maxDistance = l ? l.maxDistance : Infinity;
  }

  orbitLimits(): OrbitLimits {
    const c = this.controls;
    return { minPolar: c.minPolarAngle, maxPolar: c.maxPolarAngle, minAzimuth: c.minAzimuthAngle,
      maxAzimuth: c.maxAzimuthAngle, minDistance: c.minDistance, maxDistance: c.maxDistance };
  }

  setCamera(spec: CameraSpec): void {
    if (!Array.isArray(spec.c2w) || spec.c2w.length !== 16) throw new Error('setCamera: c2w must be 16 numbers (column-major)');
    const m = new THREE.Matrix4().fromArray(spec.c2w);
    const pos = new THREE.Vector3();
    const q = new THREE.Quaternion();
    m.decompose(pos, q, new THREE.Vector3());
    this.setPose({ position: pos.toArray(), quaternion: q.toArray() as Pose['quaternion'], fovY: spec.fovY });
  }

  getCamera(): CameraSpec {
    this.camera.updateMatrixWorld(true);
    return { c2w: this.camera.matrixWorld.toArray(), fovY: this.camera.fov };
  }

  setPose(p: Pose): void {
    this.camera.position.fromArray(p.position);
    this.camera.quaternion.fromArray(p.quaternion).normalize();
    this.camera.fov = p.fovY;
    this.camera.updateProjectionMatrix();
    this.camera.updateMatrixWorld(true);
    // keep the orbit target in front of the camera, at the depth of the asset's centre
    const fwd = new THREE.Vector3(0, 0, -1).applyQuaternion(this.camera.quaternion);
    const d = Math.max(this.centre.clone().sub(this.camera.position).dot(fwd), 1e-3 * this.radius);
    this.controls.target.copy(this.camera.position).addScaledVector(fwd, d);
  }

  getPose(): Pose {
    return {
      position: this.camera.position.toArray(),
      quaternion: this.camera.quaternion.toArray() as Pose['quaternion'],
      fovY: this.camera.fov,
    };
  }

  setOutput(mode: OutputMode): void {
    if (!OUTPUT_MODES.includes(mode)) throw new Error(`output must be one of ${OUTPUT_MODES.join(', ')}`);
    this.output = mode;
  }

  setResolutionScale(s: number): void {
    if (!(s > 0 && s <= 4)) throw new Error('resolution scale must be in (0, 4]');
    this.resolutionScale = s;
    this.resize(true);
  }

  /** Match the drawing buffer to the container (times devicePixelRatio and the scale). */
  resize(force = false): void {
    const w = this.fixedSize ? this.fixedSize[0] : Math.max(1, this.container.clientWidth);
    const h = this.fixedSize ? this.fixedSize[1] : Math.max(1, this.container.clientHeight);
    const ratio = this.fixedSize ? 1 : (window.devicePixelRatio || 1) * this.resolutionScale;
    const size = this.renderer.getSize(new THREE.Vector2());
    if (!force && size.x === w && size.y === h && this.renderer.getPixelRatio() === ratio) return;
    this.renderer.setPixelRatio(ratio);
    this.renderer.setSize(w, h, false);
    const buf = this.renderer.getDrawingBufferSize(new THREE.Vector2());
    this.camera.aspect = buf.x / buf.y;
    this.camera.updateProjectionMatrix();
    const gw = buf.x * this.supersample;
    const gh = buf.y * this.supersample;
    if (!this.gbuffer) {
      this.gbuffer = new THREE.WebGLRenderTarget(gw, gh, {
        count: 3, type: this.featureType, format: THREE.RGBAFormat, depthBuffer: true,
        minFilter: THREE.NearestFilter, magFilter: THREE.NearestFilter, generateMipmaps: false,
      });
      this.gbuffer.textures[2].type = THREE.FloatType; // direction + distance
      this.disposables.push(this.gbuffer);
    } else if (this.gbuffer.width !== gw || this.gbuffer.height !== gh) {
      this.gbuffer.setSize(gw, gh);
    }
  }

  /** Switch the orthographic mode on or off (the perspective pose is kept either way). */
  setOrthographic(on: boolean): void {
    this.orthographic = on;
  }

  /** The camera frames are drawn through: `camera`, or `orthoCamera` put on its axis (ortho.ts). */
  get viewCamera(): THREE.PerspectiveCamera | THREE.OrthographicCamera {
    if (!this.orthographic) return this.camera;
    this.camera.updateMatrixWorld(true);
    syncOrtho(this.orthoCamera, this.camera, this.controls.target, this.centre, this.radius, this.camera.aspect);
    return this.orthoCamera;
  }

  /** World units per half the view height of the orthographic view (its exact scale), or null
   *  when the view is perspective. */
  orthoHalfHeight(): number | null {
    return this.orthographic ? orthoHalfHeight(this.camera, this.controls.target, this.radius) : null;
  }

  /** Draw at a drawing buffer of `w × h` pixels (device pixel ratio 1), call `read` while that frame
   *  is in the buffer, then go back to the container's size. */
  renderAt<T>(w: number, h: number, read: () => T): T {
    this.fixedSize = [w, h];
    try {
      this.resize(true);
      this.renderFrame();
      return read();
    } finally {
      this.fixedSize = null;
      this.resize(true);
    }
  }

  /** The container's drawing-buffer size before the 1-pixel floor (0 × 0 when it is hidden). */
  naturalBufferSize(): [number, number] {
    const ratio = (window.devicePixelRatio || 1) * this.resolutionScale;
    return [Math.round(this.container.clientWidth * ratio), Math.round(this.container.clientHeight * ratio)];
  }

  /** Near/far planes hugging the asset's bounding sphere, for depth precision (the orthographic
   *  camera gets its own from syncOrtho). */
  private fitClipPlanes(): [number, number] {
    if (this.orthographic) {
      const d = this.viewCamera.position.distanceTo(this.centre);
      return [Math.max(d - this.radius, 0), d + this.radius];
    }
    const d = this.camera.position.distanceTo(this.centre);
    let near = Math.max(d - 1.02 * this.radius, 1e-3 * this.radius);
    let far = Math.max(d + 1.02 * this.radius, near * 2);
    if (this.skyMeshes.some((m) => m.visible) && this.skyVisible()) {
      // the sky closes every ray: the planes must hold its cube too (the near plane stays the scene's)
      far = Math.max(far, 1.02 * this.skyBox.distanceToPoint(this.camera.position) +
        this.skyBox.getSize(new THREE.Vector3()).length());
      near = Math.min(near, 1e-3 * far);
    }
    if (Math.abs(this.camera.near - near) > 1e-9 || Math.abs(this.camera.far - far) > 1e-9) {
      this.camera.near = near;
      this.camera.far = far;
      this.camera.updateProjectionMatrix();
    }
    return [Math.max(d - this.radius, 0), d + this.radius];
  }

  /** Whether the sky is drawn: the asset has one, the camera is inside its cube and perspective. */
  private skyVisible(): boolean {
    return this.skyMeshes.length > 0 && !this.orthographic && this.skyBox.containsPoint(this.camera.position);
  }

  /** Draw one frame now; `withSky: false` leaves the sky out of it (picking: the sky is no
   *  surface to measure on). */
  renderFrame(withSky = true): void {
    const r = this.renderer;
    this.resize();
    r.info.reset();
    if (!this.asset || !this.resolve || !this.gbuffer) {
      r.setRenderTarget(null);
      r.setClearColor(0x000000, 1);
      r.clear();
      return;
    }
    const showSky = withSky && this.skyVisible();
    for (const m of this.skyMeshes) m.visible = showSky;
    const depthRange = this.fitClipPlanes();
    this.camera.updateMatrixWorld(true);
    const cam = this.viewCamera;
    if (this.output === 'plain') {
      r.setRenderTarget(null);
      r.render(this.plainScene, cam);
      this.lastTriangles = r.info.render.triangles;
    } else {
      for (const m of this.pageMaterials) m.uniforms.eye.value.copy(cam.position);
      r.setRenderTarget(this.gbuffer);
      r.setClearColor(0x000000, 0);
      r.clear(true, true, false);
      r.render(this.gScene, cam);
      this.lastTriangles = r.info.render.triangles;
      for (const f of this.beforeResolve) f(r);
      const u = this.resolve.uniforms;
      u.g0.value = this.gbuffer.textures[0];
      u.g1.value = this.gbuffer.textures[1];
      u.g2.value = this.gbuffer.textures[2];
      u.mode.value = this.output === 'depth' ? 1 : this.output === 'surface' ? 2 : 0;
      u.depthRange.value.set(depthRange[0], depthRange[1]);
      r.setRenderTarget(null);
      r.render(this.quadScene, this.quadCamera);
    }
    this.lastCalls = r.info.render.calls;
    for (const f of this.afterFrame) f();
  }

  /** The G-buffer render target (texture 2: unit view direction + distance), for picking. */
  gbufferTarget(): THREE.WebGLRenderTarget | null {
    return this.gbuffer;
  }

  /** The asset's bounding sphere: [centre, radius] (world units). */
  bounds(): [THREE.Vector3, number] {
    return [this.centre.clone(), this.radius];
  }

  /** Depth-mode normalisation [near, far] of the current camera (distance units). */
  depthRange(): [number, number] {
    return this.fitClipPlanes();
  }

  /**
   * The render loop: one frame per animation frame, but never more than one frame in flight.
   * A fence marks the end of each frame's GPU work; the next frame is issued, and the last one
   * counted for the fps read-out, only once it has signalled. So the read-out is what the GPU
   * really draws (a software rasteriser would otherwise queue frames far faster than it draws them).
   */
  start(): void {
    if (this.running) return;
    this.running = true;
    this.lastTick = performance.now();
    const gl = this.renderer.getContext() as WebGL2RenderingContext;
    let fence: WebGLSync | null = null;
    const tick = (now: number) => {
      if (!this.running) {
        if (fence) gl.deleteSync(fence);
        return;
      }
      if (fence) {
        if (gl.clientWaitSync(fence, 0, 0) === gl.TIMEOUT_EXPIRED) {
          requestAnimationFrame(tick);
          return;
        }
        gl.deleteSync(fence);
        fence = null;
        this.frameStamps.push(now);
        while (this.frameStamps.length > 2 && now - this.frameStamps[0] > 1000) this.frameStamps.shift();
      }
      const dt = Math.max(0, (now - this.lastTick) / 1000);
      this.lastTick = now;
      for (const f of this.beforeFrame) f(dt);
      this.renderFrame();
      fence = gl.fenceSync(gl.SYNC_GPU_COMMANDS_COMPLETE, 0);
      gl.flush();
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  stop(): void {
    this.running = false;
  }

  stats(): ViewerStats {
    const s = this.frameStamps;
    const span = s.length > 1 ? s[s.length - 1] - s[0] : 0;
    const fps = span > 0 ? ((s.length - 1) * 1000) / span : 0;
    const buf = this.renderer.getDrawingBufferSize(new THREE.Vector2());
    return {
      fps, frameMs: fps > 0 ? 1000 / fps : 0, triangles: this.lastTriangles, drawCalls: this.lastCalls,
      width: buf.x, height: buf.y, output: this.output, resolutionScale: this.resolutionScale,
    };
  }

  /**
   * Time `frames` back-to-back frames, each finished on the GPU (a 1-pixel readback), with the
   * camera orbiting; returns milliseconds per frame. For benchmarks.
   */
  benchmark(frames = 30): number {
    const gl = this.renderer.getContext();
    const px = new Uint8Array(4);
    const start = this.getPose();
    const axis = this.camera.up.clone().normalize();
    const step = new THREE.Quaternion().setFromAxisAngle(axis, (2 * Math.PI) / Math.max(frames, 1));
    this.renderFrame();
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    const t0 = performance.now();
    for (let i = 0; i < frames; i++) {
      const rel = this.camera.position.clone().sub(this.centre).applyQuaternion(step);
      this.camera.position.copy(this.centre).add(rel);
      this.camera.quaternion.premultiply(step);
      this.renderFrame();
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    }
    const ms = (performance.now() - t0) / Math.max(frames, 1);
    this.setPose(start);
    return ms;
  }

  dispose(): void {
    this.stop();
    this.controls.dispose();
    for (const d of this.disposables) d.dispose();
    this.renderer.dispose();
    this.canvas.remove();
  }
}
