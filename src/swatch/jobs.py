"""Job files: many transfers (and their exports) described in one TOML or YAML file.

A job file holds a list of jobs and optional defaults that every job inherits::

    # jobs.toml — paths are relative to this file's folder
    [defaults]
    exemplars = ["materials/Bricks102_1K-JPG", "materials/paint"]
    iterations = 200
    export = ["gltf"]

    [[jobs]]
    name = "facade"
    photos = ["photos/facade.jpg"]
    output = "out/facade"

    [[jobs]]
    photos = ["photos/door1.jpg", "photos/door2.jpg"]   # one fine-tune, two materials
    output = "out/doors"                                 # out/doors/door1/, out/doors/door2/
    method = "lookup"

The same in YAML is a mapping with ``defaults:`` and ``jobs:``. Each job is a
:class:`JobSpec`: its files, and a :class:`~swatch.transfer_config.TransferConfig` made of its
other keys (:data:`TRANSFER_KEYS`, each a setting's name). :func:`load_jobs` checks every key
before anything runs and names the file, the job and the key in its one-line error (``finetune``
is read as the old spelling of ``do_finetune``). :func:`run_jobs` hands the jobs to
``dask.distributed`` (a local cluster of worker processes, or a running scheduler), or runs them
here one after another; a job that fails is reported and the others still run.
"""

from __future__ import annotations

import logging
import os
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from swatch.errors import ParameterError, SwatchError, excerpt, shorten
from swatch.transfer_config import TransferConfig

# Job files are small; a bigger one is a mistake or an attack on the parser.
MAX_JOB_FILE_BYTES = 1024 * 1024
# YAML nodes a job file may expand to once its aliases are followed: a 460-byte file of nested
# aliases ("billion laughs") would otherwise expand to gigabytes.
MAX_YAML_NODES = 100_000

# Choices of the string options, as the library spells them.
_CHOICES = {
    "method": ("patch", "net", "lookup"),
    "init": ("prior", "random"),
    "keep_pretrained_normals": ("auto", "on", "off"),
    "normal_convention": ("auto", "gl", "dx"),
    "runtime": ("auto", "torch", "onnx"),
}
# Old spellings of keys, still read.
_OLD_KEYS = {"finetune": "do_finetune"}


@dataclass(frozen=True)
class JobSpec:
    """One job of a job file: a transfer of one or more photos, then exports.

    Attributes:
        photos: photo paths; several photos share one fine-tune, and their materials are
            written to ``output/<photo file stem>/``. A single string is one photo.
        exemplars: exemplar paths (material folders, documents, strip PNGs).
        output: the material folder (one photo) or the folder of the materials (several).
        name: the job's name in the summary (default: the output folder's name).
        export: export formats written beside each material, into
            ``<material>_export/<format>/`` (``swatch export``'s formats).
        config: the transfer's options, from the job's keys named in :data:`TRANSFER_KEYS`
            (``iterations``, ``seed``, ``method``, ``tile``, ...).
        bits: bits per channel of the written maps, 8 or 16.
        size_m: the surface's real-world ``(width, height)`` in metres (``"2.4x1.2"`` or
            ``[2.4, 1.2]`` in the file), recorded in ``material.json`` and the exports;
            ``None``: unknown.
        force: replace existing outputs.
    """

    photos: tuple[str, ...]
    exemplars: tuple[str, ...]
    output: str
    name: str = ""
    export: tuple[str, ...] = ()
    config: TransferConfig = field(default_factory=TransferConfig)
    bits: int = 8
    size_m: tuple[float, float] | None = None
    force: bool = False

    def material_folders(self) -> list[Path]:
        """Where the job writes its materials, one per photo."""
        out = Path(self.output)
        if len(self.photos) == 1:
            return [out]
        return [out / Path(p).stem for p in self.photos]


