"""The HTTP server of ``swatch app`` (standard library only), bound to the loopback interface.

Routes (``SID``: a workspace, one per browser tab):

* ``GET /`` and ``GET /static/NAME``: the page;
* ``POST /api/workspace``: a new workspace ``{"id": SID}``;
* ``GET /api/s/SID/state``: the photo, the exemplars with their ``swatch info`` reports, the
  job (state, progress, log tail) and the runs;
* ``POST /api/s/SID/upload?kind=photo|exemplar|regions&name=FILE`` (the file as the body);
* ``POST /api/s/SID/exemplars/clear``;
* ``POST /api/s/SID/run`` (JSON: ``method``, ``seed``, ``iterations``, ``size_m``, ``regions``)
  and ``POST /api/s/SID/cancel``;
* ``POST /api/s/SID/export`` (JSON: ``format``): ``{"url": ...}`` of the download;
* ``GET /api/s/SID/file/PATH``: a file of the workspace (``?download=1`` as an attachment).

Safety: only 127.0.0.1 (or another loopback address) is bound; requests whose ``Host`` is not
that address or ``localhost`` are refused (DNS rebinding), as are posts from another origin;
paths are resolved and must stay inside the workspace's folder; uploads above the cap are
refused before they are read.
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import mimetypes
import os
import re
import secrets
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from urllib.parse import parse_qs, unquote, urlsplit

from swatch.errors import SwatchError

DEFAULT_MAX_UPLOAD_MB = 512
METHODS = ("patch", "lookup", "net")
# Exports offered for download (``blend`` needs bpy and is left out).
EXPORT_FORMATS = ("gltf", "mtlx", "usd", "usdz", "unreal", "unity", "hdrp", "blender")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr")
_STATIC = ("index.html", "app.js", "app.css")
_SID = re.compile(r"^[A-Za-z0-9_-]{8,64}$")
_EXPORT_TIMEOUT_S = 600


class HttpError(Exception):
    """An answer other than 200: status and a one-line message for the page."""

    def __init__(self, status: HTTPStatus, message: str) -> None:
        super().__init__(message)
        self.status = status


def safe_file_name(name: str) -> str:
    """A file name for an upload: its last component, letters, digits, ``._-`` only."""
    base = Path(name.replace("\\", "/")).name
    clean = re.sub(r"[^A-Za-z0-9._-]+", "_", base).lstrip(".")
    if not clean:
        raise HttpError(HTTPStatus.BAD_REQUEST, f"unusable file name {name!r}")
    return clean


def inside(folder: Path, relative: str) -> Path:
    """``folder / relative``, refused unless it resolves inside ``folder``."""
    root = folder.resolve()
    path = (root / relative).resolve()
    if not path.is_relative_to(root):
        raise HttpError(HTTPStatus.FORBIDDEN, "that path is outside the work folder")
    return path


@dataclass
class Job:
    """A worker process of one workspace: a transfer (and its viewer), or an export."""

    kind: str
    proc: subprocess.Popen
    folder: Path
    log: Path
    progress: Path
    started: float = field(default_factory=time.monotonic)
    cancelled: bool = False

    def state(self) -> str:
        code = self.proc.poll()
        if code is None:
            return "running"
        if self.cancelled:
            return "cancelled"
        return "done" if code == 0 else "failed"

    def report(self) -> dict:
        doc = {"kind": self.kind, "state": self.state(), "fraction": 0.0, "tasks": []}
        with contextlib.suppress(OSError, ValueError):
            doc.update(json.loads(self.progress.read_text()))
        if doc["state"] == "done":
            doc["fraction"] = 1.0
        doc["seconds"] = round(time.monotonic() - self.started, 1)
        doc["log"] = _tail(self.log)
        if doc["state"] == "failed":
            errors = [line for line in doc["log"].splitlines() if line.startswith("error:")]
            doc["error"] = errors[-1] if errors else "the job failed (see the log)"
        return doc

    def cancel(self) -> None:
        if self.proc.poll() is None:
            self.cancelled = True
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


def _tail(path: Path, lines: int = 12) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


class Workspace:
    """One tab's inputs, runs and exports, in a folder of its own."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.inputs = folder / "inputs"
        self.inputs.mkdir(parents=True, exist_ok=True)
        self.photo: Path | None = None
        self.exemplars: list[dict] = []
        self.regions: Path | None = None
        self.runs: list[int] = []
        self.job: Job | None = None
        self.lock = threading.Lock()

    def store(self, kind: str, name: str, data: bytes) -> Path:
        if kind == "photo":
            if Path(name).suffix.lower() not in IMAGE_SUFFIXES:
                raise HttpError(HTTPStatus.BAD_REQUEST, f"{name}: not a photo (PNG/JPEG/TIFF/EXR)")
            path = self.inputs / f"photo{Path(name).suffix.lower()}"
        elif kind == "regions":
            path = self.inputs / "regions.png"
        else:
            path = self.inputs / f"{len(self.exemplars) + 1:02d}_{name}"
        tmp = path.with_name(f".{path.name}.part")
        tmp.write_bytes(data)
        os.replace(tmp, path)
        return path

    def add_exemplar(self, path: Path) -> dict:
        entry = {"name": path.name.split("_", 1)[1], "file": path.name, **exemplar_report(path)}
        self.exemplars.append(entry)
        return entry

    def busy(self) -> bool:
        return self.job is not None and self.job.state() == "running"


