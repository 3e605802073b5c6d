"""Accounts, login sessions, API tokens and per-project roles (issue 30), in the platform database.

Passwords are hashed with argon2id (``argon2-cffi``); sessions and API tokens are random secrets
of which only the SHA-256 is stored, so a copy of the database logs nobody in. The tables are made
on first use (``CREATE TABLE IF NOT EXISTS``, like the measurements): a data dir of an older hnerf
gains them without a numbered migration, and a server with no account behaves as before.

Account roles (``admin``, ``editor``, ``viewer``) say what one may do on the whole server (an
admin everything, an editor create projects, a viewer only what a project grants); project roles
(``owner``, ``editor``, ``viewer``) say what one may do on one project. server/access.py decides.

The platform always keeps someone to run it: the last admin cannot be demoted or deleted, nor the
only owner of a project deleted (:class:`AccountConflict`, for the API and ``hnerf users`` alike).
"""

from __future__ import annotations

import hashlib
import re
import secrets
import time

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

from heritage_nerf.server.storage import Store, new_id

ROLES = ("admin", "editor", "viewer")
"""Account roles, most powerful first."""
PROJECT_ROLES = ("owner", "editor", "viewer")
"""Roles on one project, most powerful first."""
SESSION_SECONDS = 14 * 24 * 3600
"""How long a login lasts (the cookie's Max-Age and the stored expiry)."""
MIN_PASSWORD = 8
_NAME = re.compile(r"[a-z0-9][a-z0-9._-]{0,63}")
_HASHER = PasswordHasher()
# verified against when a name is unknown, so that a wrong name costs as long as a wrong password
# (a faster refusal would tell an outsider which names exist)
_DUMMY = _HASHER.hash(secrets.token_urlsafe(16))

_TABLES = """
CREATE TABLE IF NOT EXISTS users (id TEXT PRIMARY KEY, name TEXT NOT NULL UNIQUE, role TEXT NOT NULL,
    pw_hash TEXT NOT NULL, api_hash TEXT UNIQUE, created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS sessions (hash TEXT PRIMARY KEY, user_id TEXT NOT NULL REFERENCES users(id)
    ON DELETE CASCADE, expires REAL NOT NULL);
CREATE TABLE IF NOT EXISTS members (project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
    user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE, role TEXT NOT NULL,
    PRIMARY KEY (project_id, user_id))
"""


class AccountError(ValueError):
    """Bad account input (a taken name, a short password, an unknown role): the message says what to do."""


class AccountConflict(AccountError):
    """A change that would leave the platform without an admin, or a project without an owner (a
    409 on the API): the message says what to do first."""


def check_new_password(password: str) -> None:
    """Raise :class:`AccountError` for a password too short to be kept."""
    if len(password or "") < MIN_PASSWORD:
        raise AccountError(f"the password must have at least {MIN_PASSWORD} characters")


def _digest(secret: str) -> str:
    return hashlib.sha256(secret.encode("utf-8", "surrogatepass")).hexdigest()


def public_user(u: dict) -> dict:
    """An account as clients see it (never a hash)."""
    return {"id": u["id"], "name": u["name"], "role": u["role"], "created": u["created"]}


