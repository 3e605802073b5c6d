/**
 * Page entry: reads the URL options, loads the asset, builds the overlays and exposes
 * `window.heritageViewer` for tests and automation (docs/viewer.md).
 *
 * URL options: `asset=URL` (default `asset/`, where `hnerf view` serves it), `ui=0` (no
 * overlays), `output=rgb|depth|plain`, `scale=S` (resolution scale), `up=z|y|x,y,z` (orbit up,
 * default +z), `path=URL` (a camera-path JSON to load), `views=URL` (the capture's cameras;
 * default `views.json` beside the asset, when there is one: the viewer then opens at the first
 * training camera, with orbit limits for the scene kind and a "views" menu), `views=0` (ignore it).
 */

import './style.css';

import { loadAsset } from './asset';
import { CameraPath, parseCameraPath, samplePath, type Pose } from './camera-path';
import { PathPlayer, download, recordPath } from './player';
import { LoadingOverlay, PathPanel, SettingsPanel, StatsOverlay, ViewsPanel, showError } from './ui';
import { Viewer, type CameraSpec, type OutputMode, type ViewerStats } from './viewer';
import { loadViews, type OrbitLimits, type SceneView } from './views';
import { MeasureTool } from './measure';
import { SavedMeasurements } from './saved';
import { EvidenceOverlay, EvidencePanel } from './overlay';
import { pickSurface, type Picked } from './pick';
import { SectionPanel, orthoView, setLight, setSection, type OrthoView, type SectionSpec } from './section';
import { orthoSnapshot } from './snapshot';
import { scaleOf, type ScaleInfo } from './units';
import { TourPanel, TourPlayer, loadTours } from './tour';
import { StepStateHost } from './tour-state';

export interface HeritageViewerApi {
  ready: Promise<void>;
  error: string | null;
  setCamera(spec: CameraSpec): void;
  getCamera(): CameraSpec;
  renderFrame(): void;
  stats(): ViewerStats;
  setOutput(mode: OutputMode): void;
  setResolutionScale(s: number): void;
  depthRange(): [number, number];
  loadCameraPath(json: unknown): void;
  getCameraPath(): unknown;
  play(loop?: boolean): void;
  pause(): void;
  seek(t: number): void;
  /** Evaluate a camera path JSON at the given times without touching the view. */
  samplePath(json: unknown, times: number[]): Pose[];
  record(opts?: { download?: boolean }): Promise<{ bytes: number; mimeType: string; seconds: number }>;
  benchmark(frames?: number): number;
  /** The capture's cameras (training first); empty without views.json. */
  views(): SceneView[];
  goToView(i: number): void;
  orbitLimits(): OrbitLimits;
  viewer: Viewer;
  /** The surface point under CSS pixel (x, y) of the canvas (pick.ts), or null over empty sky. */
  pick(x: number, y: number): Picked | null;
  /** The asset's scale (manifest "scale"; unscaled without one). */
  scale(): ScaleInfo;
  /** The measuring tool (null before the asset is open). */
  measure: MeasureTool | null;
  /** Saved measurements (`hnerf view`: the asset's measurements.json), or null where the page's server keeps none. */
  saved: SavedMeasurements | null;
  setSection(spec: SectionSpec): void;
  /** An orthographic axis view (null: back to perspective). */
  orthoView(view: OrthoView | null): void;
  /** Download the orthographic view as a PNG with its scale (snapshot.ts); throws, downloading
   *  nothing, for a perspective view or a size under 1 px. */
  exportView(size?: { width: number; height: number }): { name: string; width: number; height: number; pxPerUnit: number; pxPerMetre: number | null };
  setLight(azimuthDeg: number, elevationDeg: number): void;
  /** The evidence overlay (null before the asset is open). */
  evidence: EvidenceOverlay | null;
  /** Show or hide the inspection panels (measure, section and views, evidence). */
  showTools(on: boolean): void;
  /** Guided tours (tour.ts): the player of the tour shown, null before the viewer starts. */
  tour: TourPlayer | null;
}

declare global {
  interface Window {
    heritageViewer: HeritageViewerApi;
  }
}

function parseUp(s: string | null): [number, number, number] {
  if (!s || s === 'z') return [0, 0, 1];
  if (s === 'y') return [0, 1, 0];
  const v = s.split(',').map(Number);
  return v.length === 3 && v.every(Number.isFinite) ? (v as [number, number, number]) : [0, 0, 1];
}

function nextFrame(): Promise<void> {
  return new Promise((r) => requestAnimationFrame(() => r()));
}

const params = new URLSearchParams(location.search);
const showUi = params.get('ui') !== '0';
const app = document.getElementById('app') as HTMLElement;
if (!showUi) document.body.classList.add('hv-no-ui');

let resolveReady!: () => void;
let rejectReady!: (e: Error) => void;
const ready = new Promise<void>((res, rej) => { resolveReady = res; rejectReady = rej; });
ready.catch(() => {});

function fail(title: string, e: unknown): void {
  const msg = e instanceof Error ? e.message : String(e);
  api.error = msg;
  showError(app, title, msg);
  rejectReady(new Error(msg));
}

const probe = document.createElement('canvas').getContext('webgl2');
const viewer = probe ? new Viewer(app, { up: parseUp(params.get('up')) }) : (null as unknown as Viewer);
const player = probe ? new PathPlayer(viewer) : (null as unknown as PathPlayer);

let sectionPanel: SectionPanel | null = null;

