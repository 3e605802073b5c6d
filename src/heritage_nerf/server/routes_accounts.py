"""Routes: logging in and out, the first-run account, who am I, one's password and API token,
accounts (admins: add, change, delete), project roles.

The login page is plain HTML forms (no script, so the app's CSP holds). A wrong name and a wrong
password get the same answer in the same time (server/accounts.py), and failed logins are limited
per client address (server/quotas.py). The session cookie is HttpOnly, SameSite=Strict, and
Secure when ``--public-url`` is https.

A password change needs the current password, costs a login's argon2 work and counts toward the
same failed-login limit (a stolen session must not become a fast password oracle); it ends the
account's other logins. The refusals that keep the platform runnable (the last admin, a project's
only owner) are Accounts' own, so ``hnerf users`` gives the same ones.
"""

from __future__ import annotations

import html
import ipaddress

from fastapi import APIRouter, Form, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse
from pydantic import BaseModel, Field

from heritage_nerf.server.access import principal_of, project_role
from heritage_nerf.server.accounts import (
    SESSION_SECONDS,
    AccountConflict,
    AccountError,
    check_new_password,
    public_user,
)
from heritage_nerf.server.auth import COOKIE, SESSION_COOKIE, cookies_of
from heritage_nerf.server.deps import client_of, platform_of, project_or_404

router = APIRouter()
WRONG_LOGIN = "wrong account name or password (or token): try again"
_PAGE = """<!doctype html><meta charset="utf-8"><title>heritage-nerf: log in</title>
<body style="font-family:sans-serif;max-width:30em;margin:4em auto"><h1>heritage-nerf</h1>{forms}</body>"""
_ACCOUNT_FORM = """<form method="post" action="/api/login"><p><label>Account <input name="name" autocomplete="username"
 autofocus></label></p><p><label>Password <input name="password" type="password" autocomplete="current-password">
</label></p><button>Log in</button></form>"""
_TOKEN_FORM = """<p>Or enter the access token that <code>hnerf serve</code> printed.</p>
<form method="post" action="/api/login"><input name="token" type="password" size="40"> <button>Log in</button></form>"""
_SETUP_FORM = """<h2>First run: create the admin account</h2><p>This server has no account yet. The first one is an
admin; add more with <code>hnerf users add NAME</code> (or <code>POST /api/users</code>).</p>
<form method="post" action="/api/setup"><p><label>Account <input name="name" autocomplete="username"></label></p>
<p><label>Password (8 characters or more) <input name="password" type="password" autocomplete="new-password">
</label></p><button>Create and log in</button></form>"""


def _secure(request: Request) -> bool:
    return platform_of(request).cfg.public_url.startswith("https://") or request.url.scheme == "https"


def _logged_in(request: Request, uid: str) -> RedirectResponse:
    secret = platform_of(request).accounts.start_session(uid)
    resp = RedirectResponse("/", status_code=303)
    resp.set_cookie(SESSION_COOKIE, secret, max_age=SESSION_SECONDS, httponly=True, samesite="strict",
                    secure=_secure(request))
    return resp


def setup_allowed(request: Request) -> bool:
    """The first-run form: no account yet, and asked from this machine, not through a proxy (behind
    one every client may look local; use ``hnerf users add`` there) -- and on a server with a
    ``--token``, by a caller who sent it (another user of this machine is local too)."""
    pf = platform_of(request)
    if pf.accounts.any() or (pf.cfg.token and principal_of(request).kind != "token"):
        return False
    if any(h in request.headers for h in ("x-forwarded-for", "forwarded", "x-real-ip")):
        return False
    try:
        return ipaddress.ip_address(client_of(request)).is_loopback
    except ValueError:
        return False


@router.get("/login", response_class=HTMLResponse, include_in_schema=False)
def login_page(request: Request):
    pf = platform_of(request)
    forms = (_SETUP_FORM if setup_allowed(request) else "") + (_ACCOUNT_FORM if pf.accounts.any() else "")
    if pf.cfg.token:
        forms += _TOKEN_FORM
    # the forms post to this origin, and the same-origin check of writes needs their Origin: under
    # the server's usual no-referrer policy a browser sends 'Origin: null' for a form
    return HTMLResponse(_PAGE.format(forms=forms or "<p>This server needs no login: open <a href='/'>the app</a>.</p>"),
                        headers={"Referrer-Policy": "same-origin"})


