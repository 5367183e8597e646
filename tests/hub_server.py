"""A small Hugging Face Hub-compatible HTTP server on loopback, for the Hub round-trip tests.

It implements the part of the Hub's HTTP API that ``huggingface_hub`` 0.35's client uses to
create a repo, commit files (every file in "regular" mode, base64 in the NDJSON commit, so
no LFS or Xet is involved), read repo info and file trees, and download files
(``/{repo}/resolve/{revision}/{path}`` with the headers ``hf_hub_download`` reads), with the
Hub's error headers (``X-Error-Code``) for missing repos, revisions and files. Anything else
gets a 501 whose body and log line name the request, so a client change shows up as a
clear failure.

Repos live in a temporary folder: file contents are stored by SHA-256 under ``blobs/``, and
each commit is a snapshot ``{path: sha256}`` kept in memory. ``HubServer.commits`` records
every commit (repo, message, files added and deleted) and ``HubServer.requests`` every
request, so tests can assert which files went up and what was downloaded.

``hub_env`` (per test) and ``module_hub_env`` (per module) are pytest fixtures that start a
server and point ``huggingface_hub`` at it, in this process and in subprocesses (see
``loopback_hub`` and ``HubServer.env``). Import them into a test module
(``from hub_server import hub_env``).
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import json
import logging
import os
import re
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, quote, unquote, urlsplit

import pytest
import yaml

logger = logging.getLogger(__name__)

USER = "testuser"
TOKEN = "hf_loopback_dummy_token"
REPO_TYPES = ("model", "dataset", "space")
# /api/{type}s/{namespace}/{name}[/{action}/{rest}]
API_REPO = re.compile(
    r"^/api/(models|datasets|spaces)/([^/]+/[^/]+?)(?:/(revision|preupload|commit|tree|paths-info)(?:/(.*))?)?$"
)
# /[datasets/|spaces/]{namespace}/{name}/resolve/{revision}/{path}
RESOLVE = re.compile(r"^/(?:(datasets|spaces)/)?([^/]+/[^/]+)/resolve/([^/]+)/(.+)$")


def git_blob_sha1(data: bytes) -> str:
    """The git object id of a blob, which the Hub reports as a regular file's oid and ETag."""
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


@dataclass
class Commit:
    oid: str
    message: str
    files: dict[str, str]  # path -> sha256 of the content
    added: list[str]
    deleted: list[str]
    date: str


@dataclass
class Repo:
    repo_id: str
    repo_type: str
    private: bool
    commits: list[Commit] = field(default_factory=list)

    def resolve(self, revision: str) -> Commit | None:
        if revision in ("main", "refs/heads/main"):
            return self.commits[-1]
        return next((c for c in self.commits if c.oid == revision), None)


