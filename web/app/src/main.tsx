/**
 * The platform web app (issue "Platform web app"): projects, upload and processing, the live
 * training view, and the viewer with annotations, video and export. Served by `hnerf serve` at
 * `/`; all data comes from the HTTP API under /api (docs/server.md, docs/app.md).
 */

import './style.css';

import { StrictMode, useEffect, useRef } from 'react';
import { createRoot } from 'react-dom/client';

import { JobPage } from './pages/JobPage';
import { ProjectPage } from './pages/ProjectPage';
import { NewProjectPage, ProjectsPage } from './pages/ProjectsPage';
import { UploadPage } from './pages/UploadPage';
import { ViewerPage } from './pages/ViewerPage';
import { ParadataPage } from './pages/ParadataPage';
import { AccountPage } from './pages/AccountPage';
import { AccountsPage } from './pages/AccountsPage';
import { AccountBar, useMe } from './People';
import { useRoute, type Route } from './router';

function Page({ route }: { route: Route }) {
  switch (route.page) {
    case 'projects': return <ProjectsPage />;
    case 'new': return <NewProjectPage />;
    case 'project': return <ProjectPage key={route.pid} pid={route.pid} />;
    case 'upload': return <UploadPage key={route.pid} pid={route.pid} />;
    case 'job': return <JobPage key={route.jid} jid={route.jid} />;
    case 'viewer': return <ViewerPage key={`${route.pid}/${route.region ?? ''}`} pid={route.pid} region={route.region} />;
    case 'paradata': return <ParadataPage key={route.pid} pid={route.pid} />;
    case 'account': return <AccountPage />;
    case 'accounts': return <AccountsPage />;
    default:
      return (
        <section>
          <h1 tabIndex={-1}>Page not found</h1>
          <p>There is no page at <code>{route.path}</code>. <a href="#/">Go to the projects</a>.</p>
        </section>
      );
  }
}

/** The main links; "New project" only for those who may create one (not a viewer account). */
function MainNav() {
  const me = useMe();
  return (
    <nav aria-label="Main">
      <a href="#/">Projects</a>
      {me?.kind === 'account' && me.role === 'viewer' ? null : <a href="#/projects/new">New project</a>}
      <a href="/docs">API</a>
    </nav>
  );
}

function App() {
  const route = useRoute();
  const main = useRef<HTMLElement>(null);
  // a new page: move the focus to its heading, so keyboard and screen-reader users start there
  useEffect(() => {
    const h = main.current?.querySelector('h1');
    if (h instanceof HTMLElement) h.focus();
  }, [route]);
  return (
    <>
      <a className="skip" href="#main" onClick={(e) => { e.preventDefault(); main.current?.focus(); }}>Skip to content</a>
      <header className="top">
        <a className="brand" href="#/">heritage-nerf</a>
        <MainNav />
        <AccountBar />
      </header>
      <main id="main" ref={main} tabIndex={-1}>
        <Page route={route} />
      </main>
    </>
  );
}

createRoot(document.getElementById('root') as HTMLElement).render(<StrictMode><App /></StrictMode>);