@dataclass
class JobResult:
    """What became of one job.

    Attributes:
        name: the job's name.
        ok: whether every material and export was written.
        outputs: the material folders and exports written.
        seconds: wall time of the job.
        error: one line saying why it failed (``None`` when ``ok``).
    """

    name: str
    ok: bool
    outputs: list[str] = field(default_factory=list)
    seconds: float = 0.0
    error: str | None = None


_REQUIRED = ("photos", "exemplars", "output")
_PATH_KEYS = ("photos", "exemplars", "output", "weights")


def _type_error(key: str, value: object, kind: str) -> ValueError:
    return ValueError(f"{key}: must be {kind}, got {excerpt(value)}")


def _paths(key: str, value: object) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise _type_error(key, value, "a list of strings")
    if key != "export" and not value:
        raise ValueError(f"{key}: must hold at least one path")
    return tuple(value)


def _text(key: str, value: object) -> str | None:
    if key == "weights" and value is None:
        return None
    if not isinstance(value, str):
        raise _type_error(key, value, "a string")
    choices = _CHOICES.get(key)
    if choices and value.lower() not in choices:
        raise ValueError(f"{key}: must be one of {', '.join(choices)}, got {excerpt(value)}")
    return value.lower() if choices else value


def _flag(key: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise _type_error(key, value, "true or false")
    return value


def _number(key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _type_error(key, value, "a number")
    return float(value)


def _exposure(key: str, value: object) -> str | float:
    if isinstance(value, bool) or not isinstance(value, str | int | float):
        raise _type_error(key, value, "auto, none or a number of EV")
    return value


def _size_m(key: str, value: object) -> tuple[float, float] | None:
    from swatch.realsize import check_size_m, parse_size_m

    if value is None:
        return None
    try:
        if isinstance(value, str):
            return parse_size_m(value)
        if isinstance(value, list) and not any(isinstance(v, bool) for v in value):
            return check_size_m(value)
    except ValueError as e:
        raise ValueError(f"{key}: {e}") from None
    raise _type_error(key, value, 'WIDTHxHEIGHT in metres like "2.4x1.2" or [2.4, 1.2]')


def _integer(key: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _type_error(key, value, "an integer")
    return value


def _optional(check: Callable[[str, object], object]) -> Callable[[str, object], object]:
    """``check``, letting ``None`` (YAML ``null``) through."""
    return lambda key, value: None if value is None else check(key, value)


# How each key of a job that names the job's files is checked.
_FILE_CHECKS: dict[str, Callable[[str, object], object]] = {
    **dict.fromkeys(("photos", "exemplars", "export"), _paths),
    **dict.fromkeys(("output", "name"), _text),
    "bits": _integer,
    "size_m": _size_m,
    "force": _flag,
}
# The keys that are settings of the job's TransferConfig (TransferConfig.settings() names),
# and how each is checked before the config checks its range.
TRANSFER_KEYS: dict[str, Callable[[str, object], object]] = {
    **dict.fromkeys(("iterations", "seed", "crop_size", "tile", "overlap", "tile_batch"), _integer),
    **dict.fromkeys(
        ("method", "init", "keep_pretrained_normals", "normal_convention", "runtime", "device"),
        _text,
    ),
    **dict.fromkeys(("do_finetune", "augment"), _flag),
    **dict.fromkeys(("exemplar_scale", "photo_lighting"), _number),
    "exposure": _exposure,
    "weights": _text,
    "gamma": _optional(_number),
    "stream_pixels": _optional(_integer),
}
_CHECKS = {**_FILE_CHECKS, **TRANSFER_KEYS}


def _check_value(key: str, value: object) -> object:
    """The value of ``key`` as the job holds it, or a ``ValueError``."""
    return _CHECKS[key](key, value)


def job_from_dict(doc: dict, base: Path | None = None) -> JobSpec:
    """A :class:`JobSpec` from one job's mapping; relative paths are taken from ``base``.

    Raises:
        ValueError: ``key: problem`` for the first unknown, missing, mistyped or out-of-range
            key.
    """
    doc = {_OLD_KEYS.get(k, k): v for k, v in doc.items()}
    unknown = sorted(set(doc) - set(_CHECKS), key=str)
    if unknown:
        raise ValueError(
            f"{shorten(unknown[0])}: unknown key — use one of {', '.join(sorted(_CHECKS))}"
        )
    missing = [k for k in _REQUIRED if k not in doc]
    if missing:
        raise ValueError(f"{missing[0]}: missing")
    values = {k: _check_value(k, v) for k, v in doc.items()}
    if base is not None:
        for key in _PATH_KEYS:
            if isinstance(values.get(key), tuple):
                values[key] = tuple(str(base / p) for p in values[key])
            elif values.get(key) is not None:
                values[key] = str(base / values[key])
    if values.get("export"):
        from swatch.export import ALL, FORMATS

        targets = (*FORMATS, ALL)
        bad = [f for f in values["export"] if f.lower() not in targets]
        if bad:
            raise ValueError(
                f"export: unknown format {excerpt(bad[0])} — use one of {', '.join(targets)}"
            )
        values["export"] = tuple(f.lower() for f in values["export"])
    if not values.get("name"):
        values["name"] = Path(values["output"]).name
    settings = {k: values.pop(k) for k in list(values) if k in TRANSFER_KEYS}
    try:
        config = TransferConfig().updated(**settings)
    except ParameterError as e:
        raise ValueError(f"{e.parameter}: {e.problem}" + (f" — {e.fix}" if e.fix else "")) from None
    return JobSpec(**values, config=config)


def load_jobs(path: str | os.PathLike) -> list[JobSpec]:
    """The jobs of a ``.toml``, ``.yaml`` or ``.yml`` job file (see the module docstring).

    Raises:
        SwatchError: naming the file, the job (``jobs[2]``) and the key.
    """
    path = Path(path)
    doc = _read_document(path)
    unknown = sorted(set(doc) - {"defaults", "jobs"}, key=str)
    if unknown:
        raise SwatchError(
            f"{shorten(unknown[0])}: unknown key", path=path, fix="use defaults and jobs"
        )
    defaults = doc.get("defaults") or {}
    jobs = doc.get("jobs")
    if not isinstance(defaults, dict):
        raise SwatchError("defaults: must be a mapping of job keys", path=path)
    if not isinstance(jobs, list) or not jobs:
        raise SwatchError(
            "jobs: missing or empty", path=path, fix="add at least one [[jobs]] table"
        )
    base = path.resolve().parent
    specs = []
    for i, job in enumerate(jobs, start=1):
        if not isinstance(job, dict):
            raise SwatchError(f"jobs[{i}]: must be a mapping of job keys", path=path)
        try:
            specs.append(job_from_dict({**defaults, **job}, base))
        except ValueError as e:
            raise SwatchError(f"jobs[{i}].{e}", path=path) from None
    names = [s.name for s in specs]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise SwatchError(
            f"two jobs are named {excerpt(dup)}",
            path=path,
            fix="give each job its own name or output",
        )
    return specs


def _read_document(path: Path) -> dict:
    """The job file's top-level mapping, read under a size cap (and, for YAML, a node cap)."""
    if not path.is_file():
        raise SwatchError("no such job file", path=path, fix="check the path")
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".yaml", ".yml"):
        raise SwatchError("not a job file", path=path, fix="use a .toml or .yaml file")
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_JOB_FILE_BYTES + 1)
    except OSError as e:
        raise SwatchError(f"cannot read the job file ({e.strerror or e})", path=path) from None
    if len(data) > MAX_JOB_FILE_BYTES:
        raise SwatchError(
            f"job file is larger than {MAX_JOB_FILE_BYTES // 1024} KiB",
            path=path,
            fix="split it into several job files",
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SwatchError(f"not a text file: {e}", path=path) from None
    try:
        doc = _parse_toml(text, path) if suffix == ".toml" else _parse_yaml(text, path)
    except RecursionError:  # "[[[[…" nested deeper than the parsers recurse
        raise SwatchError("is nested too deeply to be a job file", path=path) from None
    if not isinstance(doc, dict):
        raise SwatchError("must be a mapping with a 'jobs' list", path=path)
    return doc


def _parse_toml(text: str, path: Path) -> object:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SwatchError(f"not valid TOML: {e}", path=path) from None


def _parse_yaml(text: str, path: Path) -> object:
    """``yaml.safe_load``, refusing documents whose aliases expand past :data:`MAX_YAML_NODES`."""
    import yaml

    try:
        loader = yaml.SafeLoader(text)  # its reader already refuses control characters
    except yaml.YAMLError as e:
        raise SwatchError(f"not valid YAML: {e}", path=path) from None
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        nodes = _expanded_nodes(node)
        if nodes == float("inf"):
            raise SwatchError(
                "an alias refers to the list or mapping that holds it",
                path=path,
                fix="write the jobs out without recursive aliases",
            )
        if nodes > MAX_YAML_NODES:
            raise SwatchError(
                f"its aliases expand to more than {MAX_YAML_NODES} values",
                path=path,
                fix="write the jobs out without nested aliases",
            )
        return loader.construct_document(node)
    except yaml.YAMLError as e:
        raise SwatchError(f"not valid YAML: {e}", path=path) from None
    finally:
        loader.dispose()


def _expanded_nodes(root: object) -> float:
    """How many nodes a YAML node graph has with every alias expanded (inf for a cycle).

    Counted over the graph (each node once, memoised), so an alias bomb costs as many steps as
    the file has nodes, not as many as it expands to.
    """
    import yaml

    sizes: dict[int, float] = {}
    active: set[int] = set()
    stack: list[tuple[object, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            active.discard(key)
            sizes[key] = 1 + sum(sizes[id(c)] for c in _children(node))
            continue
        if key in sizes:
            continue
        if key in active:
            return float("inf")  # an alias to an enclosing node: a recursive structure
        if not isinstance(node, yaml.SequenceNode | yaml.MappingNode):
            sizes[key] = 1
            continue
        active.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in sizes)
    return sizes[id(root)]


def _children(node) -> list:
    """The nodes a YAML sequence or mapping node holds (a mapping's keys and values)."""
    import yaml

    if isinstance(node, yaml.MappingNode):
        return [c for pair in node.value for c in pair]
    return list(node.value)


def _one_line(e: BaseException) -> str:
    if isinstance(e, ParameterError):
        return f"{e.parameter} {e.problem}" + (f" — {e.fix}" if e.fix else "")
    if isinstance(e, SwatchError):
        return str(e)
    return " ".join(f"{type(e).__name__}: {e}".split())


def run_job(job: JobSpec, threads: int | None = None) -> JobResult:
    """Run one job: the transfer of its photos, then its exports; never raises.

    Args:
        job: the job.
        threads: torch threads for this job (a worker process's share of the cores).
    """
    t0 = time.perf_counter()
    result = JobResult(job.name, ok=False)
    try:
        if threads is not None:
            import torch

            torch.set_num_threads(threads)
        _run(job, result.outputs)
        result.ok = True
    except Exception as e:  # a job's failure is its own line in the summary
        result.error = _one_line(e)
    result.seconds = time.perf_counter() - t0
    return result


def _run(job: JobSpec, outputs: list[str]) -> None:
    from swatch.export import check_export_options, export_material
    from swatch.export.prepare import safe_name
    from swatch.outputs import check_output_path
    from swatch.pipeline import iter_transfer, save_transfer
    from swatch.readers import load_material

    folders = job.material_folders()
    if len({f.name for f in folders}) != len(folders):
        raise SwatchError(
            "two photos have the same file stem", path=job.output, fix="rename one of them"
        )
    inputs = [*job.photos, *job.exemplars, job.config.weights]
    for folder in folders:  # every target is checked before any work
        check_output_path(folder, job.force, what="folder", inputs=inputs, replaces="material.json")
        for fmt in job.export:
            check_export_options(
                fmt, _export_target(folder, fmt), name=safe_name(folder.name), force=job.force
            )
    results = iter_transfer(list(job.photos), list(job.exemplars), job.config)
    started = time.perf_counter()
    for photo, folder, result in zip(job.photos, folders, results, strict=True):
        meta = {
            "command": f"swatch run (job {job.name!r})",
            "photo": photo,
            "exemplar_paths": list(job.exemplars),
            "seed": job.config.finetune.seed,
            "size_m": list(job.size_m) if job.size_m is not None else None,
        }
        save_transfer(
            result, folder, bits=job.bits, force=job.force, metadata=meta, started=started
        )
        outputs.append(str(folder))
        svbrdf = result.svbrdf
        if svbrdf is None and job.export:  # streamed: the maps were made as they were written
            svbrdf = load_material(folder)
        for fmt in job.export:
            out = export_material(
                svbrdf,
                _export_target(folder, fmt),
                fmt,
                name=safe_name(folder.name),
                size_m=job.size_m,
                force=job.force,
            )
            outputs.append(str(out))


def _export_target(folder: Path, fmt: str) -> Path:
    return folder.parent / f"{folder.name}_export" / fmt


def run_jobs(
    jobs: list[JobSpec],
    *,
    workers: int = 1,
    cluster: str | None = None,
    processes: bool = True,
    on_done: Callable[[JobResult], None] | None = None,
) -> list[JobResult]:
    """Run the jobs with ``dask.distributed``, or here; the results are in the jobs' order.

    Args:
        jobs: the jobs (:func:`load_jobs`).
        workers: workers of the local cluster; 0 runs the jobs here, one after another.
        cluster: address of a running ``dask.distributed`` scheduler (``tcp://host:8786``),
            instead of a local cluster; ``workers`` is then ignored.
        processes: the local cluster's workers are processes (each with its share of the
            cores for torch) or threads of this process (quicker to start).
        on_done: called with each result as its job finishes.

    Raises:
        ParameterError: ``workers`` below 0.
        SwatchError: the scheduler at ``cluster`` cannot be reached.
    """
    if workers < 0:
        raise ParameterError("workers", f"must be ≥ 0, got {workers}", fix="use workers=1")
    done = on_done or (lambda r: None)
    if workers == 0 and cluster is None:
        results = []
        for job in jobs:
            results.append(run_job(job))
            done(results[-1])
        return results
    from swatch.extras import require

    require("distributed", "jobs", "Running jobs on a dask cluster")
    from distributed import Client, LocalCluster, as_completed

    threads = max(1, (os.cpu_count() or 1) // workers) if processes and cluster is None else None
    local = None
    try:
        if cluster is None:
            local = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=processes,
                dashboard_address=None,
                # Worker processes log a heartbeat traceback when the scheduler closes first at
                # shutdown, a race that is harmless. Every job's failure is already a line of
                # the summary (run_job never raises; a dead worker is its future's error), so
                # their logs hold nothing the user needs.
                silence_logs=logging.CRITICAL,
            )
            client = Client(local)
        else:
            try:
                client = Client(cluster, timeout=10)
            except (OSError, TimeoutError) as e:
                raise SwatchError(
                    f"cannot reach the dask scheduler at {cluster}: {e}",
                    fix="check the address, or leave out cluster to start a local one",
                ) from None
        with client:
            futures = [
                client.submit(run_job, job, threads, key=f"swatch-job-{i}-{job.name}", pure=False)
                for i, job in enumerate(jobs)
            ]
            index = {f.key: i for i, f in enumerate(futures)}
            results: list[JobResult | None] = [None] * len(jobs)
            for future in as_completed(futures):
                i = index[future.key]
                try:
                    results[i] = future.result()
                except Exception as e:  # the worker died (memory, a killed process)
                    results[i] = JobResult(jobs[i].name, ok=False, error=_one_line(e))
                done(results[i])
    finally:
        if local is not None:
            local.close()
    return [r for r in results if r is not None]
