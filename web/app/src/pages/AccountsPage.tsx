/**
 * The Accounts page (`#/accounts`, admins): every account with its role, adding one (name,
 * password, role), changing a role and deleting an account (after a confirm; its logins, API
 * token and project roles go with it). The server keeps the platform runnable -- the last admin
 * is never demoted or deleted, nor the only owner of a project deleted -- and its refusal is
 * shown as its sentence; so is the 403 a non-admin gets on opening the page.
 */

import { useState, type FormEvent } from 'react';

import { api } from '../api';
import { ErrorBox, useAsync, when } from '../components';
import { useMe } from '../People';

interface Account { id: string; name: string; role: Role; created: number }
type Role = 'admin' | 'editor' | 'viewer';

const ROLE_HELP: Record<Role, string> = {
  admin: 'admin: everything, every project, the accounts',
  editor: 'editor: creates projects (and owns them)',
  viewer: 'viewer: opens and measures what a project gives it',
};

export function AccountsPage() {
  const list = useAsync(() => api<Account[]>('/api/users'), []);
  const me = useMe();
  const [error, setError] = useState<string | null>(null);
  const [notice, setNotice] = useState('');
  const run = async (what: () => Promise<unknown>, done: string) => {
    try {
      await what();
      setError(null);
      setNotice(done);
    } catch (e) {
      setError((e as Error).message);
      setNotice('');
    }
    list.reload(); // a refused role change: the select shows the stored role again
  };
  const setRole = (a: Account, role: Role) => void run(
    () => api(`/api/users/${a.id}`, { method: 'PUT', json: { role } }), `${a.name} is now ${role}.`);
  const remove = (a: Account) => {
    if (!window.confirm(`Delete the account ${a.name}? Its logins, API token and project roles go with it.`)) return;
    void run(() => api(`/api/users/${a.id}`, { method: 'DELETE' }), `Account ${a.name} deleted.`);
  };
  return (
    <section className="accounts-page">
      <h1 tabIndex={-1}>Accounts</h1>
      <p className="muted">Who may log in to this server, and what each may do on all of it. What one may do on a
        project is given on that project's page (People).</p>
      <ErrorBox message={list.error} advice="Only admins manage the accounts." />
      <ErrorBox message={error} />
      <p role="status" className="accounts-notice">{notice}</p>
      {list.data ? (
        <table className="accounts">
          <thead><tr><th scope="col">Name</th><th scope="col">Role</th><th scope="col">Created</th>
            <th scope="col"><span className="sr-only">Delete</span></th></tr></thead>
          <tbody>
            {list.data.map((a) => (
              <tr key={a.id} className="account-row" data-name={a.name}>
                <td className="account-row-name">{a.name}{me?.kind === 'account' && me.name === a.name ? ' (you)' : ''}</td>
                <td><select className="account-row-role" aria-label={`Role of ${a.name}`} value={a.role}
                            onChange={(e) => setRole(a, e.target.value as Role)}>
                  {(Object.keys(ROLE_HELP) as Role[]).map((r) => <option key={r} value={r}>{r}</option>)}
                </select></td>
                <td>{when(a.created)}</td>
                <td><button type="button" className="danger account-delete" aria-label={`Delete account ${a.name}`}
                            onClick={() => remove(a)}>Delete</button></td>
              </tr>
            ))}
          </tbody>
        </table>
      ) : null}
      {list.data ? <AddAccount onAdded={(name, role) => { setError(null); setNotice(`Account ${name} (${role}) added: it can log in now.`); list.reload(); }} /> : null}
    </section>
  );
}

function AddAccount({ onAdded }: { onAdded: (name: string, role: Role) => void }) {
  const [name, setName] = useState('');
  const [password, setPassword] = useState('');
  const [role, setRole] = useState<Role>('editor');
  const [error, setError] = useState<string | null>(null);
  const submit = async (e: FormEvent) => {
    e.preventDefault();
    try {
      const a = await api<Account>('/api/users', { method: 'POST', json: { name, password, role } });
      setError(null);
      setName('');
      setPassword('');
      onAdded(a.name, a.role);
    } catch (err) { setError((err as Error).message); }
  };
  return (
    <form className="account-add" onSubmit={submit} aria-label="Add an account">
      <h2>Add an account</h2>
      <label><span>Name</span><input name="account-name" autoComplete="off" required value={name}
        onChange={(e) => setName(e.target.value)} /></label>
      <label><span>Password (8 characters or more)</span><input name="account-password" type="password"
        autoComplete="new-password" required value={password} onChange={(e) => setPassword(e.target.value)} /></label>
      <label><span>Role</span>
        <select name="account-role" value={role} onChange={(e) => setRole(e.target.value as Role)}>
          {(Object.keys(ROLE_HELP) as Role[]).map((r) => <option key={r} value={r}>{ROLE_HELP[r]}</option>)}
        </select></label>
      <div className="row"><button type="submit" className="primary">Add account</button></div>
      <p className="muted small">Tell the person their name and password; they change it on their Account page.</p>
      <ErrorBox message={error} />
    </form>
  );
}