class Accounts:
    """The accounts of the platform whose database is ``store``'s."""

    def __init__(self, store: Store):
        self.store = store
        with store.tx() as c:
            for stmt in filter(str.strip, _TABLES.split(";")):
                c.execute(stmt)

    # ------------------------------------------------------------------ accounts
    def any(self) -> bool:
        """Whether at least one account exists (then anonymous requests see only what is public)."""
        return self.store._one("SELECT EXISTS(SELECT 1 FROM users) AS n")["n"] == 1

    def add(self, name: str, password: str, role: str = "editor", only_if_first: bool = False) -> dict:
        """Create an account; raises :class:`AccountError` for a bad name, password or role.
        ``only_if_first``: the first-run form's account, refused (:class:`AccountConflict`) once any
        account exists -- checked in the insert's own write transaction, so two first-run forms
        sent at once cannot both make an admin."""
        name = (name or "").strip().lower()
        if not _NAME.fullmatch(name):
            raise AccountError(f"account name {name[:70]!r}: use 1-64 lower-case letters, digits, '.', '_' or '-'")
        if role not in ROLES:
            raise AccountError(f"role {role!r}: give one of {', '.join(ROLES)}")
        check_new_password(password)
        if self.by_name(name) is not None:
            raise AccountError(f"there is already an account {name!r}: choose another name")
        uid, pw_hash = new_id(), _HASHER.hash(password)  # argon2 before the write lock, not under it
        with self.store.tx() as c:
            if only_if_first and c.execute("SELECT EXISTS(SELECT 1 FROM users) AS n").fetchone()["n"]:
                raise AccountConflict("an account was made a moment ago: the first-run form is used up; log in")
            c.execute("INSERT INTO users VALUES (?, ?, ?, ?, NULL, ?)", (uid, name, role, pw_hash, time.time()))
        return self.get(uid)

    def get(self, uid: str) -> dict | None:
        return self.store._one("SELECT * FROM users WHERE id = ?", (uid,))

    def by_name(self, name: str) -> dict | None:
        return self.store._one("SELECT * FROM users WHERE name = ?", ((name or "").strip().lower(),))

    def users(self) -> list[dict]:
        return self.store._all("SELECT * FROM users ORDER BY name")

    def set_role(self, uid: str, role: str) -> dict | None:
        """Change an account's role; refuses (:class:`AccountConflict`) to demote the last admin."""
        if role not in ROLES:
            raise AccountError(f"role {role!r}: give one of {', '.join(ROLES)}")
        # the check and the change in one write transaction: two admins demoting each other at
        # once must not both pass the count and leave none
        with self.store.tx() as c:
            if role != "admin":
                _refuse_last_admin(c, uid, "demote")
            c.execute("UPDATE users SET role = ? WHERE id = ?", (role, uid))
        return self.get(uid)

    def remove(self, uid: str) -> None:
        """Delete an account with its sessions, API token and project roles (the tables' ON DELETE
        CASCADE; the token is a column of the account). Refuses (:class:`AccountConflict`) the last
        admin, and the only owner of any project (it would be left with nobody to run it)."""
        with self.store.tx() as c:
            user = c.execute("SELECT name FROM users WHERE id = ?", (uid,)).fetchone()
            if user is None:
                return  # already gone (two admins deleting it at once)
            _refuse_last_admin(c, uid, "delete")
            only = c.execute(_ONLY_OWNER, (uid,)).fetchall()
            if only:
                name = user["name"]
                n = len(only)
                titles = ", ".join(repr(r["title"] or r["project_id"]) for r in only[:3]) + (", ..." if n > 3 else "")
                them = "them" if n > 1 else "it"
                raise AccountConflict(
                    f"account {name!r} is the only owner of {n} project{'s' if n > 1 else ''} ({titles}): make "
                    f"another account owner of {them} first (the project's People panel, or PUT "
                    f"/api/projects/{{id}}/members), or delete {them}")
            c.execute("DELETE FROM users WHERE id = ?", (uid,))

    def check_password(self, name: str, password: str) -> dict | None:
        """The account when ``password`` is its password, else None -- in the same time whether
        or not the name exists."""
        u = self.by_name(name)
        try:
            _HASHER.verify(u["pw_hash"] if u else _DUMMY, password or "")
        except (VerificationError, InvalidHashError):
            return None
        return u

    def verify_password(self, uid: str, password: str) -> bool:
        """Whether ``password`` is the password of account ``uid`` (the same argon2 work as a login)."""
        u = self.get(uid)
        try:
            return _HASHER.verify(u["pw_hash"] if u else _DUMMY, password or "") and u is not None
        except (VerificationError, InvalidHashError):
            return False

    def set_password(self, uid: str, password: str) -> None:
        """Give account ``uid`` a new password (its sessions stay: :meth:`end_sessions` ends them)."""
        check_new_password(password)
        with self.store.tx() as c:
            c.execute("UPDATE users SET pw_hash = ? WHERE id = ?", (_HASHER.hash(password), uid))

    # ------------------------------------------------------------------ sessions and API tokens
    def start_session(self, uid: str) -> str:
        """A new login of ``uid``: returns the secret the cookie carries."""
        secret = secrets.token_urlsafe(32)
        now = time.time()
        with self.store.tx() as c:
            c.execute("DELETE FROM sessions WHERE expires < ?", (now,))
            c.execute("INSERT INTO sessions VALUES (?, ?, ?)", (_digest(secret), uid, now + SESSION_SECONDS))
        return secret

    def session_user(self, secret: str) -> dict | None:
        """The account logged in with cookie value ``secret`` (None when unknown or expired)."""
        return self.store._one("SELECT users.* FROM sessions JOIN users ON users.id = sessions.user_id "
                               "WHERE sessions.hash = ? AND sessions.expires > ?", (_digest(secret), time.time()))

    def end_session(self, secret: str) -> None:
        with self.store.tx() as c:
            c.execute("DELETE FROM sessions WHERE hash = ?", (_digest(secret),))

    def end_sessions(self, uid: str, keep: str | None = None) -> int:
        """End every login of ``uid`` but the one whose cookie value is ``keep``; returns how many."""
        with self.store.tx() as c:
            return c.execute("DELETE FROM sessions WHERE user_id = ? AND hash != ?",
                             (uid, _digest(keep) if keep else "")).rowcount

    def new_api_token(self, uid: str) -> str:
        """A fresh API token of ``uid`` (replacing the previous one); shown once, stored hashed."""
        secret = "hn_" + secrets.token_urlsafe(32)
        with self.store.tx() as c:
            c.execute("UPDATE users SET api_hash = ? WHERE id = ?", (_digest(secret), uid))
        return secret

    def api_user(self, secret: str) -> dict | None:
        """The account whose API token is ``secret`` (looked up by its hash: no timing to learn)."""
        if not secret.startswith("hn_"):
            return None
        return self.store._one("SELECT * FROM users WHERE api_hash = ?", (_digest(secret),))

    # ------------------------------------------------------------------ project roles
    def member_role(self, pid: str, uid: str) -> str | None:
        row = self.store._one("SELECT role FROM members WHERE project_id = ? AND user_id = ?", (pid, uid))
        return row["role"] if row else None

    def set_member(self, pid: str, uid: str, role: str | None) -> None:
        """Give ``uid`` ``role`` on project ``pid`` (None: take every role away)."""
        if role is not None and role not in PROJECT_ROLES:
            raise AccountError(f"project role {role!r}: give one of {', '.join(PROJECT_ROLES)} (or null to remove)")
        with self.store.tx() as c:
            if role is None:
                c.execute("DELETE FROM members WHERE project_id = ? AND user_id = ?", (pid, uid))
            else:
                c.execute("INSERT INTO members VALUES (?, ?, ?) ON CONFLICT(project_id, user_id) DO UPDATE "
                          "SET role = excluded.role", (pid, uid, role))

    def members(self, pid: str) -> list[dict]:
        """``[{id, name, role}]`` of project ``pid``, owners first."""
        rows = self.store._all("SELECT users.id, users.name, members.role FROM members JOIN users ON "
                               "users.id = members.user_id WHERE members.project_id = ? ORDER BY users.name", (pid,))
        return sorted(rows, key=lambda r: PROJECT_ROLES.index(r["role"]))

    def projects_of(self, uid: str) -> set[str]:
        """The ids of the projects ``uid`` has a role on."""
        return set(self.roles_of(uid))

    def roles_of(self, uid: str) -> dict[str, str]:
        """``{project id: role}`` of every project ``uid`` has a role on."""
        rows = self.store._all("SELECT project_id, role FROM members WHERE user_id = ?", (uid,))
        return {r["project_id"]: r["role"] for r in rows}


_ONLY_OWNER = """SELECT m.project_id, json_extract(p.meta, '$.title') AS title FROM members m
    JOIN projects p ON p.id = m.project_id WHERE m.user_id = ? AND m.role = 'owner' AND NOT EXISTS
    (SELECT 1 FROM members o WHERE o.project_id = m.project_id AND o.role = 'owner' AND o.user_id != m.user_id)
    ORDER BY p.created"""


def _refuse_last_admin(c, uid: str, doing: str) -> None:
    """Raise :class:`AccountConflict` when ``uid`` is the only admin account (read in the caller's
    transaction): without one, nobody could manage the accounts from the app."""
    row = c.execute("SELECT name, role FROM users WHERE id = ?", (uid,)).fetchone()
    if row is None or row["role"] != "admin":
        return
    if c.execute("SELECT COUNT(*) AS n FROM users WHERE role = 'admin'").fetchone()["n"] <= 1:
        raise AccountConflict(f"account {row['name']!r} is the last admin: make another account admin first, "
                              f"then {doing} this one")
