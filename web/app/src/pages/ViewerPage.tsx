/**
 * The viewer page: the project's baked asset in the embedded viewer core (web/src/viewer.ts, as
 * is) with its camera-path editor, the annotations (click on the model to place a hotspot at the
 * 3D point under the cursor, read from the G-buffer's distance), "Render video" and "Export".
 * It opens at the first photo's camera (the asset's views.json), with a "views" menu of the
 * capture's cameras and orbit limits that fit the scene kind, beside how good the model is (the
 * latest job's held-out evaluation).
 * Empty states: no WebGL 2, no asset yet (a job still baking: the page waits for it), a broken asset.
 * A viewer of the project measures and plays tours, and sees no control that changes the project
 * (annotations, scale, deleting measurements, tours, videos: the `edit` level; roles.ts).
 */

import { useEffect, useRef, useState } from 'react';

import { loadAsset } from '../../../src/asset';
import type { MeasureTool } from '../../../src/measure';
import { EvidenceOverlay } from '../../../src/overlay';
import { pickSurface } from '../../../src/pick';
import { scaleOf, UNSCALED, type ScaleInfo } from '../../../src/units';
import { PathPlayer } from '../../../src/player';
import { PathPanel, ViewsPanel } from '../../../src/ui';
import { Viewer } from '../../../src/viewer';
import { loadViews } from '../../../src/views';
import { api, evaluationOf, type Job, type Project } from '../api';
import { Annotations } from '../Annotations';
import { Inspect } from '../Inspect';
import { Measurements } from '../Measurements';
import { Bar, ErrorBox } from '../components';
import { Results } from '../Results';
import { Tours } from '../Tours';
import { VideoPanel } from '../VideoPanel';
import { canOf, roleNote } from '../roles';

type Phase =
  | { kind: 'checking' }
  | { kind: 'nowebgl' }
  | { kind: 'baking'; job: Job | null }
  | { kind: 'loading'; fraction: number; what: string }
  | { kind: 'ready' }
  | { kind: 'error'; message: string };

export interface Embedded {
  viewer: Viewer;
  player: PathPlayer;
  /** The one evidence overlay of the viewer (the Inspect panel's switch and the tours share it). */
  evidence: EvidenceOverlay;
  /** The measuring tool, once the Measurements panel has made it (a tour step reads what it shows). */
  tools: { measure: MeasureTool | null };
  /** The world point under CSS pixel (x, y) of the canvas, or null over the background. */
  pick(x: number, y: number): [number, number, number] | null;
}

declare global {
  interface Window {
    hnerfApp?: { viewer?: Embedded; ready?: boolean; measure?: MeasureTool };
  }
}

/** The annotations' pick: the viewer core's one picking function (web/src/pick.ts). */
function makePick(viewer: Viewer) {
  return (x: number, y: number): [number, number, number] | null => pickSurface(viewer, x, y)?.point ?? null;
}

