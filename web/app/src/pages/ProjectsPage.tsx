/** Projects: the list (thumbnail, title, state of the latest job) and the create form. */

import { api, emptyMeta, thumbnailUrl, type Job, type Project, type UploadRow } from '../api';
import { ErrorBox, MetaForm, StateBadge, useAsync, when } from '../components';
import { useMe } from '../People';
import { go } from '../router';

interface Row {
  project: Project;
  latest: Job | null;
  thumb: string | null;
}

/** The first photo of the project, or a tile with the title's initial. */
function Thumb({ p, src }: { p: Project; src: string | null }) {
  if (src) return <img className="thumb" src={src} alt="" />;
  const hue = parseInt(p.id.slice(0, 4), 16) % 360;
  return (
    <div className="thumb" aria-hidden="true" style={{ background: `hsl(${hue} 35% 35%)` }}>
      {(p.title || '?').slice(0, 1).toUpperCase()}
    </div>
  );
}

export function ProjectsPage() {
  const { data, error } = useAsync(async (): Promise<Row[]> => {
    const projects = await api<Project[]>('/api/projects');
    return Promise.all(projects.reverse().map(async (project) => {
      const [jobs, ups] = await Promise.all([
        api<Job[]>(`/api/projects/${project.id}/jobs`).catch(() => [] as Job[]),
        api<{ files: UploadRow[] }>(`/api/projects/${project.id}/uploads`).catch(() => ({ files: [] as UploadRow[] })),
      ]);
      const photo = ups.files.find((f) => f.kind === 'image');
      return { project, latest: jobs.length ? jobs[jobs.length - 1] : null,
        thumb: photo ? thumbnailUrl(project.id, photo.id) : null };
    }));
  }, []);
  const me = useMe();
  // a viewer account creates nothing (the server's `create` level): no button that only gets a 403
  const creates = !(me?.kind === 'account' && me.role === 'viewer');
  return (
    <section>
      <div className="row spread">
        <h1 tabIndex={-1}>Projects</h1>
        {creates ? <a className="button" href="#/projects/new">New project</a> : null}
      </div>
      <ErrorBox message={error} advice="Is hnerf serve running? Reload the page to retry." />
      {data === null && !error ? <p role="status">Loading projects…</p> : null}
      {data !== null && data.length === 0 ? (
        <div className="empty">
          <p>No projects yet. A project holds the photos or video of one heritage object, its
            metadata, the trained model and its annotations.</p>
          {creates ? <a className="button" href="#/projects/new">Create the first project</a>
            : <p className="muted">Your account is a viewer: a project's owner gives you a role on it.</p>}
        </div>
      ) : null}
      {data && data.length ? (
        <ul className="project-list" aria-label="Projects">
          {data.map(({ project: p, latest, thumb }) => (
            <li key={p.id} className="project-card">
              <Thumb p={p} src={thumb} />
              <div className="grow">
                <h2><a href={`#/projects/${p.id}`}>{p.title || '(untitled)'}</a></h2>
                <p className="muted">{[p.object, p.place].filter(Boolean).join(' · ') || 'no description'}</p>
                <p className="muted small">updated {when(p.updated)}{p.you && p.you !== 'owner'
                  ? <> · <span className="project-role">you are {p.you === 'editor' ? 'an editor' : 'a viewer'}</span></> : null}</p>
              </div>
              <div className="state">
                {latest ? <><span className="muted small">{latest.kind}</span> <StateBadge state={latest.state} /></>
                  : <span className="muted small">nothing processed</span>}
              </div>
            </li>
          ))}
        </ul>
      ) : null}
    </section>
  );
}

export function NewProjectPage() {
  return (
    <section>
      <h1 tabIndex={-1}>New project</h1>
      <p className="muted">Describe the object; you can edit this later. Then upload its photos.</p>
      <MetaForm initial={emptyMeta()} submitLabel="Create project" onSubmit={async (meta) => {
        const p = await api<Project>('/api/projects', { method: 'POST', json: meta });
        go(`/projects/${p.id}/upload`);
      }} />
    </section>
  );
}
