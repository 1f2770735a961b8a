"""``slidemap.explore``: the page served from Python, behind its token,
stopped by ``stop`` (the page itself is tested in Chromium by the Rust
tests, tests/explore.rs)."""

import json
import urllib.error
import urllib.request

import pytest
from conftest import SHORT_CLI

import slidemap


def get(url):
    with urllib.request.urlopen(url, timeout=30) as r:
        return r.status, r.read()


def test_explore_serves_a_folder_behind_its_token_until_stopped(cli, tmp_path):
    out = tmp_path / "map"
    cli("sweep", "--x", "fs=0:3:6", "--y", "f0=2:5:5", *SHORT_CLI, "--out", out)
    with slidemap.explore(out, port=0, progress=False) as page:
        assert page.running and "serving" in repr(page)
        base, token = page.url.split("/?token=")
        status, body = get(page.url)
        assert status == 200 and b'<canvas id="map"' in body
        described = json.loads(get(f"{base}/api/map?id=0&token={token}")[1])
        assert described["instances"] == 30 == len(slidemap.open_map(out).to_pandas())
        with pytest.raises(urllib.error.HTTPError) as refused:
            get(f"{base}/api/map?id=0")
        assert refused.value.code == 403
        assert page.url in page._repr_html_()
    assert not page.running
    # Nothing answers any more: the connection is refused, or reset while
    # the listener closes.
    with pytest.raises(OSError):
        get(page.url)


def test_explore_refuses_bad_input_by_name(tmp_path):
    with pytest.raises(slidemap.DataError, match="map.parquet"):
        slidemap.explore(tmp_path, port=0, progress=False)
    with pytest.raises(slidemap.SettingError, match="host"):
        slidemap.explore(tmp_path, host="nowhere", progress=False)
    with pytest.raises(slidemap.SettingError, match="port"):
        slidemap.explore(tmp_path, port=70000, progress=False)


def test_explore_serves_a_models_map_kept_from_python(tmp_path):
    belt = slidemap.Model("stribeck_belt")
    kept = tmp_path / "belt"
    slidemap.sweep(
        "A=1:20:6", "v_s=0.1:2:5", model=belt, transient=30.0, window=20.0, out=kept, progress=False
    )
    with slidemap.explore(kept, port=0, progress=False) as page:
        base, token = page.url.split("/?token=")
        described = json.loads(get(f"{base}/api/map?id=0&token={token}")[1])
        assert described["model"]["hash"] == belt.hash
        assert described["instances"] == 30
        cell = json.loads(get(f"{base}/api/cell?id=0&ix=2&iy=3&token={token}")[1])
        assert [p["name"] for p in cell["params"][:2]] == ["A", "v_s"]


def test_a_notebook_on_a_hub_shows_the_page_through_its_proxy(cli, tmp_path, monkeypatch):
    """On a JupyterHub the iframe to 127.0.0.1 stayed blank: the page is
    shown through jupyter-server-proxy's PREFIX/proxy/PORT/, or at a given
    base_url, and says what to do if it stays blank. The page asks its API
    by addresses relative to itself, so it works under such a prefix."""
    out = tmp_path / "map"
    cli("sweep", "--x", "fs=0:3:4", "--y", "f0=2:5:3", *SHORT_CLI, "--out", out)
    monkeypatch.setenv("JUPYTERHUB_SERVICE_PREFIX", "/user/ada/")
    with slidemap.explore(out, port=0, progress=False) as page:
        port = page.url.split("://")[1].split("/")[0].rsplit(":", 1)[1]
        token = page.url.split("?token=")[1]
        assert page.page_url == f"/user/ada/proxy/{port}/?token={token}"
        shown = page._repr_html_()
        assert f'src="/user/ada/proxy/{port}/?token={token}"' in shown and "ssh -L" in shown
        body = get(page.url)[1].decode()
        assert "path.replace(/^\\/" in body
    monkeypatch.delenv("JUPYTERHUB_SERVICE_PREFIX")
    with slidemap.explore(out, port=0, base_url="https://hub.example/tunnel/", progress=False) as page:
        assert page.page_url.startswith("https://hub.example/tunnel/?token=")