def exemplar_report(path: Path) -> dict:
    """``{"report": swatch info's text, "ok": bool}`` for one uploaded exemplar."""
    from swatch.readers import load_exemplars_with_report

    try:
        materials, report = load_exemplars_with_report(path, size=256)
    except SwatchError as e:
        return {"ok": False, "report": f"error: {e}", "count": 0}
    return {"ok": True, "report": report.format(), "count": len(materials)}


def photo_report(path: Path) -> dict:
    from PIL import Image

    try:
        with Image.open(path) as im:
            return {"width": im.width, "height": im.height, "ok": True}
    except (OSError, ValueError) as e:
        return {"ok": False, "error": f"cannot read the photo: {e}"}


def write_preview(photo: Path, preview: Path) -> None:
    """An 8-bit RGB PNG of the photo for the page (browsers show no TIFF or EXR)."""
    from PIL import Image

    preview.unlink(missing_ok=True)
    try:
        with Image.open(photo) as im:
            rgb = im.convert("RGB") if im.mode not in ("I;16", "I;16B", "I") else None
            if rgb is None:  # 16-bit gray: scale to 8 bits
                rgb = im.point(lambda v: v / 256).convert("RGB")
            rgb.save(preview)
    except (OSError, ValueError):
        pass


class App:
    """The workspaces and their jobs; the request handler's state."""

    def __init__(self, work: Path, max_upload_mb: float = DEFAULT_MAX_UPLOAD_MB) -> None:
        self.work = Path(work).resolve()
        self.work.mkdir(parents=True, exist_ok=True)
        self.max_upload = int(max_upload_mb * 2**20)
        self.workspaces: dict[str, Workspace] = {}
        self.lock = threading.Lock()

    def new_workspace(self) -> str:
        sid = secrets.token_urlsafe(12)
        with self.lock:
            self.workspaces[sid] = Workspace(self.work / "workspaces" / sid)
        return sid

    def workspace(self, sid: str) -> Workspace:
        with self.lock:
            s = self.workspaces.get(sid) if _SID.match(sid) else None
        if s is None:
            raise HttpError(HTTPStatus.NOT_FOUND, "unknown workspace: reload the page")
        return s

    def state(self, s: Workspace) -> dict:
        photo = None
        if s.photo is not None:
            shown = s.inputs / "photo_preview.png"
            photo = {"name": s.photo.name, **photo_report(s.photo)}
            photo["url"] = self.url(s, shown) if shown.is_file() else None
        runs = [self._run_state(s, n) for n in s.runs]
        return {
            "photo": photo,
            "exemplars": s.exemplars,
            "job": s.job.report() if s.job is not None else None,
            "runs": runs,
            "methods": list(METHODS),
            "formats": list(EXPORT_FORMATS),
        }

    def _run_state(self, s: Workspace, n: int) -> dict:
        run = s.folder / "runs" / str(n)
        doc: dict = {"n": n, "viewer": None}
        if (run / "viewer.html").is_file():
            doc["viewer"] = self.url(s, run / "viewer.html")
        for key in ("assignment", "confidence"):
            if (run / "material" / f"{key}.png").is_file():
                doc[key] = self.url(s, run / "material" / f"{key}.png")
        return doc

    def url(self, s: Workspace, path: Path) -> str:
        sid = s.folder.name
        return f"/api/s/{sid}/file/{path.resolve().relative_to(s.folder.resolve()).as_posix()}"

    # ------------------------------------------------------------------ jobs
    def start(self, s: Workspace, kind: str, commands: list[list[str]], folder: Path) -> Job:
        folder.mkdir(parents=True, exist_ok=True)
        spec = {"commands": commands, "progress": str(folder / "progress.json")}
        (folder / "job.json").write_text(json.dumps(spec, indent=1))
        log = folder / "log.txt"
        with open(log, "wb") as out:
            proc = subprocess.Popen(
                [sys.executable, "-m", "swatch.app.worker", str(folder / "job.json")],
                stdout=out,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                process_group=0,  # its own group: cancel ends the worker and what it started
                cwd=folder,
            )
        return Job(kind, proc, folder, log, folder / "progress.json")

    def run(self, s: Workspace, options: dict) -> dict:
        with s.lock:
            if s.busy():
                raise HttpError(HTTPStatus.CONFLICT, "a job is running: wait or cancel it")
            if s.photo is None or not s.exemplars:
                raise HttpError(HTTPStatus.BAD_REQUEST, "drop a photo and at least one exemplar")
            n = (max(s.runs) if s.runs else 0) + 1
            out = s.folder / "runs" / str(n)
            args = transfer_args(s, options, out / "material")
            view = ["view", str(out / "material"), "-o", str(out / "viewer.html"), "--no-open"]
            s.job = self.start(s, "transfer", [args, view], out / "job")
            s.runs.append(n)
        return {"run": n}

    def export(self, s: Workspace, options: dict) -> dict:
        fmt = str(options.get("format", "gltf"))
        if fmt not in EXPORT_FORMATS:
            raise HttpError(HTTPStatus.BAD_REQUEST, f"unknown export format {fmt!r}")
        runs = [n for n in s.runs if (s.folder / "runs" / str(n) / "material").is_dir()]
        if not runs:
            raise HttpError(HTTPStatus.BAD_REQUEST, "run a transfer first")
        n = int(options.get("run") or runs[-1])
        material = s.folder / "runs" / str(n) / "material"
        folder = s.folder / "exports" / f"run{n}_{fmt}_{secrets.token_hex(3)}"
        target = folder / (
            "material.glb" if fmt == "gltf" else ("material.usdz" if fmt == "usdz" else "material")
        )
        job = self.start(
            s,
            "export",
            [["export", str(material), "--format", fmt, "-o", str(target)]],
            folder / "job",
        )
        try:
            code = job.proc.wait(timeout=_EXPORT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            job.cancel()
            raise HttpError(HTTPStatus.GATEWAY_TIMEOUT, "the export took too long") from None
        if code != 0:
            raise HttpError(HTTPStatus.BAD_REQUEST, job.report().get("error", "export failed"))
        if target.is_dir():
            archive = shutil.make_archive(str(folder / f"material_{fmt}"), "zip", target)
            target = Path(archive)
        return {"url": self.url(s, target) + "?download=1", "name": target.name}


def transfer_args(s: Workspace, options: dict, out: Path) -> list[str]:
    """The ``swatch transfer`` command line of a run's options (checked here, not by a shell)."""
    method = str(options.get("method", "patch"))
    if method not in METHODS:
        raise HttpError(HTTPStatus.BAD_REQUEST, f"unknown method {method!r}")
    args = ["transfer", str(s.photo)]
    for e in s.exemplars:
        args += ["-e", str(s.inputs / e["file"])]
    args += ["-o", str(out), "--method", method, "--seed", str(_int(options, "seed", 0))]
    if method == "net":
        args += ["--iterations", str(_int(options, "iterations", 100))]
    size_m = str(options.get("size_m") or "").strip()
    if size_m:
        args += ["--size-m", size_m]
    if options.get("regions") and s.regions is not None:
        args += ["--regions", str(s.regions)]
    return args


def _int(options: dict, key: str, default: int) -> int:
    value = options.get(key, default)
    try:
        return max(0, int(value))
    except (TypeError, ValueError):
        raise HttpError(HTTPStatus.BAD_REQUEST, f"{key} must be a whole number") from None


class Handler(BaseHTTPRequestHandler):
    """Routes requests to :class:`App` (``self.server.app``)."""

    server_version = "swatch-app"
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args) -> None:  # noqa: A002 (the base class's name)
        if os.environ.get("SWATCH_APP_LOG"):
            super().log_message(format, *args)

    @property
    def app(self) -> App:
        return self.server.app  # type: ignore[attr-defined]

    def do_GET(self) -> None:
        self._handle("GET")

    def do_POST(self) -> None:
        self._handle("POST")

    def _handle(self, method: str) -> None:
        try:
            self._check_origin(method)
            url = urlsplit(self.path)
            self._route(method, unquote(url.path), parse_qs(url.query))
        except HttpError as e:
            self._json({"error": str(e)}, e.status)
        except SwatchError as e:
            self._json({"error": str(e)}, HTTPStatus.BAD_REQUEST)

    def _check_origin(self, method: str) -> None:
        port = self.server.server_address[1]
        allowed = {f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}"}
        if self.headers.get("Host", "") not in allowed:
            raise HttpError(HTTPStatus.FORBIDDEN, "swatch app answers only on this machine")
        origin = self.headers.get("Origin")
        if method == "POST" and origin is not None and origin.split("//", 1)[-1] not in allowed:
            raise HttpError(HTTPStatus.FORBIDDEN, "requests from other sites are refused")

    def _route(self, method: str, path: str, query: dict) -> None:
        if method == "GET" and path in ("/", "/index.html"):
            return self._static("index.html")
        if method == "GET" and path.startswith("/static/"):
            return self._static(path.removeprefix("/static/"))
        if method == "POST" and path == "/api/workspace":
            return self._json({"id": self.app.new_workspace()})
        parts = path.split("/", 5)  # "", "api", "s", SID, ACTION, REST
        if len(parts) < 5 or parts[1:3] != ["api", "s"]:
            raise HttpError(HTTPStatus.NOT_FOUND, f"no such page {path}")
        s = self.app.workspace(parts[3])
        action, rest = parts[4], parts[5] if len(parts) > 5 else ""
        return self._workspace_route(method, s, action, rest, query)

    def _workspace_route(self, method: str, s: Workspace, action: str, rest: str, query) -> None:
        if method == "GET" and action == "state":
            return self._json(self.app.state(s))
        if method == "GET" and action == "file":
            return self._file(inside(s.folder, rest), download="download" in query)
        if method != "POST":
            raise HttpError(HTTPStatus.NOT_FOUND, f"no such page {action}")
        if action == "upload":
            return self._upload(s, query)
        if action == "exemplars" and rest == "clear":
            if s.busy():
                raise HttpError(HTTPStatus.CONFLICT, "a job is running")
            s.exemplars = []
            return self._json(self.app.state(s))
        if action == "cancel":
            if s.job is not None:
                s.job.cancel()
            return self._json(self.app.state(s))
        if action in ("run", "export"):
            options = self._body_json()
            handler = self.app.run if action == "run" else self.app.export
            return self._json(handler(s, options))
        raise HttpError(HTTPStatus.NOT_FOUND, f"no such action {action}")

    # ------------------------------------------------------------------ bodies
    def _body(self) -> bytes:
        length = self.headers.get("Content-Length")
        if length is None or not length.isdigit():
            raise HttpError(HTTPStatus.LENGTH_REQUIRED, "the upload has no Content-Length")
        if int(length) > self.app.max_upload:
            self.close_connection = True  # the body is not read
            mb = self.app.max_upload / 2**20
            raise HttpError(
                HTTPStatus.REQUEST_ENTITY_TOO_LARGE,
                f"the file is larger than the upload limit ({mb:g} MB; swatch app --max-upload-mb)",
            )
        return self.rfile.read(int(length))

    def _body_json(self) -> dict:
        try:
            doc = json.loads(self._body() or b"{}")
        except ValueError:
            raise HttpError(HTTPStatus.BAD_REQUEST, "the request is not JSON") from None
        if not isinstance(doc, dict):
            raise HttpError(HTTPStatus.BAD_REQUEST, "the request must be a JSON object")
        return doc

    def _upload(self, s: Workspace, query: dict) -> None:
        kind = query.get("kind", [""])[0]
        if kind not in ("photo", "exemplar", "regions"):
            raise HttpError(HTTPStatus.BAD_REQUEST, "kind must be photo, exemplar or regions")
        name = safe_file_name(query.get("name", ["upload"])[0])
        data = self._body()
        if s.busy() and kind != "regions":
            raise HttpError(HTTPStatus.CONFLICT, "a job is running: wait or cancel it")
        path = s.store(kind, name, data)
        if kind == "photo":
            s.photo = path
            write_preview(path, s.inputs / "photo_preview.png")
        elif kind == "regions":
            s.regions = path
        else:
            s.add_exemplar(path)
        self._json(self.app.state(s))

    # ------------------------------------------------------------------ answers
    def _json(self, doc: dict, status: HTTPStatus = HTTPStatus.OK) -> None:
        body = json.dumps(doc).encode()
        self._send(status, body, "application/json")

    def _static(self, name: str) -> None:
        if name not in _STATIC:
            raise HttpError(HTTPStatus.NOT_FOUND, f"no such file {name}")
        body = resources.files("swatch.app").joinpath(f"static/{name}").read_bytes()
        self._send(HTTPStatus.OK, body, mimetypes.guess_type(name)[0] or "text/plain")

    def _file(self, path: Path, download: bool = False) -> None:
        if not path.is_file():
            raise HttpError(HTTPStatus.NOT_FOUND, "no such file")
        kind = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        headers = {"Content-Disposition": f'attachment; filename="{path.name}"'} if download else {}
        self._send(HTTPStatus.OK, path.read_bytes(), kind, headers)

    def _send(
        self, status: HTTPStatus, body: bytes, kind: str, headers: dict | None = None
    ) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        for key, value in (headers or {}).items():
            self.send_header(key, value)
        self.end_headers()
        self.wfile.write(body)


class AppServer(ThreadingHTTPServer):
    """The threading server with the :class:`App` its handlers use."""

    daemon_threads = True

    def __init__(self, app: App, host: str = "127.0.0.1", port: int = 0) -> None:
        if not ipaddress.ip_address(host).is_loopback:
            raise SwatchError(
                f"swatch app binds only to this machine (a loopback address), not {host}",
                fix="use --host 127.0.0.1",
            )
        super().__init__((host, port), Handler)
        self.app = app

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/"

    def shutdown_jobs(self) -> None:
        for s in list(self.app.workspaces.values()):
            if s.job is not None:
                s.job.cancel()


def serve(
    work: str | Path,
    *,
    host: str = "127.0.0.1",
    port: int = 0,
    max_upload_mb: float = DEFAULT_MAX_UPLOAD_MB,
) -> AppServer:
    """A started server (in a background thread); ``server.url`` is its address.

    Args:
        work: the work folder: every workspace's inputs, runs and exports go below it.
        host: a loopback address.
        port: 0 picks a free one.
        max_upload_mb: the largest upload accepted, in MiB.
    """
    server = AppServer(App(Path(work), max_upload_mb), host, port)
    threading.Thread(target=server.serve_forever, daemon=True, name="swatch-app").start()
    return server
