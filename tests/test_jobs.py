"""Job files (swatch.jobs) and ``swatch run``: validation, a dask LocalCluster run, the summary."""

from __future__ import annotations

import json

import pytest
import torch

import swatch.train.finetune
from swatch.cli import main
from swatch.color import linear_to_srgb
from swatch.errors import SwatchError
from swatch.export.gltf import read_glb
from swatch.jobs import JobSpec, load_jobs, run_jobs
from swatch.materials import save_material
from swatch.outputs import write_image
from swatch.readers import load_material
from swatch.render import render_input
from swatch.synth.procedural import generate
from swatch.train.losses import make_loss
from swatch.transfer_config import TransferConfig

pytestmark = pytest.mark.usefixtures("single_thread", "eager_loss")


@pytest.fixture
def eager_loss(monkeypatch):
    """Fine-tune with the eager loss: compiling it costs far more than these runs."""
    monkeypatch.setattr(swatch.train.finetune, "make_loss", lambda **kw: make_loss())


@pytest.fixture
def inputs(tmp_path):
    """photos/a.png, photos/b.png (small renders) and exemplars/ex (a material folder)."""
    (tmp_path / "photos").mkdir()
    for i, name in enumerate("ab"):
        photo = render_input(generate(3 + i, 48), torch.Generator().manual_seed(i))
        write_image(linear_to_srgb(photo[0]), tmp_path / "photos" / f"{name}.png")
    save_material(generate(3, 64), tmp_path / "exemplars" / "ex")
    return tmp_path


def _write(path, text: str):
    path.write_text(text)
    return path


JOBS_TOML = """
[defaults]
exemplars = ["exemplars/ex"]
method = "net"
weights = "{weights}"
iterations = 2
tile = 256
overlap = 128

[[jobs]]
name = "wall"
photos = ["photos/a.png"]
output = "out/wall"
export = ["gltf"]

[[jobs]]
photos = ["photos/a.png", "photos/b.png"]
output = "out/pair"
method = "LOOKUP"

[[jobs]]
name = "broken"
photos = ["photos/missing.png"]
output = "out/broken"
"""


def test_load_jobs_reads_defaults_and_resolves_paths(inputs, tiny_weights):
    path = _write(inputs / "jobs.toml", JOBS_TOML.format(weights=tiny_weights()))
    wall, pair, broken = load_jobs(path)
    assert wall.name == "wall" and wall.config.finetune.iterations == 2
    assert wall.export == ("gltf",)
    assert wall.photos == (str(inputs / "photos" / "a.png"),)
    assert wall.exemplars == (str(inputs / "exemplars" / "ex"),)
    assert pair.name == "pair" and pair.config.method == "lookup"  # named after its output
    assert pair.material_folders() == [inputs / "out" / "pair" / "a", inputs / "out" / "pair" / "b"]
    assert broken.output == str(inputs / "out" / "broken")


def test_yaml_job_files_are_the_same(inputs):
    path = _write(
        inputs / "jobs.yaml",
        "defaults:\n  exemplars: [exemplars/ex]\njobs:\n  - photos: photos/a.png\n    output: o\n",
    )
    (job,) = load_jobs(path)
    assert job == JobSpec(
        photos=(str(inputs / "photos" / "a.png"),),
        exemplars=(str(inputs / "exemplars" / "ex"),),
        output=str(inputs / "o"),
        name="o",
    )