const api: HeritageViewerApi = {
  ready,
  error: null,
  setCamera: (spec) => viewer.setCamera(spec),
  getCamera: () => viewer.getCamera(),
  renderFrame: () => viewer.renderFrame(),
  stats: () => viewer.stats(),
  setOutput: (mode) => viewer.setOutput(mode),
  setResolutionScale: (s) => viewer.setResolutionScale(s),
  depthRange: () => viewer.depthRange(),
  loadCameraPath: (json) => player.setPath(CameraPath.fromJSON(typeof json === 'string' ? JSON.parse(json) : json)),
  getCameraPath: () => player.path.toJSON(),
  play: (loop = true) => player.play({ loop }),
  pause: () => player.pause(),
  seek: (t) => player.seek(t),
  samplePath: (json, times) => {
    const p = parseCameraPath(typeof json === 'string' ? JSON.parse(json) : json);
    return times.map((t) => samplePath(p, t));
  },
  record: async (opts = {}) => {
    const r = await recordPath(viewer, player);
    if (opts.download) download(r.blob, r.mimeType.includes('mp4') ? 'camera-path.mp4' : 'camera-path.webm');
    return { bytes: r.blob.size, mimeType: r.mimeType, seconds: r.seconds };
  },
  benchmark: (frames) => viewer.benchmark(frames),
  views: () => viewer.views,
  goToView: (i) => viewer.goToView(i),
  orbitLimits: () => viewer.orbitLimits(),
  viewer,
  pick: (x, y) => pickSurface(viewer, x, y),
  scale: () => scaleOf(viewer.asset?.manifest ?? {}),
  measure: null,
  saved: null,
  setSection: (spec) => setSection(viewer, spec),
  orthoView: (v) => {
    if (sectionPanel) sectionPanel.setOrtho(v);
    else if (v) orthoView(viewer, v);
    else viewer.setOrthographic(false);
  },
  exportView: (size) => {
    const snap = orthoSnapshot(viewer, api.scale(), sectionPanel?.ortho ?? 'view', size);
    download(snap.blob, snap.name);
    const { blob: _, ...info } = snap;
    return info;
  },
  setLight: (a, e) => { setLight(viewer, a, e); },
  evidence: null,
  showTools: () => {},
  tour: probe ? new TourPlayer(viewer) : null,
};

window.heritageViewer = api;

async function boot(): Promise<void> {
  if (!probe) {
    fail('WebGL 2 is not available', 'This browser or machine has no WebGL 2, which the viewer needs.');
    return;
  }
  const assetUrl = params.get('asset') ?? 'asset/';
  const loading = showUi ? new LoadingOverlay(app) : null;
  let asset;
  try {
    asset = await loadAsset(assetUrl, (l, t, what) => loading?.progress(l, t, what));
  } catch (e) {
    loading?.close();
    fail('Could not open the asset', e);
    return;
  }
  loading?.close();
  try {
    viewer.setAsset(asset);
    const viewsParam = params.get('views');
    if (viewsParam !== '0') {
      try {
        viewer.setViews(await loadViews(viewsParam ?? `${assetUrl.replace(/\/?$/, '/')}views.json`));
      } catch (e) {
        console.warn(`views.json not used: ${(e as Error).message}`);
      }
    }
    // guided tours: ?tours=URL or tours.json beside the asset; shown with ui=0 too (docs/publish.md)
    const tours = await loadTours(params.get('tours') ?? `${assetUrl.replace(/\/?$/, '/')}tours.json`).catch(() => []);
    api.evidence = new EvidenceOverlay(viewer);
    if (tours.length && api.tour) {
      api.tour.host = new StepStateHost(app, viewer, api.evidence); // each step's measurement, section, overlay
      api.tour.setTour(tours[0]);
      new TourPanel(app, api.tour);
    }
    const output = params.get('output');
    if (output) viewer.setOutput(output as OutputMode);
    const scale = params.get('scale');
    if (scale) viewer.setResolutionScale(Number(scale));
    if (showUi) {
      new StatsOverlay(app, viewer);
      new SettingsPanel(app, viewer);
      new PathPanel(app, viewer, player);
      if (viewer.views.length) new ViewsPanel(app, viewer);
    }
    // inspection tools (issue 21): the section, light, views and evidence work through the API
    // with ui=0 too; the panels (shown from the settings panel's "Inspect" button, hidden at
    // first so they cover nothing) and the measuring tool only with the overlays
    const metric = api.scale();
    if (showUi) {
      const left = document.createElement('div'); // measure above evidence, however tall each grows
      left.className = 'hv-tools-left';
      app.appendChild(left);
      api.measure = new MeasureTool(app, viewer, metric, left);
      api.saved = await SavedMeasurements.attach(api.measure.root, api.measure);
      const tools = [api.measure.root, (sectionPanel = new SectionPanel(app, viewer, metric)).root, new EvidencePanel(left, viewer, api.evidence, metric).root];
      // the inspection panels take the camera-path editor's place while shown (small windows)
      api.showTools = (on) => {
        tools.forEach((t) => t.classList.toggle('hv-hidden', !on));
        app.querySelector('.hv-path')?.classList.toggle('hv-hidden', on);
      };
      api.showTools(false);
      const inspect = document.createElement('button');
      inspect.className = 'hv-inspect';
      inspect.textContent = 'Inspect';
      inspect.title = 'measure, section, orthographic views, surface shading, evidence map';
      inspect.addEventListener('click', () => api.showTools(tools[0].classList.contains('hv-hidden')));
      app.querySelector('.hv-settings')?.appendChild(inspect);
    }
    const pathUrl = params.get('path');
    if (pathUrl) {
      const res = await fetch(pathUrl);
      if (!res.ok) throw new Error(`${pathUrl}: ${res.status} ${res.statusText}`);
      api.loadCameraPath(await res.json());
    }
    window.addEventListener('resize', () => viewer.resize());
    viewer.start();
    await nextFrame();
    await nextFrame();
    resolveReady();
  } catch (e) {
    fail('The viewer failed to start', e);
  }
}

void boot();
