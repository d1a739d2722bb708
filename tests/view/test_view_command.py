"""``scanimate view --no-serve``: the folder it writes (self-contained, relative references
only, the manifest), the local server's MIME types, and one-line errors on bad input."""

from __future__ import annotations

import json
import re
import threading
import urllib.request

import numpy as np
import pytest

from scanimate.body import JOINT_NAMES, load_body_model
from scanimate.cli import main
from scanimate.data.meshio.gltf import read_glb
from scanimate.export.animation import RigAnimation
from scanimate.export.gltf import read_rigged_glb, write_glb, write_rigged_glb
from scanimate.view.errors import read_metrics
from scanimate.view.serve import make_server
from scanimate.view.site import THREE_FILES
from tests.view.tiny import tiny_metrics, tiny_run, tiny_site


def _manifest(folder) -> dict:
    page = (folder / "index.html").read_text()
    text = re.search(r'<script type="application/json" id="manifest">(.*?)</script>', page,
                     re.S).group(1)
    return json.loads(text.replace("<\\/", "</"))


@pytest.fixture(scope="module")
def rigged_glb(tmp_path_factory):
    model = load_body_model("anny24-small")
    joints = model.shape()[1][0].numpy().astype(np.float64)
    rng = np.random.default_rng(0)
    clips = [RigAnimation("a", rng.normal(0, 0.3, (4, 72)), np.zeros((4, 3)), 10.0),
             RigAnimation("b", rng.normal(0, 0.3, (2, 72)), None, 5.0)]
    path = tmp_path_factory.mktemp("glb") / "avatar.glb"
    write_rigged_glb(path, model.v_template, model.faces, rng.random((model.num_vertices, 3)),
                     model.weights, joints, model.parents, JOINT_NAMES, animations=clips)
    return path


def test_folder_from_a_glb_is_self_contained(rigged_glb, tmp_path, capsys):
    out = tmp_path / "site"
    assert main(["view", str(rigged_glb), "--out", str(out), "--no-serve"]) == 0
    assert "viewer written to" in capsys.readouterr().out
    for rel in ["index.html", "viewer.js", "avatar.glb", *(f"three/{f}" for f in THREE_FILES)]:
        assert (out / rel).is_file(), rel
    manifest = _manifest(out)
    assert manifest["avatar"] == "avatar.glb" and list(manifest["clips"]) == ["a", "b"]
    page = (out / "index.html").read_text()
    imports = json.loads(re.search(r'<script type="importmap">(.*?)</script>', page,
                                   re.S).group(1))["imports"]
    assert all(v.startswith("./") for v in imports.values())
    # no module, script or model is fetched from the network
    remote = re.compile(r"""^\s*(import|export)\b[^;]*?['"]https?:|import\(\s*['"]https?:"""
                        r"""|<script[^>]*src=['"]https?:|fetch\(\s*['"]https?:""", re.M)
    for path in out.rglob("*"):
        if path.suffix in (".js", ".html"):
            assert not remote.search(path.read_text()), path
    assert read_rigged_glb(out / "avatar.glb").animation_names == ["a", "b"]
    # a viewer folder can be served again as it is (here: written, not served)
    assert main(["view", str(out), "--no-serve"]) == 0


def test_local_server_mime_types(rigged_glb, tmp_path):
    out = tmp_path / "site"
    assert main(["view", str(rigged_glb), "--out", str(out), "--no-serve"]) == 0
    server = make_server(out, port=0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        assert server.server_address[0] == "127.0.0.1"
        base = f"http://127.0.0.1:{server.server_address[1]}/"
        for name, kind in (("viewer.js", "text/javascript"), ("avatar.glb", "model/gltf-binary"),
                           ("index.html", "text/html")):
            with urllib.request.urlopen(base + name, timeout=10) as response:
                assert response.headers["Content-Type"].startswith(kind), name
    finally:
        server.shutdown()
        server.server_close()


def test_folder_from_a_run(tiny_subject, tmp_path_factory):
    root = tmp_path_factory.getbasetemp()
    out = tiny_site(tiny_subject, root)
    manifest = _manifest(out)
    surface = manifest["surface"]
    assert surface["frames"] == 3 and surface["clip"] in manifest["clips"]
    # the avatar animation of the surface's poses has one key per surface mesh
    clip = read_rigged_glb(out / "avatar.glb", surface["clip"])
    assert len(clip.times) == 3 and np.isclose(1 / (clip.times[1] - clip.times[0]),
                                               surface["fps"])
    nodes = [n["name"] for n in read_glb(out / "surface.glb").gltf["nodes"]]
    assert {"frame_00000", "frame_00001", "frame_00002"} <= set(nodes)
    metrics = read_metrics(tiny_metrics(tiny_run(tiny_subject, root), root))
    frames = manifest["eval"]["frames"]
    assert [f["split"] for f in frames] == list(metrics["splits"])
    assert all(0 < f["mean_mm"] < 100 for f in frames)
    held_out = [c for c in manifest["clips"] if c.startswith(("interp_", "extrap_"))]
    meta = json.loads((tiny_subject / "subject.json").read_text())
    assert held_out and all(manifest["clips"][c]["fps"] == meta["motions"][c.split("_", 1)[1]]
                            ["fps"] for c in held_out)
    assert list(manifest["clips"])[:2] == ["cmu_01_01", "cmu_01_03"]
    assert manifest["clips"]["cmu_01_01"]["frames"] == 20  # 0:240 every 12th


@pytest.mark.parametrize("name,words", [
    ("missing", "not found"), ("mesh.ply", "expected a .glb"), ("", "not a run directory"),
])
def test_bad_sources(tmp_path, capsys, name, words):
    if name == "mesh.ply":
        (tmp_path / name).write_text("ply")
    code = main(["view", str(tmp_path / name), "--no-serve"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and words in err[0], err


def test_bad_glb_and_options(tmp_path, capsys, rigged_glb):
    plain = write_glb(tmp_path / "plain.glb", np.eye(3), np.array([[0, 1, 2]]))
    assert main(["view", str(plain), "--no-serve"]) == 2
    assert "no skinned mesh" in capsys.readouterr().err
    (tmp_path / "junk.glb").write_bytes(b"not a glb at all, sorry")
    assert main(["view", str(tmp_path / "junk.glb"), "--no-serve"]) == 2
    assert "cannot read the GLB" in capsys.readouterr().err
    assert main(["view", str(rigged_glb), "--port", "70000", "--no-serve"]) == 2
    assert "--port" in capsys.readouterr().err
    bad = tmp_path / "m.json"
    bad.write_text('{"splits": 3}')
    with pytest.raises(Exception, match="not the JSON of `scanimate eval --json`"):
        read_metrics(bad)


def test_evaluation_found_next_to_the_run(tmp_path):
    from scanimate.view.command import evaluation_of

    run = tmp_path / "run"
    run.mkdir()
    assert evaluation_of(run) is None
    (tmp_path / "metrics.json").write_text(json.dumps({"run": str(tmp_path / "other")}))
    assert evaluation_of(run) is None  # another run's evaluation
    (tmp_path / "metrics.json").write_text(json.dumps({"run": str(run), "splits": {}}))
    assert evaluation_of(run) == tmp_path / "metrics.json"
    (run / "metrics.json").write_text("not json")
    assert evaluation_of(run) == tmp_path / "metrics.json"