@pytest.mark.parametrize(
    ("body", "says"),
    [
        ('[[jobs]]\nphotos = ["a"]\nexemplars = ["e"]\noutput = "o"\niteratons = 3\n',
         "jobs[1].iteratons: unknown key — use one of"),
        ('[[jobs]]\nphotos = ["a"]\noutput = "o"\n', "jobs[1].exemplars: missing"),
        ('[[jobs]]\nphotos = ["a"]\nexemplars = ["e"]\noutput = "o"\niterations = "ten"\n',
         "jobs[1].iterations: must be an integer, got 'ten'"),
        ('[[jobs]]\nphotos = ["a"]\nexemplars = ["e"]\noutput = "o"\nmethod = "magic"\n',
         "jobs[1].method: must be one of patch, net, lookup, got 'magic'"),
        ('[[jobs]]\nphotos = ["a"]\nexemplars = ["e"]\noutput = "o"\nexport = ["fbx"]\n',
         "jobs[1].export: unknown format 'fbx'"),
        ('[[jobs]]\nphotos = []\nexemplars = ["e"]\noutput = "o"\n',
         "jobs[1].photos: must hold at least one path"),
        ("[defaults]\niterations = 3\n", "jobs: missing or empty"),
        ("[job]\n", "job: unknown key"),
        ("[[jobs]\n", "not valid TOML"),
    ],
)  # fmt: skip
def test_bad_job_files_are_one_line_naming_file_and_key(tmp_path, body, says, capsys):
    path = _write(tmp_path / "jobs.toml", body)
    with pytest.raises(SwatchError) as e:
        load_jobs(path)
    assert str(e.value).startswith(f"{path}: ") and says in str(e.value), str(e.value)
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err, err