@router.post("/api/login", tags=["platform"])
def login(request: Request, name: str = Form(""), password: str = Form(""), token: str = Form("")):
    """Log in with an account's name and password (the ``hnerf_session`` cookie), or with the
    server's token (the ``hnerf_token`` cookie); then a 303 to the app."""
    import hmac

    pf = platform_of(request)
    client = client_of(request)
    pf.guards.check_login_rate(client)
    if token:
        if pf.cfg.token and hmac.compare_digest(token.encode(), pf.cfg.token.encode()):
            resp = RedirectResponse("/", status_code=303)
            resp.set_cookie(COOKIE, token, httponly=True, samesite="strict", secure=_secure(request))
            return resp
    elif name:
        user = pf.accounts.check_password(name, password)
        if user is not None:
            return _logged_in(request, user["id"])
    pf.guards.login_failed(client)
    raise HTTPException(401, WRONG_LOGIN)


@router.post("/api/logout", tags=["platform"])
def logout(request: Request):
    """End this browser's login (the session is deleted on the server, the cookies cleared)."""
    secret = cookies_of({"cookie": request.headers.get("cookie", "")}).get(SESSION_COOKIE)
    if secret:
        platform_of(request).accounts.end_session(secret)
    resp = RedirectResponse("/login", status_code=303)
    resp.delete_cookie(SESSION_COOKIE, httponly=True, samesite="strict", secure=_secure(request))
    resp.delete_cookie(COOKIE, httponly=True, samesite="strict", secure=_secure(request))
    return resp


@router.post("/api/setup", tags=["platform"])
def setup(request: Request, name: str = Form(...), password: str = Form(...)):
    """The first-run page's form: the first account (an admin), from this machine only."""
    if not setup_allowed(request):
        raise HTTPException(403, "the first-run account can only be made once, from this machine and not through "
                                 "a proxy: use 'hnerf users add NAME --role admin' on the server")
    try:
        user = platform_of(request).accounts.add(name, password, "admin", only_if_first=True)
    except AccountConflict as e:  # another first-run form won the race
        raise HTTPException(403, str(e)) from None
    except AccountError as e:
        raise HTTPException(422, str(e)) from None
    return _logged_in(request, user["id"])


@router.get("/api/me", tags=["platform"])
def me(request: Request):
    """Who this request is: ``{kind: open|token|account, name, role, accounts}`` (``accounts``: whether
    the server has any, i.e. whether logging out means anything)."""
    p = principal_of(request)
    return {"kind": p.kind, "name": p.name, "role": p.user["role"] if p.user else "admin",
            "accounts": platform_of(request).accounts.any()}


@router.post("/api/me/token", tags=["platform"])
def new_token(request: Request):
    """A new API token of this account (the previous one stops working): ``{token}``, shown once."""
    p = principal_of(request)
    if p.user is None:
        raise HTTPException(409, "only accounts have API tokens: log in with an account first")
    return {"token": platform_of(request).accounts.new_api_token(p.user["id"])}


class PasswordChange(BaseModel):
    """One's own new password, with the current one."""

    current: str = Field(..., max_length=1000)
    new: str = Field(..., max_length=1000, description="8 characters or more")


def _this_session(request: Request) -> str | None:
    """The session secret this request's cookie carries (None for a Bearer request)."""
    if principal_of(request).via != "cookie":
        return None
    return cookies_of({"cookie": request.headers.get("cookie", "")}).get(SESSION_COOKIE)


@router.put("/api/me/password", tags=["platform"])
def change_password(body: PasswordChange, request: Request):
    """Change this account's password: ``current`` must be the password now (403 when not; it
    counts as a failed login), ``new`` 8 characters or more (422). Every other login of the account
    ends; this one stays. ``{changed: true, sessions_ended: N}``."""
    p = principal_of(request)
    if p.user is None:
        raise HTTPException(409, "only accounts have passwords: log in with an account first (the server's --token "
                                 "and a server without accounts have none)")
    pf = platform_of(request)
    client = client_of(request)
    pf.guards.check_login_rate(client)
    if not pf.accounts.verify_password(p.user["id"], body.current):
        pf.guards.login_failed(client)
        raise HTTPException(403, "the current password is wrong: type the one you log in with now (forgotten? an "
                                 "admin sets a new one with 'hnerf users password NAME')")
    try:
        pf.accounts.set_password(p.user["id"], body.new)
    except AccountError as e:
        raise HTTPException(422, str(e)) from None
    return {"changed": True, "sessions_ended": pf.accounts.end_sessions(p.user["id"], keep=_this_session(request))}


