"""Who may do what (issue 30): the principal of a request and the access level of every route.

A request's principal is found once, by the guard in server/auth.py, and kept in its scope:

- ``open``: a server with neither ``--token`` nor an account (a loopback single-user machine, as
  before accounts existed): every route, as if an admin.
- ``token``: the server's ``--token`` (``Authorization: Bearer`` or its login cookie): an admin,
  for scripts.
- ``account``: a login session cookie or an account's API token (Bearer); its account role
  (admin / editor / viewer) and its role on each project (owner / editor / viewer) decide.
- ``anonymous``: nothing of the above on a server with a token or an account: only the public
  routes of *published* projects.

Every route has one level in :data:`POLICY` (a route missing there is admin-only, and a test fails):

========  ====================================================================================
anyone    no check (login, logout, first-run setup)
public    anonymous callers when the project is published; accounts with a role on it
photos    as public, but for anonymous callers only when it was published with its photos
signed    any principal but anonymous
create    admin or account role editor (creating projects)
admin     admin only (accounts)
read      any role on the project (viewer, editor, owner)
measure   any role on the project: a viewer may measure
edit      project editor or owner
own       project owner (deleting it, giving roles)
========  ====================================================================================

A project the principal has no role on answers 404 as if it did not exist (ids are not to be
probed); a role too small answers 403 with a sentence saying what is needed.
"""

from __future__ import annotations

from dataclasses import dataclass

from fastapi import HTTPException, WebSocketException
from starlette.requests import HTTPConnection

from heritage_nerf.server.deps import platform_of

SCOPE_KEY = "hnerf.principal"
LEVELS = ("anyone", "public", "photos", "signed", "create", "admin", "read", "measure", "edit", "own")
PROJECT_LEVELS = {"read": 0, "measure": 0, "edit": 1, "own": 2}
"""The project levels and the least project role rank they need (viewer 0, editor 1, owner 2)."""
RANK = {"viewer": 0, "editor": 1, "owner": 2}

