/**
 * Publishing on the project page (docs/publish.md): the licence picker (Creative Commons and
 * RightsStatements.org, required before publishing), "Publish", and the links it gives (JSON-LD
 * metadata, IIIF manifest, oEmbed, embeddable viewer, paradata). Publishing is the editors' and
 * owners' (the `edit` level): a viewer sees whether the project is published, and its links.
 */

import { useEffect, useState } from 'react';

import { api } from './api';
import { ErrorBox } from './components';

interface Licence { uri: string; label: string; name: string }
interface Publication { licence: string | null; identifier: string; lang: string; photos?: boolean;
  published: number | null;
  links?: Record<string, string> }

export function Publish({ pid, canEdit = true }: { pid: string; canEdit?: boolean }) {
  const [licences, setLicences] = useState<Licence[]>([]);
  const [pub, setPub] = useState<Publication | null>(null);
  const [choice, setChoice] = useState('');
  const [photos, setPhotos] = useState(false);
  const [error, setError] = useState<string | null>(null);
  useEffect(() => {
    if (canEdit) api<Licence[]>('/api/licences').then(setLicences).catch((e) => setError(e.message));
    api<Publication>(`/api/projects/${pid}/publication`).then((p) => { setPub(p); setChoice(p.licence ?? ''); setPhotos(!!p.photos); })
      .catch((e) => setError(e.message));
  }, [pid, canEdit]);
  const save = async () => {
    try {
      setPub(await api<Publication>(`/api/projects/${pid}/publication`, { method: 'PUT',
        json: { licence: choice, identifier: pub?.identifier ?? '', lang: pub?.lang ?? 'en', photos } }));
      setError(null);
    } catch (e) { setError((e as Error).message); }
  };
  const publish = async () => {
    try {
      setPub(await api<Publication>(`/api/projects/${pid}/publish`, { method: 'POST' }));
      setError(null);
    } catch (e) { setError((e as Error).message); }
  };
  const unpublish = async () => {
    try {
      setPub(await api<Publication>(`/api/projects/${pid}/publish`, { method: 'DELETE' }));
      setError(null);
    } catch (e) { setError((e as Error).message); }
  };
  if (!canEdit) {
    return (
      <section className="publish" aria-label="Publish">
        <ErrorBox message={error} />
        {pub?.published ? <p className="muted">Published {new Date(pub.published * 1000).toLocaleString()}{pub.licence
          ? ` under ${pub.licence}` : ''}: anyone may open <a className="public-page" href={`/p/${pid}`}>its public page</a>,
          the embed and its documents.</p> : <p className="muted">Not published. Its editors and owners publish it.</p>}
        {pub?.links ? <ul>{Object.entries(pub.links).map(([k, v]) => <li key={k}><a href={v}>{k}</a></li>)}</ul> : null}
        <p><a href={`#/projects/${pid}/paradata`}>Paradata: how this model was made</a></p>
      </section>
    );
  }
  return (
    <section className="publish" aria-label="Publish">
      <ErrorBox message={error} />
      <label>Licence{' '}
        <select className="licence" value={choice} onChange={(e) => setChoice(e.target.value)}>
          <option value="">Choose a licence…</option>
          {licences.map((l) => <option key={l.uri} value={l.uri}>{l.label}: {l.name}</option>)}
        </select>
      </label>{' '}
      <label><input type="checkbox" className="share-photos" checked={photos}
        onChange={(e) => setPhotos(e.target.checked)} /> Publish the photos too</label>{' '}
      <button type="button" disabled={!choice} onClick={() => void save()}>Save licence</button>{' '}
      <button type="button" className="primary" disabled={!pub?.licence} onClick={() => void publish()}>Publish</button>
      {pub?.published ? <>{' '}<button type="button" className="unpublish" onClick={() => void unpublish()}>Unpublish</button>
        <p className="muted">Published {new Date(pub.published * 1000).toLocaleString()}: anyone may open{' '}
          <a className="public-page" href={`/p/${pid}`}>its public page</a>, the embed and its documents.</p></> : null}
      {pub?.links ? <ul>{Object.entries(pub.links).map(([k, v]) => <li key={k}><a href={v}>{k}</a></li>)}</ul> : null}
      <p><a href={`#/projects/${pid}/paradata`}>Paradata: how this model was made</a></p>
    </section>
  );
}
