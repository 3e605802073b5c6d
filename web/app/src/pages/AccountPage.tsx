/**
 * The Account page (`#/account`): who this login is, changing one's password (the current one
 * first; the server ends the account's other logins), a new API token for scripts (shown once:
 * only its hash is kept; the previous one stops working) and logging out. Every refusal shows the
 * server's sentence.
 */

import { useState, type FormEvent } from 'react';

import { api } from '../api';
import { ErrorBox } from '../components';
import { logout, useMe } from '../People';

export function AccountPage() {
  const me = useMe();
  if (!me) return <section><h1 tabIndex={-1}>Account</h1><p role="status">Loading…</p></section>;
  if (me.kind !== 'account') {
    return (
      <section>
        <h1 tabIndex={-1}>Account</h1>
        <p>{me.kind === 'open'
          ? 'This server has no accounts: it runs as one user on this machine, with nothing to log in to.'
          : "You are logged in with the server's access token (--token), which has no password or API token of its own."}</p>
        {me.role === 'admin' && me.kind !== 'open' ? <p><a href="#/accounts">Manage the accounts</a></p> : null}
      </section>
    );
  }
  return (
    <section className="account-page">
      <h1 tabIndex={-1}>Account</h1>
      <p>Logged in as <strong className="account-name">{me.name}</strong>, role{' '}
        <span className="account-role">{me.role}</span>
        {me.role === 'admin' ? <> (<a href="#/accounts">manage the accounts</a>)</> : null}.</p>
      <h2>Change the password</h2>
      <PasswordForm name={me.name} />
      <h2>API token</h2>
      <TokenBox />
      <h2>Log out</h2>
      <p className="muted">Ends this browser's login on the server.</p>
      <button type="button" className="account-logout" onClick={() => void logout()}>Log out</button>
    </section>
  );
}

function PasswordForm({ name }: { name: string }) {
  const [current, setCurrent] = useState('');
  const [next, setNext] = useState('');
  const [again, setAgain] = useState('');
  const [error, setError] = useState<string | null>(null);
  const [done, setDone] = useState('');
  const submit = async (e: FormEvent) => {
    e.preventDefault();
    setDone('');
    if (next !== again) { setError('The two new passwords differ: type them again.'); return; }
    try {
      const r = await api<{ sessions_ended: number }>('/api/me/password', { method: 'PUT', json: { current, new: next } });
      setError(null);
      setCurrent(''); setNext(''); setAgain('');
      const n = r.sessions_ended;
      setDone(`Password changed. ${n ? `${n} other login${n === 1 ? '' : 's'} of this account ended; ` : ''}this one goes on.`);
    } catch (err) { setError((err as Error).message); }
  };
  return (
    <form className="password-form" onSubmit={submit} aria-label="Change the password">
      {/* the name, hidden, lets a password manager tie the new password to the account */}
      <input type="text" name="username" autoComplete="username" value={name} readOnly hidden />
      <label><span>Current password</span><input name="current-password" type="password" autoComplete="current-password"
        required value={current} onChange={(e) => setCurrent(e.target.value)} /></label>
      <label><span>New password (8 characters or more)</span><input name="new-password" type="password"
        autoComplete="new-password" required value={next} onChange={(e) => setNext(e.target.value)} /></label>
      <label><span>New password again</span><input name="new-password-again" type="password" autoComplete="new-password"
        required value={again} onChange={(e) => setAgain(e.target.value)} /></label>
      <div className="row"><button type="submit" className="primary">Change the password</button></div>
      <p role="status" className="password-done">{done}</p>
      <ErrorBox message={error} />
    </form>
  );
}

function TokenBox() {
  const [token, setToken] = useState<string | null>(null);
  const [error, setError] = useState<string | null>(null);
  const make = async () => {
    try {
      setToken((await api<{ token: string }>('/api/me/token', { method: 'POST' })).token);
      setError(null);
    } catch (e) { setError((e as Error).message); }
  };
  return (
    <div className="token-box">
      <p className="muted">For scripts: send it as <code>Authorization: Bearer TOKEN</code>. An account has one token at a
        time: a new one replaces the previous, which stops working at once.</p>
      <button type="button" className="new-token" onClick={() => void make()}>New API token</button>
      {token ? (
        <p role="status">Copy it now, it is shown only once (the previous token no longer works):{' '}
          <code className="api-token">{token}</code></p>
      ) : null}
      <ErrorBox message={error} />
    </div>
  );
}
