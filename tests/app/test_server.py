"""``swatch app``'s server without a browser: loopback only, host and origin checks, paths kept
inside the work folder, the upload cap, workspaces apart, and a job that can be cancelled."""

from __future__ import annotations

import http.client
import json
import time

import pytest

from swatch.app.server import App, AppServer, safe_file_name, serve
from swatch.errors import SwatchError


@pytest.fixture
def server(tmp_path):
    s = serve(tmp_path / "work", max_upload_mb=0.01)
    yield s
    s.shutdown_jobs()
    s.shutdown()
    s.server_close()


def _request(server, method, path, body=None, headers=None):
    host, port = server.server_address[:2]
    conn = http.client.HTTPConnection(host, port, timeout=30)
    conn.request(method, path, body=body, headers={"Host": f"127.0.0.1:{port}", **(headers or {})})
    res = conn.getresponse()
    data = res.read()
    conn.close()
    return res.status, data


def _workspace(server) -> str:
    status, data = _request(server, "POST", "/api/workspace")
    assert status == 200
    return json.loads(data)["id"]


def test_binds_only_to_loopback(tmp_path):
    with pytest.raises(SwatchError, match="loopback"):
        AppServer(App(tmp_path), host="0.0.0.0")


def test_serves_the_page_and_refuses_other_hosts_and_origins(server):
    status, page = _request(server, "GET", "/")
    assert status == 200 and b"/static/app.js" in page and b"http" not in page.split(b"<body>")[1]
    assert _request(server, "GET", "/static/app.js")[0] == 200
    assert _request(server, "GET", "/static/../server.py")[0] == 404
    assert _request(server, "GET", "/", headers={"Host": "evil.example:80"})[0] == 403
    origin = {"Origin": "http://evil.example"}
    assert _request(server, "POST", "/api/workspace", headers=origin)[0] == 403


def test_paths_stay_inside_the_workspace(server, tmp_path):
    sid = _workspace(server)
    (tmp_path / "work" / "secret.txt").write_text("no")
    for path in ("../secret.txt", "../../secret.txt", "%2e%2e/secret.txt", "/etc/passwd"):
        status, _ = _request(server, "GET", f"/api/s/{sid}/file/{path}")
        assert status in (403, 404), path
    assert _request(server, "GET", f"/api/s/{sid}/file/..%2F..%2Fsecret.txt")[0] == 403
    assert _request(server, "GET", "/api/s/not-a-workspace/state")[0] == 404
    assert safe_file_name("../../etc/passwd") == "passwd"
    assert safe_file_name("a b/../.hidden.zip") == "hidden.zip"


def test_uploads_above_the_cap_are_refused(server):
    sid = _workspace(server)
    status, data = _request(
        server, "POST", f"/api/s/{sid}/upload?kind=photo&name=p.png", body=b"x" * 20_000
    )
    assert status == 413 and "upload limit" in json.loads(data)["error"]
    status, _ = _request(server, "POST", f"/api/s/{sid}/upload?kind=nope&name=p.png", body=b"x")
    assert status == 400


def test_two_workspaces_have_their_own_folders(server):
    a, b = _workspace(server), _workspace(server)
    assert a != b
    app = server.app
    assert app.workspace(a).folder != app.workspace(b).folder
    assert (
        app.workspace(a).folder.parent == app.workspace(b).folder.parent == app.work / "workspaces"
    )


def test_a_running_job_can_be_cancelled(server):
    sid = _workspace(server)
    s = server.app.workspace(sid)
    # A worker that runs a long command (100 000 procedural materials); cancel ends it.
    command = ["synth", "-o", str(s.folder / "synth"), "--count", "100000", "--size", "64"]
    job = server.app.start(s, "transfer", [command], s.folder / "job")
    s.job = job
    time.sleep(2)
    assert job.state() == "running"
    status, data = _request(server, "POST", f"/api/s/{sid}/cancel")
    assert status == 200 and json.loads(data)["job"]["state"] == "cancelled"
    assert job.proc.poll() is not None