class NewAccount(BaseModel):
    """An account an admin creates."""

    name: str = Field(..., max_length=64)
    password: str = Field(..., max_length=1000)
    role: str = Field("editor", description="admin, editor or viewer")


class AccountChange(BaseModel):
    """What an admin changes of an account: its role, and / or a new password (its logins end)."""

    role: str | None = Field(None, max_length=20, description="admin, editor or viewer")
    password: str | None = Field(None, max_length=1000, description="a new password, 8 characters or more")


@router.get("/api/users", tags=["platform"])
def users(request: Request):
    """The accounts (admins only): ``[{id, name, role, created}]``."""
    return [public_user(u) for u in platform_of(request).accounts.users()]


@router.post("/api/users", tags=["platform"])
def add_user(body: NewAccount, request: Request):
    """Create an account (admins only); 422 for a taken name, a short password, an unknown role."""
    try:
        return public_user(platform_of(request).accounts.add(body.name, body.password, body.role))
    except AccountError as e:
        raise HTTPException(422, str(e)) from None


def _account_or_404(request: Request, uid: str) -> dict:
    user = platform_of(request).accounts.get(uid)
    if user is None:
        raise HTTPException(404, f"no account with id {html.escape(uid[:64])!r}: list them with GET /api/users")
    return user


@router.put("/api/users/{uid}", tags=["platform"])
def change_user(uid: str, body: AccountChange, request: Request):
    """Change an account's role and / or set its password (admins only; a new password ends its
    logins but the caller's own). 409 for demoting the last admin, 422 for a bad role or password."""
    user = _account_or_404(request, uid)
    acc = platform_of(request).accounts
    if body.role is None and body.password is None:
        raise HTTPException(422, "give the account's new 'role' (admin, editor or viewer) or 'password'")
    try:
        if body.password is not None:
            check_new_password(body.password)  # before the role changes: all of it or nothing
        if body.role is not None:
            acc.set_role(uid, body.role)
        if body.password is not None:
            acc.set_password(uid, body.password)
            me = principal_of(request).user
            acc.end_sessions(uid, keep=_this_session(request) if me and me["id"] == uid else None)
    except AccountConflict as e:
        raise HTTPException(409, str(e)) from None
    except AccountError as e:
        raise HTTPException(422, str(e)) from None
    return public_user(acc.get(user["id"]))


@router.delete("/api/users/{uid}", tags=["platform"])
def delete_user(uid: str, request: Request):
    """Delete an account with its logins, API token and project roles (admins only): its cookie and
    token stop working at the next request. 409 for the last admin, and for the only owner of a
    project (the sentence says how many and what to do)."""
    user = _account_or_404(request, uid)
    try:
        platform_of(request).accounts.remove(uid)
    except AccountConflict as e:
        raise HTTPException(409, str(e)) from None
    return {"deleted": uid, "name": user["name"]}


class Member(BaseModel):
    """A role on a project: ``role`` owner, editor or viewer; null takes the account's role away."""

    name: str = Field(..., max_length=64)
    role: str | None = None


@router.get("/api/projects/{pid}/members", tags=["projects"])
def members(pid: str, request: Request):
    """The accounts with a role on the project, and the caller's own role (``you``)."""
    project_or_404(request, pid)
    return {"members": platform_of(request).accounts.members(pid), "you": project_role(request, pid)}


@router.put("/api/projects/{pid}/members", tags=["projects"])
def set_member(pid: str, body: Member, request: Request):
    """Give an account a role on the project (owners only); the last owner cannot be removed."""
    project_or_404(request, pid)
    acc = platform_of(request).accounts
    user = acc.by_name(body.name)
    if user is None:
        raise HTTPException(404, f"no account {html.escape(body.name[:64])!r}: an admin creates accounts "
                                 "(hnerf users add NAME)")
    owners = [m for m in acc.members(pid) if m["role"] == "owner"]
    if [m["id"] for m in owners] == [user["id"]] and body.role != "owner":
        raise HTTPException(409, "this is the project's only owner: make another account owner first")
    try:
        acc.set_member(pid, user["id"], body.role)
    except AccountError as e:
        raise HTTPException(422, str(e)) from None
    return members(pid, request)