POLICY: dict[tuple[str, str], str] = {
    # platform
    # "/": the guard sends anonymous browsers to /login
    ("GET", "/"): "signed", ("GET", "/login"): "anyone",
    ("POST", "/api/login"): "anyone",
    ("POST", "/api/logout"): "anyone", ("POST", "/api/setup"): "anyone", ("GET", "/api/health"): "signed",
    ("GET", "/api/me"): "signed", ("POST", "/api/me/token"): "signed",
    ("PUT", "/api/me/password"): "signed",  # the route itself refuses principals without an account (409)
    ("GET", "/api/users"): "admin", ("POST", "/api/users"): "admin",
    ("PUT", "/api/users/{uid}"): "admin", ("DELETE", "/api/users/{uid}"): "admin",
    # projects, uploads, annotations, asset
    ("POST", "/api/projects"): "create", ("GET", "/api/projects"): "signed",
    ("GET", "/api/projects/{pid}"): "read", ("PUT", "/api/projects/{pid}"): "edit",
    ("DELETE", "/api/projects/{pid}"): "own",
    ("GET", "/api/projects/{pid}/members"): "read", ("PUT", "/api/projects/{pid}/members"): "own",
    ("POST", "/api/projects/{pid}/uploads"): "edit", ("GET", "/api/projects/{pid}/uploads"): "read",
    ("GET", "/api/projects/{pid}/uploads/{uid}/thumbnail"): "read", ("GET", "/api/projects/{pid}/scene"): "read",
    ("POST", "/api/projects/{pid}/annotations"): "edit", ("GET", "/api/projects/{pid}/annotations"): "read",
    ("PUT", "/api/projects/{pid}/annotations/{aid}"): "edit",
    ("DELETE", "/api/projects/{pid}/annotations/{aid}"): "edit",
    ("GET", "/api/projects/{pid}/asset/{name}"): "read", ("GET", "/api/projects/{pid}/export"): "read",
    ("GET", "/api/projects/{pid}/views"): "photos", ("GET", "/api/projects/{pid}/views/{index}/photo"): "photos",
    # jobs
    ("POST", "/api/projects/{pid}/jobs"): "edit", ("GET", "/api/projects/{pid}/jobs"): "read",
    ("GET", "/api/jobs/{jid}"): "read", ("POST", "/api/jobs/{jid}/cancel"): "edit",
    ("POST", "/api/jobs/{jid}/pause"): "edit", ("POST", "/api/jobs/{jid}/resume"): "edit",
    ("GET", "/api/artifacts/{aid}"): "read", ("WS", "/api/jobs/{jid}/events"): "read",
    ("GET", "/api/jobs/{jid}/evaluation/{index}"): "read",
    # measurements and scale
    ("POST", "/api/projects/{pid}/measurements"): "measure", ("GET", "/api/projects/{pid}/measurements"): "read",
    ("DELETE", "/api/projects/{pid}/measurements/{mid}"): "edit", ("GET", "/api/projects/{pid}/scale"): "read",
    ("GET", "/api/projects/{pid}/weak-regions"): "read",
    ("POST", "/api/projects/{pid}/scale"): "edit", ("DELETE", "/api/projects/{pid}/scale"): "edit",
    # publishing
    ("GET", "/api/licences"): "signed", ("GET", "/api/projects/{pid}/publication"): "read",
    ("PUT", "/api/projects/{pid}/publication"): "edit", ("POST", "/api/projects/{pid}/publish"): "edit",
    ("DELETE", "/api/projects/{pid}/publish"): "edit",
    ("GET", "/api/projects/{pid}/tours"): "read", ("POST", "/api/projects/{pid}/tours"): "edit",
    ("PUT", "/api/projects/{pid}/tours/{tid}"): "edit", ("DELETE", "/api/projects/{pid}/tours/{tid}"): "edit",
    ("GET", "/api/projects/{pid}/archive.zip"): "read",
    ("GET", "/api/projects/{pid}/paradata.json"): "public", ("GET", "/api/projects/{pid}/metadata.jsonld"): "public",
    ("GET", "/api/projects/{pid}/iiif/manifest.json"): "public", ("GET", "/api/projects/{pid}/model.glb"): "public",
    ("GET", "/oembed"): "anyone",  # the route itself answers 404 for a project the caller may not see
    ("GET", "/embed/{pid}/"): "public", ("GET", "/embed/{pid}/app/{name}"): "public",
    ("GET", "/embed/{pid}/asset/{name}"): "public", ("GET", "/p/{pid}"): "public",
}


@dataclass(frozen=True)
class Principal:
    """Who sent a request (see the module docstring)."""

    kind: str
    """``open``, ``token``, ``account`` or ``anonymous``."""
    user: dict | None = None
    """The account (``kind == "account"``)."""
    via: str = ""
    """``bearer`` or ``cookie`` (cookie-carried credentials need the same-origin check on writes)."""

    @property
    def admin(self) -> bool:
        return self.kind in ("open", "token") or (self.user is not None and self.user["role"] == "admin")

    @property
    def anonymous(self) -> bool:
        return self.kind == "anonymous"

    @property
    def name(self) -> str:
        return self.user["name"] if self.user else self.kind


def principal_of(conn: HTTPConnection) -> Principal:
    """The principal the guard found for this request (anonymous when there is none)."""
    return conn.scope.get(SCOPE_KEY) or Principal("anonymous")


def no_project(pid: str) -> HTTPException:
    """The 404 of a project that does not exist -- also of one the caller may not see."""
    return HTTPException(404, f"no project {pid!r}: create one with POST /api/projects (list them with "
                              "GET /api/projects)")


def is_published(conn: HTTPConnection, pid: str, photos: bool = False) -> bool:
    """Whether project ``pid`` is published now (read on every request: unpublishing is immediate);
    ``photos``: published with its photos (the licence form's choice)."""
    pub = platform_of(conn).store.publication(pid)
    return bool(pub and pub.get("published") and pub.get("licence") and (pub.get("photos") or not photos))


