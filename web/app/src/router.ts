/** A small hash router: `#/projects/ID/upload` and friends, so the server only serves `/`. */

import { useEffect, useState } from 'react';

export type Route =
  | { page: 'projects' }
  | { page: 'new' }
  | { page: 'project'; pid: string }
  | { page: 'upload'; pid: string }
  | { page: 'job'; jid: string }
  | { page: 'viewer'; pid: string; region?: number }
  | { page: 'paradata'; pid: string }
  | { page: 'account' }
  | { page: 'accounts' }
  | { page: 'missing'; path: string };

export function parseRoute(hash: string): Route {
  const path = hash.replace(/^#/, '') || '/';
  const parts = path.split('/').filter(Boolean);
  if (parts.length === 0 || (parts.length === 1 && parts[0] === 'projects')) return { page: 'projects' };
  if (parts[0] === 'projects' && parts[1] === 'new' && parts.length === 2) return { page: 'new' };
  if (parts[0] === 'projects' && parts.length === 2) return { page: 'project', pid: parts[1] };
  if (parts[0] === 'projects' && parts.length === 3 && parts[2] === 'upload') return { page: 'upload', pid: parts[1] };
  if (parts[0] === 'projects' && parts.length === 3 && parts[2] === 'viewer') return { page: 'viewer', pid: parts[1] };
  if (parts[0] === 'projects' && parts.length === 5 && parts[2] === 'viewer' && parts[3] === 'region' && /^\d+$/.test(parts[4])) {
    return { page: 'viewer', pid: parts[1], region: Number(parts[4]) }; // the viewer at a weak region's camera
  }
  if (parts[0] === 'projects' && parts.length === 3 && parts[2] === 'paradata') return { page: 'paradata', pid: parts[1] };
  if (parts.length === 1 && parts[0] === 'account') return { page: 'account' }; // one's own account
  if (parts.length === 1 && parts[0] === 'accounts') return { page: 'accounts' }; // admins: every account
  if (parts[0] === 'jobs' && parts.length === 2) return { page: 'job', jid: parts[1] };
  return { page: 'missing', path };
}

export function useRoute(): Route {
  const [route, setRoute] = useState(() => parseRoute(location.hash));
  useEffect(() => {
    const on = () => setRoute(parseRoute(location.hash));
    window.addEventListener('hashchange', on);
    return () => window.removeEventListener('hashchange', on);
  }, []);
  return route;
}

export function go(path: string): void {
  location.hash = `#${path}`;
}
