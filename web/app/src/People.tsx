/**
 * Accounts in the app (issue 30, docs/server.md): who is logged in, the links to the Account and
 * Accounts pages and logging out (the header), and the people of a project with their roles
 * (owner, editor, viewer), which its owners change.
 * Everything is decided by the server; a refused change shows its sentence.
 */

import { useEffect, useState } from 'react';

import { api } from './api';
import { ErrorBox } from './components';

export interface Me { kind: 'open' | 'token' | 'account'; name: string; role: string; accounts: boolean }
interface Member { id: string; name: string; role: 'owner' | 'editor' | 'viewer' }

/** `/api/me`, or null while it loads (or when it cannot be read). */
export function useMe(): Me | null {
  const [me, setMe] = useState<Me | null>(null);
  useEffect(() => { api<Me>('/api/me').then(setMe).catch(() => setMe(null)); }, []);
  return me;
}

/** End this browser's login on the server and go to the login page. */
export async function logout(): Promise<void> {
  await fetch('/api/logout', { method: 'POST' }).catch(() => undefined);
  window.location.assign('/login');
}

/** The header's account line: the name (a link to the Account page), "Accounts" for admins, and
 *  "Log out"; nothing on an open single-user server (no accounts, no token). */
export function AccountBar() {
  const me = useMe();
  if (!me || me.kind === 'open') return null;
  return (
    <span className="account">
      {me.kind === 'account'
        ? <a className="account-link" href="#/account" title="Your account: password, API token">{me.name} ({me.role})</a>
        : <span className="muted">token</span>}
      {me.role === 'admin' ? <a className="accounts-link" href="#/accounts">Accounts</a> : null}
      <button type="button" className="logout" onClick={() => void logout()}>Log out</button>
    </span>
  );
}

/** The project's people and, for its owners, the form that gives or takes a role. */
export function People({ pid }: { pid: string }) {
  const [members, setMembers] = useState<Member[]>([]);
  const [you, setYou] = useState<string | null>(null);
  const [name, setName] = useState('');
  const [role, setRole] = useState<Member['role']>('viewer');
  const [error, setError] = useState<string | null>(null);
  const show = (r: { members: Member[]; you: string | null }) => { setMembers(r.members); setYou(r.you); };
  useEffect(() => {
    api<{ members: Member[]; you: string | null }>(`/api/projects/${pid}/members`).then(show)
      .catch((e) => setError((e as Error).message));
  }, [pid]);
  const set = async (who: string, r: Member['role'] | null) => {
    try {
      show(await api(`/api/projects/${pid}/members`, { method: 'PUT', json: { name: who, role: r } }));
      setError(null);
      setName('');
    } catch (e) { setError((e as Error).message); }
  };
  const owner = you === 'owner';
  return (
    <section className="people" aria-label="People">
      <ErrorBox message={error} />
      {members.length ? (
        <ul className="members">
          {members.map((m) => (
            <li key={m.id}><span className="member-name">{m.name}</span>: <span className="member-role">{m.role}</span>
              {owner ? <> <button type="button" onClick={() => void set(m.name, null)}>Remove</button></> : null}</li>
          ))}
        </ul>
      ) : <p className="muted">No one has a role on this project yet.</p>}
      {owner ? (
        <form onSubmit={(e) => { e.preventDefault(); void set(name, role); }}>
          <label>Account <input className="member-new" value={name} onChange={(e) => setName(e.target.value)} /></label>{' '}
          <label>Role{' '}
            <select className="member-role-new" value={role} onChange={(e) => setRole(e.target.value as Member['role'])}>
              <option value="viewer">viewer: opens and measures</option>
              <option value="editor">editor: also changes</option>
              <option value="owner">owner: also deletes and gives roles</option>
            </select>
          </label>{' '}
          <button type="submit" disabled={!name.trim()}>Give the role</button>
        </form>
      ) : <p className="muted">Your role here: {you ?? 'none'}. Only owners give roles.</p>}
    </section>
  );
}