def project_role(conn: HTTPConnection, pid: str) -> str | None:
    """The principal's role on project ``pid``: ``owner`` for admins, None for no role."""
    p = principal_of(conn)
    if p.admin:
        return "owner"
    if p.user is None:
        return None
    return platform_of(conn).accounts.member_role(pid, p.user["id"])


def can_see_public(conn: HTTPConnection, pid: str, photos: bool = False) -> bool:
    """Whether the caller may see the public documents of ``pid`` (published, or a role on it);
    ``photos``: its photos (published with them, or a role on it)."""
    return is_published(conn, pid, photos) or project_role(conn, pid) is not None


def visible_projects(conn: HTTPConnection, projects: list[dict]) -> list[dict]:
    """``projects`` filtered to those the caller has a role on (all of them for an admin), each
    with the caller's role on it as ``you`` (so that the app shows only what the caller may do)."""
    p = principal_of(conn)
    if p.admin:
        return [{**x, "you": "owner"} for x in projects]
    mine = platform_of(conn).accounts.roles_of(p.user["id"]) if p.user else {}
    return [{**x, "you": mine[x["id"]]} for x in projects if x["id"] in mine]


def _project_of(conn: HTTPConnection) -> str | None:
    """The project a route's path names: its ``pid``, or the project of its job or artifact."""
    params = conn.path_params
    if "pid" in params:
        return params["pid"]
    store = platform_of(conn).store
    if "jid" in params:
        job = store.job(params["jid"])
        return job["project_id"] if job else None
    if "aid" in params:
        art = store.artifact(params["aid"])
        return art["project_id"] if art else None
    return None


def route_level(conn: HTTPConnection) -> str:
    """The :data:`POLICY` level of the route ``conn`` matched (``admin`` when it has none)."""
    route = conn.scope.get("route")
    method = "WS" if conn.scope["type"] == "websocket" else conn.scope.get("method", "GET")
    method = "GET" if method == "HEAD" else method
    return POLICY.get((method, getattr(route, "path", "")), "admin")


def authorize(conn: HTTPConnection) -> None:
    """The dependency every route runs first: raises 401 / 403 / 404 unless the principal may
    call this route (see the module docstring); a WebSocket is closed with 4401 / 4403 / 4404."""
    try:
        _authorize(conn)
    except HTTPException as e:
        if conn.scope["type"] == "websocket":
            raise WebSocketException(4000 + e.status_code, e.detail[:120]) from None
        raise


def _authorize(conn: HTTPConnection) -> None:
    level, p = route_level(conn), principal_of(conn)
    if level == "anyone":
        return
    if level in ("public", "photos"):
        pid = conn.path_params.get("pid", "")
        if platform_of(conn).store.project(pid) is None or not can_see_public(conn, pid, level == "photos"):
            raise no_project(pid)
        return
    if p.anonymous:
        raise HTTPException(401, "log in first (at /login), or send 'Authorization: Bearer TOKEN' with your "
                                 "account's API token or the server's --token")
    if level == "signed":
        return
    if level == "create":
        if not p.admin and p.user["role"] != "editor":
            raise HTTPException(403, f"account {p.name!r} is a viewer: only editors and admins create projects "
                                     "(ask an admin for the editor role)")
        return
    if level == "admin":
        if not p.admin:
            raise HTTPException(403, f"account {p.name!r} is not an admin: only admins manage accounts")
        return
    pid = _project_of(conn)
    if pid is None or platform_of(conn).store.project(pid) is None:
        return  # nothing to protect: the route answers its own 404
    role = project_role(conn, pid)
    if role is None:
        raise no_project(pid)
    need = PROJECT_LEVELS[level]
    if RANK[role] < need:
        wanted = {1: "an editor or the owner", 2: "the owner"}[need]
        doing = "delete it or give roles on it" if need == 2 else "change it"
        raise HTTPException(403, f"account {p.name!r} is a {role} of project {pid}: only {wanted} may {doing}")
