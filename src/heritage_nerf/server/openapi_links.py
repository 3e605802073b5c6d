"""OpenAPI links in the app's schema: how an answer's ids feed the next requests (a project's id
into its uploads, jobs and annotations; an upload's id into its thumbnail; a job's id into its
state, cancel / pause / resume; an artifact's id into its download). Clients and property-based
testers (schemathesis's stateful phase) follow them to chain project -> upload -> job -> artifact.
"""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

# (source path, method, answer field as a JSON pointer, parameter name, targets (path, method))
LINKS = [
    ("/api/projects", "post", "/id", "pid", [
        ("/api/projects/{pid}", "get"), ("/api/projects/{pid}", "put"), ("/api/projects/{pid}/uploads", "post"),
        ("/api/projects/{pid}/uploads", "get"), ("/api/projects/{pid}/jobs", "post"),
        ("/api/projects/{pid}/jobs", "get"), ("/api/projects/{pid}/annotations", "post"),
        ("/api/projects/{pid}/annotations", "get"), ("/api/projects/{pid}/scene", "get"),
        ("/api/projects/{pid}/views", "get"), ("/api/projects/{pid}/export", "get"),
        ("/api/projects/{pid}", "delete")]),
    ("/api/projects/{pid}/uploads", "post", "/files/0/id", "uid", [
        ("/api/projects/{pid}/uploads/{uid}/thumbnail", "get")]),
    ("/api/projects/{pid}/jobs", "post", "/id", "jid", [
        ("/api/jobs/{jid}", "get"), ("/api/jobs/{jid}/cancel", "post"), ("/api/jobs/{jid}/pause", "post"),
        ("/api/jobs/{jid}/resume", "post")]),
    ("/api/jobs/{jid}", "get", "/artifact_ids/metrics", "aid", [("/api/artifacts/{aid}", "get")]),
    ("/api/projects/{pid}/annotations", "post", "/id", "aid", [
        ("/api/projects/{pid}/annotations/{aid}", "put"), ("/api/projects/{pid}/annotations/{aid}", "delete")]),
]


def add_links(app: FastAPI) -> None:
    """Make ``app.openapi()`` return the schema with :data:`LINKS` on the 200 answers (the links
    whose operations the app does not have are left out)."""

    def openapi():
        if app.openapi_schema:
            return app.openapi_schema
        schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
        paths = schema.get("paths", {})
        for src, method, pointer, param, targets in LINKS:
            answer = paths.get(src, {}).get(method, {}).get("responses", {}).get("200")
            if answer is None:
                continue
            links = answer.setdefault("links", {})
            for path, m in targets:
                op = paths.get(path, {}).get(m)
                if op is None or "operationId" not in op:
                    continue
                params = {param: f"$response.body#{pointer}"}
                if "{pid}" in path and param != "pid":  # the project comes with the request that made the id
                    params["pid"] = "$request.path.pid" if "{pid}" in src else "$response.body#/project_id"
                links[f"{op['operationId']}"] = {"operationId": op["operationId"], "parameters": params}
        app.openapi_schema = schema
        return schema

    app.openapi = openapi