/** `region`: open at that weak region's camera (the project page's "Fly to"). */
export function ViewerPage({ pid, region }: { pid: string; region?: number }) {
  const box = useRef<HTMLDivElement>(null);
  const [phase, setPhase] = useState<Phase>({ kind: 'checking' });
  const [project, setProject] = useState<Project | null>(null);
  const [embedded, setEmbedded] = useState<Embedded | null>(null);
  const [evaluated, setEvaluated] = useState<Job | null>(null);
  const [scale, setScale] = useState<ScaleInfo>(UNSCALED);

  useEffect(() => {
    let alive = true;
    let viewer: Viewer | null = null;
    let timer: number | undefined;
    let ro: ResizeObserver | null = null;
    window.hnerfApp = { ready: false };
    const open = async () => {
      if (!document.createElement('canvas').getContext('webgl2')) {
        setPhase({ kind: 'nowebgl' });
        return;
      }
      let p: Project;
      try {
        p = await api<Project>(`/api/projects/${pid}`);
      } catch (e) {
        setPhase({ kind: 'error', message: (e as Error).message });
        return;
      }
      if (!alive) return;
      setProject(p);
      const jobs = await api<Job[]>(`/api/projects/${pid}/jobs`).catch(() => [] as Job[]);
      if (alive) setEvaluated([...jobs].reverse().find((j) => evaluationOf(j) !== null) ?? null);
      if (!p.asset) {
        const busy = jobs.filter((j) => j.state === 'running' || j.state === 'queued').pop() ?? null;
        setPhase({ kind: 'baking', job: busy });
        if (busy && alive) timer = window.setTimeout(() => void open(), 3000);
        return;
      }
      setPhase({ kind: 'loading', fraction: 0, what: 'manifest.json' });
      try {
        const asset = await loadAsset(`/api/projects/${pid}/asset/`, (l, t, what) => {
          if (alive) setPhase({ kind: 'loading', fraction: t ? l / t : 0, what });
        });
        if (!alive || !box.current) return;
        viewer = new Viewer(box.current, { up: [0, 0, 1] });
        viewer.setAsset(asset);
        setScale(scaleOf(asset.manifest));
        try { // the capture's cameras: open at the first photo's, orbit within the kind's limits
          viewer.setViews(await loadViews(`/api/projects/${pid}/asset/views.json`));
        } catch (e) {
          console.warn(`views.json not used: ${(e as Error).message}`);
        }
        if (!alive || !box.current) return;
        viewer.controls.listenToKeyEvents(box.current); // arrow keys pan when the view has the focus
        const player = new PathPlayer(viewer);
        new PathPanel(box.current, viewer, player);
        if (viewer.views.length) new ViewsPanel(box.current, viewer);
        ro = new ResizeObserver(() => viewer?.resize());
        ro.observe(box.current);
        viewer.start();
        const emb: Embedded = { viewer, player, pick: makePick(viewer), evidence: new EvidenceOverlay(viewer), tools: { measure: null } };
        if (region !== undefined) { // "Fly to" from the project page: the region's camera, once open
          try {
            const regions = await emb.evidence.weakRegions(Number.MAX_SAFE_INTEGER);
            if (!regions[region]) throw new Error(`there is no weak region ${region + 1} (the list has ${regions.length})`);
            emb.evidence.flyTo(regions[region]);
          } catch (e) {
            console.warn(`weak region not shown: ${(e as Error).message}`);
          }
        }
        window.hnerfApp = { viewer: emb, ready: true };
        setEmbedded(emb);
        setPhase({ kind: 'ready' });
      } catch (e) {
        setPhase({ kind: 'error', message: (e as Error).message });
      }
    };
    void open();
    return () => {
      alive = false;
      window.clearTimeout(timer);
      ro?.disconnect();
      viewer?.dispose();
      box.current?.querySelectorAll('.hv-overlay').forEach((n) => n.remove());
    };
  }, [pid]);

  const can = canOf(project?.you);
  const note = roleNote(can);
  return (
    <section className="viewer-page">
      <div className="row spread">
        <h1 tabIndex={-1}>{project?.title || 'Viewer'}</h1>
        <div className="row">
          <a href={`#/projects/${pid}`}>Project</a>
          {phase.kind === 'ready' ? <a className="button" href={`/api/projects/${pid}/export`} download>Export (zip)</a> : null}
        </div>
      </div>
      {phase.kind === 'nowebgl' ? (
        <ErrorBox message="This browser has no WebGL 2, which the viewer needs."
                  advice="Use a current Chrome, Firefox, Edge or Safari, with hardware acceleration on." />
      ) : null}
      {phase.kind === 'error' ? <ErrorBox message={`Could not open the model: ${phase.message}`}
                                          advice="Run the processing again from the project page." /> : null}
      {phase.kind === 'baking' ? (
        <div className="notice" role="status">
          {phase.job ? <>The model is still being made ({phase.job.progress.stage ?? phase.job.kind},{' '}
            {Math.round(100 * (phase.job.progress.fraction ?? 0))} %). This page opens it when it is ready.{' '}
            <a href={`#/jobs/${phase.job.id}`}>Watch the job</a>.</>
            : <>This project has no model yet. <a href={`#/projects/${pid}/upload`}>Upload photos and process them</a>.</>}
        </div>
      ) : null}
      {phase.kind === 'loading' ? (
        <div role="status"><p>Loading the model… {Math.round(100 * phase.fraction)} % ({phase.what})</p>
          <Bar fraction={phase.fraction} label="model download" /></div>
      ) : null}
      <div className="viewer-layout">
        <div className="viewer-box" ref={box} tabIndex={0}
             aria-label="3D view of the model: drag to orbit, right-drag or the arrow keys to pan, wheel to zoom"
             role="application" data-ready={phase.kind === 'ready' ? '1' : '0'} />
        {embedded ? (
          <aside className="side">
            {note && can.role === 'viewer' ? <p className="role-note">{note}</p> : null}
            {evaluated ? <Results evaluation={evaluationOf(evaluated)} jobId={evaluated.id} compact /> : null}
            <Annotations pid={pid} embedded={embedded} box={box} canEdit={can.edit} />
            <Measurements pid={pid} embedded={embedded} box={box} scale={scale} onScale={setScale} canEdit={can.edit} />
            <Inspect embedded={embedded} box={box} scale={scale} />
            {can.edit ? <VideoPanel pid={pid} player={embedded.player} /> : null}
            <Tours pid={pid} embedded={embedded} box={box} canEdit={can.edit} />
          </aside>
        ) : null}
      </div>
    </section>
  );
}
