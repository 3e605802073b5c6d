/** The capture report (artifact capture_report): registered N of M, the unregistered photos,
 *  the reprojection error and the capture's advice; once baked, where to take more photos. */

import { api, thumbnailUrl, type SceneSummary } from './api';
import { ErrorBox, useAsync } from './components';
import { PointView } from './PointView';
import { WeakRegions } from './WeakRegions';

interface Report {
  ok?: boolean;
  source?: string;
  images_in?: number;
  images_registered?: number;
  mean_reprojection_error?: number | null;
  points?: number;
  unregistered?: string[];
  advice?: string[];
  [k: string]: unknown;
}

export function CaptureReport({ url, pid, scene }: { url: string; pid: string; scene: SceneSummary | null }) {
  const { data, error } = useAsync(() => api<Report>(url), [url]);
  return (
    <section className="report" aria-labelledby="report-title">
      <h2 id="report-title">Capture report</h2>
      <ErrorBox message={error} />
      {data ? (
        <>
          <p data-testid="registered">Registered <strong>{data.images_registered ?? '?'}</strong> of{' '}
            <strong>{data.images_in ?? '?'}</strong> images
            {data.mean_reprojection_error != null ? `; mean reprojection error ${data.mean_reprojection_error.toFixed(3)} px` : ''}
            {typeof data.points === 'number' ? `; ${data.points} sparse points` : ''}.</p>
          {data.unregistered && data.unregistered.length ? (
            <>
              <p>Not placed ({data.unregistered.length}): these photos share too little with the others.</p>
              <ul className="gallery" aria-label="Photos the capture could not place">
                {data.unregistered.map((name) => (
                  // scene images are named "<rank>-<upload id>.<ext>" (the rank keeps the photos' order)
                  <li key={name}><img src={thumbnailUrl(pid, name.replace(/\.[^.]*$/, '').replace(/^\d{4}-/, ''), 96)} alt={name} title={name} /></li>
                ))}
              </ul>
            </>
          ) : null}
          {scene && scene.points.length ? <PointView scene={scene} /> : null}
          {data.advice && data.advice.length ? (
            <ul className="advice-list">{data.advice.map((a, i) => <li key={i}>{a}</li>)}</ul>
          ) : null}
          <WeakRegions pid={pid} />
        </>
      ) : null}
    </section>
  );
}
