/** One project: its metadata (editable), what it holds, its jobs, and where to go next. While a job
 *  runs the list follows it, and when that job finishes with a model the viewer opens. A viewer
 *  sees no control it cannot use (roles.ts), an editor none of the owner's. */

import { useEffect, useRef } from 'react';

import { api, formatEta, META_FIELDS, type Job, type Meta, type Project } from '../api';
import { Bar, ErrorBox, MetaForm, StateBadge, useAsync, when } from '../components';
import { Publish } from '../Publish';
import { People, useMe } from '../People';
import { WeakRegions } from '../WeakRegions';
import { canOf, roleNote } from '../roles';
import { go } from '../router';

export function ProjectPage({ pid }: { pid: string }) {
  const project = useAsync(() => api<Project>(`/api/projects/${pid}`), [pid]);
  const jobs = useAsync(() => api<Job[]>(`/api/projects/${pid}/jobs`), [pid]);
  const me = useMe();
  const p = project.data;
  // follow the running jobs; one that ends done (with a model) while watched opens the viewer
  const watched = useRef(new Set<string>());
  useEffect(() => {
    const running = (jobs.data ?? []).filter((j) => j.state === 'running' || j.state === 'queued');
    running.forEach((j) => watched.current.add(j.id));
    const finished = (jobs.data ?? []).find((j) => watched.current.has(j.id) && j.state === 'done' && j.artifacts.asset);
    if (finished) {
      go(`/projects/${pid}/viewer`);
      return;
    }
    if (!running.length) return;
    const t = window.setTimeout(() => { jobs.reload(); project.reload(); }, 2000);
    return () => window.clearTimeout(t);
  }, [jobs.data]); // eslint-disable-line react-hooks/exhaustive-deps
  if (project.error) {
    return (
      <section>
        <h1 tabIndex={-1}>Project not found</h1>
        <ErrorBox message={project.error} />
        <a href="#/">Back to the projects</a>
      </section>
    );
  }
  if (!p) return <section><h1 tabIndex={-1}>Project</h1><p role="status">Loading…</p></section>;
  const initial = Object.fromEntries(META_FIELDS.map(([k]) => [k, p[k] ?? ''])) as Meta;
  const can = canOf(p.you);
  const note = roleNote(can);
  const remove = async () => {
    if (!window.confirm(`Delete "${p.title}" with its photos, jobs and files?`)) return;
    try {
      await api(`/api/projects/${pid}`, { method: 'DELETE' });
      go('/');
    } catch (e) {
      window.alert((e as Error).message);
    }
  };
  return (
    <section>
      <h1 tabIndex={-1}>{p.title || '(untitled)'}</h1>
      {note ? <p className="role-note">{note}</p> : null}
      <div className="row">
        {can.edit ? <a className="button upload-link" href={`#/projects/${pid}/upload`}>Upload and process</a> : null}
        {p.asset ? <a className="button primary" href={`#/projects/${pid}/viewer`}>Open the viewer</a>
          : <span className="muted">{can.edit ? 'No model yet: upload photos and process them.' : 'No model yet.'}</span>}
        <span className="muted">{p.uploads ?? 0} file{p.uploads === 1 ? '' : 's'} uploaded</span>
      </div>
      {p.asset ? <WeakRegions pid={pid} /> : null}
      <h2>Jobs</h2>
      <ErrorBox message={jobs.error} />
      {jobs.data && jobs.data.length === 0 ? <p className="muted">No jobs yet.</p> : null}
      {jobs.data && jobs.data.length ? (
        <table className="jobs">
          <thead><tr><th scope="col">Kind</th><th scope="col">State</th><th scope="col">Progress</th><th scope="col">Started</th><th scope="col"><span className="sr-only">Open</span></th></tr></thead>
          <tbody>
            {[...jobs.data].reverse().map((j) => (
              <tr key={j.id}>
                <td>{j.kind}</td>
                <td><StateBadge state={j.state} /></td>
                <td><Bar fraction={j.progress.fraction ?? 0} label={`${j.kind} job progress`} /> {j.progress.stage ?? ''}
                  {j.state === 'running' && j.progress.eta != null ? <span className="muted small"> · {formatEta(j.progress.eta)} left</span> : null}</td>
                <td>{when(j.started ?? j.created)}</td>
                <td><a href={`#/jobs/${j.id}`}>Open {j.kind} job</a>
                  {j.artifacts.video ? <> · <a href={j.artifacts.video} download className="video-download">Download the video (MP4)</a></> : null}</td>
              </tr>
            ))}
          </tbody>
        </table>
      ) : null}
      <h2>Metadata</h2>
      {can.edit ? (
        <MetaForm initial={initial} submitLabel="Save metadata" onSubmit={async (meta) => {
          await api(`/api/projects/${pid}`, { method: 'PUT', json: meta });
          project.reload();
        }} />
      ) : <MetaView meta={initial} />}
      <h2>Publish</h2>
      <Publish pid={pid} canEdit={can.edit} />
      {me?.accounts ? <><h2>People</h2><People pid={pid} /></> : null}
      {can.own ? (
        <>
          <h2>Danger zone</h2>
          <button className="danger delete-project" onClick={() => void remove()}>Delete project</button>
        </>
      ) : null}
    </section>
  );
}

/** The metadata as text, for those who may not change it. */
function MetaView({ meta }: { meta: Meta }) {
  const filled = META_FIELDS.filter(([k]) => meta[k]);
  if (!filled.length) return <p className="muted">No metadata yet.</p>;
  return (
    <dl className="meta-view">
      {filled.map(([k, label]) => <div key={k}><dt>{label}</dt><dd>{meta[k]}</dd></div>)}
    </dl>
  );
}