def test_run_on_a_two_worker_local_cluster(inputs, tiny_weights, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    path = _write(inputs / "jobs.toml", JOBS_TOML.format(weights=tiny_weights()))
    rc = main(["run", str(path), "--workers", "2", "--threads"])
    out, err = capsys.readouterr()
    assert rc == 1, err  # one job failed
    assert "1 of 3 jobs failed" in err
    # The two good jobs finished in full.
    wall = inputs / "out" / "wall"
    assert load_material(wall).height == 48
    assert (
        json.loads((wall / "material.json").read_text())["metadata"]["finetune"]["iterations"] == 2
    )
    glb = inputs / "out" / "wall_export" / "gltf" / "wall.glb"
    assert read_glb(glb)["roughness"].shape[-1] == 48
    for stem in "ab":
        meta = json.loads((inputs / "out" / "pair" / stem / "material.json").read_text())
        assert meta["metadata"]["method"] == "lookup"
    assert not (inputs / "out" / "broken").exists()
    # The summary: one row per job, in the file's order; the failure in one line.
    rows = [line for line in out.splitlines() if line.startswith("│")]
    names = [r.split("│")[1].strip() for r in rows if r.split("│")[1].strip()]
    assert names[:3] == ["wall", "pair", "broken"], out
    broken = next(r for r in rows if "broken" in r)
    assert "failed" in broken and "missing.png" in broken and "no such file" in out


def test_run_jobs_in_process_returns_results_in_order(inputs):
    jobs = [
        JobSpec(
            photos=(str(inputs / "photos" / "b.png"),),
            exemplars=(str(inputs / "exemplars" / "ex"),),
            output=str(inputs / "o1"),
            name="one",
            config=TransferConfig(method="lookup"),
        ),
        JobSpec(photos=("nope.png",), exemplars=("nope",), output=str(inputs / "o2"), name="two"),
    ]
    seen = []
    results = run_jobs(jobs, workers=0, on_done=lambda r: seen.append(r.name))
    assert [r.name for r in results] == ["one", "two"] == seen
    assert results[0].ok and results[0].outputs == [str(inputs / "o1")]
    assert not results[1].ok and "nope" in results[1].error and "\n" not in results[1].error


def test_run_jobs_on_a_running_scheduler(inputs):
    from distributed import LocalCluster

    job = JobSpec(
        photos=(str(inputs / "photos" / "a.png"),),
        exemplars=(str(inputs / "exemplars" / "ex"),),
        output=str(inputs / "remote"),
        name="remote",
        config=TransferConfig(method="lookup"),
    )
    with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        (result,) = run_jobs([job], cluster=cluster.scheduler_address)
    assert result.ok, result.error
    assert load_material(inputs / "remote").width == 48


# ---------------------------------------------------------------------- hostile job files
_LAUGHS = 'a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n' + "".join(
    f"{b}: &{b} [{', '.join([f'*{a}'] * 9)}]\n" for a, b in zip("abcdef", "bcdefg", strict=True)
)


@pytest.mark.parametrize(
    "body,says",
    [
        # 9^7 ≈ 4.8 million strings from 460 bytes: refused before it is built.
        (_LAUGHS + "jobs: *g\n", "aliases expand to more than 100000 values"),
        ("jobs: &r [*r]\n", "an alias refers to the list or mapping that holds it"),
        ("jobs: " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
        ("jobs: [\x00]\n", "not valid YAML: unacceptable character"),  # found by the fuzzer
    ],
)
def test_yaml_alias_bombs_and_cycles_are_refused(tmp_path, body, says, capsys):
    path = _write(tmp_path / "jobs.yaml", body)
    with pytest.raises(SwatchError, match=says) as e:
        load_jobs(path)
    assert str(e.value).startswith(f"{path}: ")
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and len(err) < 700 and "Traceback" not in err, err[:500]


def test_a_mistyped_value_is_quoted_only_in_part(tmp_path):
    # A small alias bomb under the node cap: the error must not echo the whole expansion.
    body = (
        "defaults: {iterations: &x [[[" + ", ".join(['"' + "x" * 200 + '"'] * 30) + "]]]}\n"
        'jobs: [{photos: ["p"], exemplars: ["e"], output: o}]\n'
    )
    with pytest.raises(SwatchError, match=r"jobs\[1\].iterations: must be an integer") as e:
        load_jobs(_write(tmp_path / "jobs.yaml", body))
    assert len(str(e.value)) < len(str(tmp_path)) + 200, str(e.value)


def test_job_files_over_the_size_cap_are_refused(tmp_path, monkeypatch):
    import swatch.jobs

    monkeypatch.setattr(swatch.jobs, "MAX_JOB_FILE_BYTES", 100)
    path = _write(tmp_path / "jobs.toml", "# " + "x" * 200 + "\n[[jobs]]\n")
    with pytest.raises(SwatchError, match="larger than"):
        load_jobs(path)


def test_a_job_never_writes_over_its_inputs(inputs):
    from swatch.jobs import job_from_dict, run_job

    ex = inputs / "exemplars" / "ex"
    before = sorted(p.name for p in ex.iterdir())
    for output in (ex, ex / "sub", inputs / "exemplars"):
        job = job_from_dict(
            {"photos": ["photos/a.png"], "exemplars": ["exemplars/ex"], "output": str(output),
             "method": "lookup", "force": True},
            inputs,
        )  # fmt: skip
        result = run_job(job)
        assert not result.ok and "apart from the inputs" in result.error, result.error
    assert sorted(p.name for p in ex.iterdir()) == before


def test_local_cluster_workers_keep_quiet_at_shutdown(monkeypatch):
    """The heartbeat traceback a worker logs when the scheduler closes first must not reach the
    user: the local cluster's workers log only what is critical."""
    import distributed

    from swatch.jobs import JobResult

    seen = {}

    class Cluster:
        def __init__(self, **kw):
            seen.update(kw)

        def close(self):
            seen["closed"] = True

    class Future:
        key = "swatch-job-0-a"

        def result(self):
            return JobResult("a", ok=True)

    class Client:
        def __init__(self, cluster, **kw):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *a):
            return False

        def submit(self, *a, **k):
            return Future()

    monkeypatch.setattr(distributed, "LocalCluster", Cluster)
    monkeypatch.setattr(distributed, "Client", Client)
    monkeypatch.setattr(distributed, "as_completed", lambda fs: fs)
    job = JobSpec(photos=("p",), exemplars=("e",), output="o", name="a")
    assert [r.ok for r in run_jobs([job], workers=1)] == [True]
    assert seen["silence_logs"] >= 50 and seen["closed"]  # logging.CRITICAL
