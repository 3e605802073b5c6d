/**
 * "Where to take more photos": the asset's weakly seen regions as the bake listed them (GET
 * /api/projects/ID/weak-regions: grouped once, in Python, heritage_nerf/measure/weak_list.py), each
 * a thumbnail from a camera that sees it (weak quads tinted), its size and views, the advice naming
 * the nearest photo, and "Fly to" (the viewer page at that region's camera). On the project page and
 * under the capture report. Nothing is shown for an asset without a list; a list of another asset
 * shows the server's message.
 */

import { api, ApiError } from './api';
import { ErrorBox, useAsync } from './components';

export interface WeakRegionsDoc {
  count: number;
  max_views: number;
  weak_share: number;
  regions: Array<{ quads: number; views: number; photo?: string; advice?: string; thumbnail_url?: string | null }>;
}

export function WeakRegions({ pid }: { pid: string }) {
  const { data, error } = useAsync(() => api<WeakRegionsDoc>(`/api/projects/${pid}/weak-regions`).catch((e) => {
    if (e instanceof ApiError && e.status === 404) return null; // no list (no asset yet, or baked before lists)
    throw e;
  }), [pid]);
  if (error) return <section className="weak-regions" aria-label="Weakly seen regions"><ErrorBox message={error} /></section>;
  if (!data) return null;
  const seen = data.max_views === 1 ? 'one photo or none' : `${data.max_views} photos or fewer`;
  return (
    <section className="weak-regions" aria-labelledby={`weak-title-${pid}`}>
      <h2 id={`weak-title-${pid}`}>Where to take more photos ({data.count})</h2>
      {data.count === 0 ? <p className="muted">Every part of the model was seen by at least two photos.</p> : (
        <>
          <p className="muted">{Math.round(100 * data.weak_share)} % of the model was seen by {seen}; these parts most of all:</p>
          <ol className="gallery weak-list">
            {data.regions.map((r, i) => (
              <li key={i} className="weak-region">
                {r.thumbnail_url ? <img src={r.thumbnail_url} alt={`weak region ${i + 1}, tinted red`} width={240} /> : null}
                <p>{r.quads} quad{r.quads === 1 ? '' : 's'}, {r.views.toFixed(1)} photos each on average</p>
                {r.advice ? <p className="weak-advice">{r.advice}</p> : null}
                <a className="button" href={`#/projects/${pid}/viewer/region/${i}`} aria-label={`Fly to weak region ${i + 1}`}>Fly to</a>
              </li>
            ))}
          </ol>
        </>
      )}
    </section>
  );
}