class HubServer:
    """The server and its state; ``start()`` serves on 127.0.0.1 at a free port in a thread."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        (self.root / "blobs").mkdir(parents=True, exist_ok=True)
        self.repos: dict[tuple[str, str], Repo] = {}
        self.commits: list[dict] = []  # every commit: repo_id, repo_type, message, added, deleted
        self.requests: list[tuple[str, str]] = []  # (method, path without the query)
        self.unknown: list[str] = []  # requests answered 501
        self.lock = threading.RLock()
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ lifecycle
    @property
    def url(self) -> str:
        assert self._httpd is not None, "server not started"
        host, port = self._httpd.server_address[:2]
        return f"http://{host}:{port}"

    def start(self) -> HubServer:
        handler = type("BoundHubHandler", (HubHandler,), {"hub": self})
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, name="hub-server", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._httpd = None

    def __enter__(self) -> HubServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def env(self, hf_home: Path) -> dict[str, str]:
        """Environment for a client process: this endpoint, a dummy token, a cache under
        ``hf_home``, online mode, and a dead proxy for https so that nothing can reach the
        internet (loopback is exempted with NO_PROXY)."""
        return {
            "HF_ENDPOINT": self.url,
            "HF_TOKEN": TOKEN,
            "HF_HOME": str(hf_home),
            "HF_HUB_CACHE": str(Path(hf_home) / "hub"),
            "HF_HUB_OFFLINE": "0",
            "HF_HUB_DISABLE_TELEMETRY": "1",
            "HF_HUB_DISABLE_XET": "1",
            "HTTPS_PROXY": "http://127.0.0.1:9",
            "HTTP_PROXY": "http://127.0.0.1:9",
            "NO_PROXY": "127.0.0.1,localhost",
            "https_proxy": "http://127.0.0.1:9",
            "http_proxy": "http://127.0.0.1:9",
            "no_proxy": "127.0.0.1,localhost",
            # Requests hard-wired to https://huggingface.co come here too (see its docstring).
            "PYTHONPATH": os.pathsep.join(
                [str(Path(__file__).with_name("hub_redirect")), *filter(None, [os.environ.get("PYTHONPATH")])]
            ),
        }

    # ------------------------------------------------------------------ storage
    def read_blob(self, sha256: str) -> bytes:
        return (self.root / "blobs" / sha256).read_bytes()

    def write_blob(self, data: bytes) -> str:
        sha256 = hashlib.sha256(data).hexdigest()
        path = self.root / "blobs" / sha256
        if not path.exists():
            path.write_bytes(data)
        return sha256

    def files(self, repo_id: str, revision: str = "main", repo_type: str = "model") -> dict[str, bytes]:
        """The files of a repo at a revision, for assertions."""
        with self.lock:
            commit = self.repos[(repo_type, repo_id)].resolve(revision)
            return {path: self.read_blob(sha) for path, sha in commit.files.items()}

    def uploaded(self, repo_id: str, repo_type: str = "model") -> list[list[str]]:
        """The files added by each commit to a repo, in order."""
        return [c["added"] for c in self.commits if c["repo_id"] == repo_id and c["repo_type"] == repo_type]

    def downloaded(self, repo_id: str) -> set[str]:
        """The files fetched with GET .../resolve/... from a repo."""
        out = set()
        for method, path in self.requests:
            match = RESOLVE.match(path)
            if method == "GET" and match and match.group(2) == repo_id:
                out.add(unquote(match.group(4)))
        return out

    def create_repo(self, repo_id: str, repo_type: str = "model", private: bool = False) -> tuple[Repo, bool]:
        with self.lock:
            key = (repo_type, repo_id)
            if key in self.repos:
                return self.repos[key], False
            repo = Repo(repo_id, repo_type, private)
            # The Hub starts a repo with one commit (it adds .gitattributes; this one is empty).
            repo.commits.append(self._new_commit(repo, "initial commit", {}, [], []))
            self.repos[key] = repo
            return repo, True

    def _new_commit(self, repo: Repo, message: str, files: dict, added: list, deleted: list) -> Commit:
        parent = repo.commits[-1].oid if repo.commits else ""
        digest = hashlib.sha1(
            json.dumps([repo.repo_id, parent, message, sorted(files.items()), time.time_ns()]).encode()
        ).hexdigest()
        date = time.strftime("%Y-%m-%dT%H:%M:%S.000Z", time.gmtime())
        return Commit(digest, message, dict(files), list(added), list(deleted), date)

    def commit(self, repo: Repo, message: str, ops: list[dict]) -> Commit:
        with self.lock:
            files = dict(repo.commits[-1].files)
            added, deleted = [], []
            for op in ops:
                key, value = op["key"], op["value"]
                path = value["path"]
                if key == "file":
                    if value.get("encoding", "base64") != "base64":
                        raise ValueError(f"unsupported encoding {value.get('encoding')!r}")
                    files[path] = self.write_blob(base64.b64decode(value["content"]))
                    added.append(path)
                elif key == "deletedFile":
                    if path not in files:
                        raise KeyError(path)
                    del files[path]
                    deleted.append(path)
                elif key == "deletedFolder":
                    prefix = path.rstrip("/") + "/"
                    for p in [p for p in files if p.startswith(prefix)]:
                        del files[p]
                        deleted.append(p)
                else:  # lfsFile would need the LFS batch API, which this server does not offer
                    raise NotImplementedError(f"commit operation {key!r}")
            commit = self._new_commit(repo, message, files, added, deleted)
            repo.commits.append(commit)
            self.commits.append(
                {
                    "repo_id": repo.repo_id,
                    "repo_type": repo.repo_type,
                    "oid": commit.oid,
                    "message": message,
                    "added": added,
                    "deleted": deleted,
                }
            )
            return commit


class HubError(Exception):
    def __init__(self, status: int, message: str, code: str | None = None, headers: dict | None = None):
        super().__init__(message)
        self.status, self.message, self.code, self.headers = status, message, code, headers or {}


class HubHandler(BaseHTTPRequestHandler):
    hub: HubServer
    protocol_version = "HTTP/1.1"
    server_version = "LoopbackHub/0.1"

    def log_message(self, format, *args) -> None:  # noqa: A002 (BaseHTTPRequestHandler's name)
        logger.debug("hub %s", format % args)

    # ------------------------------------------------------------------ plumbing
    def _body(self) -> bytes:
        if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
            chunks = []
            while True:
                size = int(self.rfile.readline().split(b";")[0].strip(), 16)
                if size == 0:
                    self.rfile.readline()
                    return b"".join(chunks)
                chunks.append(self.rfile.read(size))
                self.rfile.readline()
        length = int(self.headers.get("Content-Length") or 0)
        return self.rfile.read(length) if length else b""

    def _send(
        self, status: int, body: bytes = b"", headers: dict | None = None, content_type="application/json"
    ):
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD" and body:
            self.wfile.write(body)

    def _json(self, status: int, payload, headers: dict | None = None) -> None:
        self._send(status, json.dumps(payload).encode(), headers)

    def _dispatch(self) -> None:
        split = urlsplit(self.path)
        path, query = split.path, parse_qs(split.query)
        body = self._body() if self.command in ("POST", "PUT") else b""
        with self.hub.lock:
            self.hub.requests.append((self.command, path))
        try:
            self._route(path, query, body)
        except HubError as e:
            headers = dict(e.headers)
            if e.code:
                headers["X-Error-Code"] = e.code
            headers["X-Error-Message"] = e.message
            self._json(e.status, {"error": e.message}, headers)
        except Exception as e:  # a bug in the server: report it to the client, do not hang
            logger.exception("hub server error on %s %s", self.command, self.path)
            self._json(500, {"error": f"loopback hub: {type(e).__name__}: {e}"})

    do_GET = do_HEAD = do_POST = do_PUT = do_DELETE = _dispatch

    def _unknown(self) -> None:
        message = f"loopback hub does not implement {self.command} {self.path}"
        with self.hub.lock:
            self.hub.unknown.append(f"{self.command} {self.path}")
        logger.error(message)
        raise HubError(501, message, "NotImplemented")

    def _auth(self) -> None:
        if not self.headers.get("Authorization", "").startswith("Bearer "):
            raise HubError(401, "Invalid credentials in Authorization header")

    def _repo(self, repo_type: str, repo_id: str) -> Repo:
        repo = self.hub.repos.get((repo_type, repo_id))
        if repo is None:
            raise HubError(404, "Repository not found", "RepoNotFound")
        return repo

    def _commit(self, repo: Repo, revision: str) -> Commit:
        commit = repo.resolve(unquote(revision))
        if commit is None:
            raise HubError(404, f"Invalid rev id: {unquote(revision)}", "RevisionNotFound")
        return commit

    def _repo_url(self, repo: Repo) -> str:
        prefix = "" if repo.repo_type == "model" else f"{repo.repo_type}s/"
        return f"{self.hub.url}/{prefix}{repo.repo_id}"

    # ------------------------------------------------------------------ routes
    def _route(self, path: str, query: dict, body: bytes) -> None:
        method = self.command
        if method == "POST" and path == "/api/repos/create":
            return self._create_repo(json.loads(body or b"{}"))
        if method == "POST" and path == "/api/validate-yaml":
            return self._validate_yaml(json.loads(body or b"{}"))
        if method == "GET" and path == "/api/agent-harnesses":
            # huggingface_hub 1.x fetches this registry for its user agent; an empty one detects none.
            return self._json(200, {"standardEnvVars": [], "harnesses": {}})
        if method == "GET" and path == "/api/whoami-v2":
            self._auth()
            return self._json(
                200, {"type": "user", "name": USER, "orgs": [], "auth": {"type": "access_token"}}
            )
        match = API_REPO.match(path)
        if match:
            repo_type, repo_id, action, rest = (
                match.group(1)[:-1],
                match.group(2),
                match.group(3),
                match.group(4),
            )
            repo = self._repo(repo_type, repo_id)
            if method == "GET" and action is None:
                return self._info(repo, repo.commits[-1])
            if method == "GET" and action == "revision" and rest:
                return self._info(repo, self._commit(repo, rest))
            if method == "POST" and action == "preupload" and rest:
                self._auth()
                return self._preupload(repo, self._commit(repo, rest), json.loads(body))
            if method == "POST" and action == "commit" and rest:
                self._auth()
                return self._commit_endpoint(repo, rest, body, query)
            if method == "GET" and action == "tree" and rest:
                revision, _, sub = rest.partition("/")
                recursive = query.get("recursive", ["False"])[0].lower() == "true"
                return self._tree(self._commit(repo, revision), unquote(sub), recursive)
            if method == "POST" and action == "paths-info" and rest:
                form = parse_qs(body.decode())
                return self._paths_info(self._commit(repo, rest), form.get("paths", []))
            return self._unknown()
        match = RESOLVE.match(path)
        if match and method in ("GET", "HEAD"):
            repo_type = match.group(1)[:-1] if match.group(1) else "model"
            return self._resolve(
                self._repo(repo_type, match.group(2)), match.group(3), unquote(match.group(4))
            )
        return self._unknown()

    def _create_repo(self, payload: dict) -> None:
        self._auth()
        name, org = payload.get("name"), payload.get("organization") or USER
        repo_type = payload.get("type") or "model"
        if not name or repo_type not in REPO_TYPES:
            raise HubError(400, f"bad create request {payload}")
        repo, created = self.hub.create_repo(f"{org}/{name}", repo_type, bool(payload.get("private")))
        url = self._repo_url(repo)
        if not created:  # the Hub answers 409 with the url; exist_ok=True accepts it
            return self._json(409, {"error": "You already created this model repo", "url": url})
        return self._json(200, {"url": url, "name": repo.repo_id, "id": repo.repo_id})

    def _validate_yaml(self, payload: dict) -> None:
        content = payload.get("content", "")
        if content.startswith("---"):
            front = content.split("---", 2)
            if len(front) < 3:
                return self._json(400, {"error": "unterminated YAML front matter"})
            try:
                meta = yaml.safe_load(front[1])
            except yaml.YAMLError as e:
                return self._json(400, {"error": f"invalid YAML: {e}"})
            if meta is not None and not isinstance(meta, dict):
                return self._json(400, {"error": "YAML front matter must be a mapping"})
        return self._json(200, {"errors": [], "warnings": []})

    def _info(self, repo: Repo, commit: Commit) -> None:
        siblings = [{"rfilename": p} for p in sorted(commit.files)]
        self._json(
            200,
            {
                "_id": repo.repo_id,
                "id": repo.repo_id,
                "author": repo.repo_id.split("/")[0],
                "sha": commit.oid,
                "lastModified": commit.date,
                "private": repo.private,
                "disabled": False,
                "gated": False,
                "tags": [],
                "siblings": siblings,
                "xetEnabled": False,
            },
        )

    def _preupload(self, repo: Repo, commit: Commit, payload: dict) -> None:
        out = []
        for f in payload.get("files", []):
            sha = commit.files.get(f["path"])
            out.append(
                {
                    "path": f["path"],
                    "uploadMode": "regular",
                    "shouldIgnore": False,
                    "oid": git_blob_sha1(self.hub.read_blob(sha)) if sha else None,
                }
            )
        self._json(200, {"files": out, "commitOid": commit.oid})

    def _commit_endpoint(self, repo: Repo, revision: str, body: bytes, query: dict) -> None:
        if query.get("create_pr"):
            raise HubError(400, "pull requests are not supported by the loopback hub")
        if unquote(revision) not in ("main", "refs/heads/main"):
            raise HubError(400, f"commits to branch {unquote(revision)!r} are not supported (only main)")
        lines = [json.loads(line) for line in body.splitlines() if line.strip()]
        if not lines or lines[0].get("key") != "header":
            raise HubError(400, "commit payload must start with a header line")
        header = lines[0]["value"]
        parent = header.get("parentCommit")
        if parent and parent != repo.commits[-1].oid:
            raise HubError(412, "A commit has happened since. Please refresh and try again.")
        try:
            commit = self.hub.commit(repo, header.get("summary", ""), lines[1:])
        except KeyError as e:
            raise HubError(404, f"A file with this name doesn't exist: {e}", "EntryNotFound") from e
        except NotImplementedError as e:
            self.hub.unknown.append(f"commit operation in {self.path}: {e}")
            raise HubError(501, f"loopback hub does not implement {e}", "NotImplemented") from e
        url = f"{self._repo_url(repo)}/commit/{commit.oid}"
        self._json(200, {"success": True, "commitOid": commit.oid, "commitUrl": url, "pullRequestUrl": None})

    def _entry(self, path: str, sha: str) -> dict:
        data = self.hub.read_blob(sha)
        return {"type": "file", "path": path, "size": len(data), "oid": git_blob_sha1(data)}

    def _tree(self, commit: Commit, sub: str, recursive: bool) -> None:
        prefix = sub.strip("/") + "/" if sub.strip("/") else ""
        if prefix and not any(p.startswith(prefix) for p in commit.files):
            raise HubError(404, f"{sub} does not exist", "EntryNotFound")
        entries, folders = [], set()
        for path, sha in sorted(commit.files.items()):
            if not path.startswith(prefix):
                continue
            parts = path[len(prefix) :].split("/")
            for depth in range(1, len(parts)):
                folder = prefix + "/".join(parts[:depth])
                if (recursive or depth == 1) and folder not in folders:
                    folders.add(folder)
                    entries.append(
                        {
                            "type": "directory",
                            "path": folder,
                            "oid": hashlib.sha1(folder.encode()).hexdigest(),
                        }
                    )
            if recursive or len(parts) == 1:
                entries.append(self._entry(path, sha))
        self._json(200, entries)

    def _paths_info(self, commit: Commit, paths: list[str]) -> None:
        out = []
        for path in paths:
            if path in commit.files:
                out.append(self._entry(path, commit.files[path]))
            elif any(p.startswith(path.rstrip("/") + "/") for p in commit.files):
                out.append(
                    {"type": "directory", "path": path, "oid": hashlib.sha1(path.encode()).hexdigest()}
                )
        self._json(200, out)

    def _resolve(self, repo: Repo, revision: str, path: str) -> None:
        commit = self._commit(repo, revision)
        sha = commit.files.get(path)
        if sha is None:
            raise HubError(404, "Entry not found", "EntryNotFound", {"X-Repo-Commit": commit.oid})
        data = self.hub.read_blob(sha)
        etag = git_blob_sha1(data)
        headers = {"X-Repo-Commit": commit.oid, "ETag": f'"{etag}"', "Accept-Ranges": "bytes"}
        status = 200
        byte_range = self.headers.get("Range")
        if byte_range and self.command == "GET":  # resumed downloads ask for "bytes=N-"
            start = int(byte_range.removeprefix("bytes=").split("-")[0])
            headers["Content-Range"] = f"bytes {start}-{len(data) - 1}/{len(data)}"
            data, status = data[start:], 206
        self._send(status, data, headers, content_type="application/octet-stream")


def resolve_url(endpoint: str, repo_id: str, path: str, revision: str = "main") -> str:
    return f"{endpoint}/{repo_id}/resolve/{quote(revision, safe='')}/{quote(path)}"


@contextlib.contextmanager
def loopback_hub(tmp_path_factory: pytest.TempPathFactory):
    """Start a loopback Hub and point this process's ``huggingface_hub`` and environment at
    it (subprocesses inherit ``os.environ``); undo it all on exit. Yields the ``HubServer``
    and, on exit, fails on any request the server did not implement."""
    import huggingface_hub.constants as constants
    import huggingface_hub.file_download as file_download
    import huggingface_hub.utils as hub_utils

    # Drop the HTTP sessions built so far: reset_sessions (huggingface_hub 0.x, requests) or
    # close_session (1.x, httpx), whichever this version has.
    reset_sessions = getattr(hub_utils, "reset_sessions", None) or hub_utils.close_session

    server = HubServer(tmp_path_factory.mktemp("hub_repos")).start()
    hf_home = tmp_path_factory.mktemp("hf_home")
    with pytest.MonkeyPatch.context() as mp:
        for key, value in server.env(hf_home).items():
            mp.setenv(key, value)
        # huggingface_hub read the environment at import time: patch what HF_ENDPOINT and the
        # other variables would have set. Passing ``endpoint=`` alone is not enough in 0.35:
        # CommitInfo parses the commit URL against constants.ENDPOINT, so upload_folder fails.
        template = server.url + "/{repo_id}/resolve/{revision}/{filename}"
        mp.setattr(constants, "ENDPOINT", server.url)
        mp.setattr(constants, "HUGGINGFACE_CO_URL_TEMPLATE", template)
        if hasattr(file_download, "HUGGINGFACE_CO_URL_TEMPLATE"):  # a module-level copy in 0.x
            mp.setattr(file_download, "HUGGINGFACE_CO_URL_TEMPLATE", template)
        mp.setattr(constants, "HF_HUB_OFFLINE", False)
        mp.setattr(constants, "HF_HOME", str(hf_home))
        mp.setattr(constants, "HF_HUB_CACHE", str(hf_home / "hub"))
        mp.setattr(constants, "HUGGINGFACE_HUB_CACHE", str(hf_home / "hub"))
        reset_sessions()  # sessions built in offline mode would refuse every request
        try:
            yield server
        finally:
            server.stop()
    reset_sessions()
    assert not server.unknown, f"requests the loopback hub does not implement: {server.unknown}"


@pytest.fixture
def hub_env(tmp_path_factory):
    """A loopback Hub for one test (see ``loopback_hub``)."""
    with loopback_hub(tmp_path_factory) as server:
        yield server


@pytest.fixture(scope="module")
def module_hub_env(tmp_path_factory):
    """A loopback Hub shared by the tests of a module (see ``loopback_hub``)."""
    with loopback_hub(tmp_path_factory) as server:
        yield server
