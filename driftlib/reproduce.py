"""Run the numbered notebooks headless, in order, into one report folder.

``python -m driftlib reproduce`` executes ``notebooks/NN_*.ipynb`` with
papermill, passing the same parameters to each (data folder, output
folder, seed, smoke flag, trials). The report folder holds::

    notebooks/   the executed notebooks
    figures/     every figure, as PNG
    tables/      every table, as CSV (and Markdown / LaTeX where useful)
    summary.md   links to all of the above, and the run's status

The summary says ``unfinished`` while the run goes on and keeps saying so
if it is killed; a failing notebook stops the run with that cell's error.
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["ReproduceConfig", "notebooks", "select_notebooks", "reproduce", "peak_rss_mb", "ROOT"]

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "notebooks"


@dataclass(frozen=True)
class ReproduceConfig:
    """What to run on, and how hard.

    data_dir : study folder (default: the embedded twin study).
    out_dir : report folder (default: ``reports/<timestamp>``).
    seed : the one seed every notebook derives its randomness from.
    smoke : tiny epoch counts and short recordings, for tests.
    trials : independent trials of every method (the paper uses 5).
    methods : the methods the benchmark and comparison notebooks run
        (every registered method by default).
    only : notebook name prefixes to run (all when empty).
    public_data_dir : the public recordings the comparison notebook imports
        (``../shared/data/public`` beside the checkout; skipped where absent).
    cluster : a Dask distributed scheduler's address; the benchmark and
        comparison notebooks send their trials there (None: local processes).
    workers : the local processes of those notebooks' grids (None: every
        core this process may use, :func:`driftlib.benchmark.available_cores`).
    """

    data_dir: Path = ROOT / "data" / "default"
    out_dir: Path | None = None
    seed: int = 0
    smoke: bool = False
    trials: int = 5
    methods: tuple = ("all",)
    only: tuple = ()
    public_data_dir: Path = ROOT.parent / "shared" / "data" / "public"
    cluster: str | None = None
    workers: int | None = None


def peak_rss_mb() -> float:
    """Peak resident memory (MB) of this process, or of the largest process it has waited for.

    The kernels papermill starts, and the grid's workers they start, count
    once they have ended.
    """
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return round(max(own, children) / 1024, 1)  # Linux reports KiB


def notebooks(folder: Path = NOTEBOOKS) -> list[Path]:
    """The numbered notebooks (``NN_name.ipynb``) in run order."""
    return sorted(p for p in folder.glob("[0-9][0-9]_*.ipynb"))


def select_notebooks(only: tuple = (), folder: Path = NOTEBOOKS) -> list[Path]:
    """The numbered notebooks whose names start with one of ``only`` (all when empty), in run order.

    Raises ``ValueError`` naming the notebooks when there are none or none matches.

    >>> [nb.name for nb in select_notebooks(("20",))]
    ['20_hysteresis.ipynb']
    """
    found = notebooks(folder)
    if not found:
        raise ValueError(f"no numbered notebooks in {folder}: reproduce runs the workbook of a "
                         "driftlib checkout (git clone, then make reproduce)")
    todo = [nb for nb in found if not only or nb.name.startswith(tuple(only))]
    if not todo:
        raise ValueError(f"no notebook matches --only {' '.join(only)}; the notebooks are "
                         + ", ".join(nb.name for nb in found))
    return todo


def _write_summary(out: Path, status: str, done: list[tuple[str, float]], error: str = "",
                   peak_mb: float | None = None) -> None:
    from .kernels import blas_kernels, cpu_name, numpy_simd

    lines = ["# driftlib report", "", f"status: **{status}**", "",
             # Other kernels, other last bits, another draw of the chaotic trainings (driftlib.kernels).
             f"matrix kernels: OpenBLAS {blas_kernels()} (OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', 'unset')}), "
             f"oneDNN ONEDNN_MAX_CPU_ISA={os.environ.get('ONEDNN_MAX_CPU_ISA', 'unset')}, "
             f"numpy {numpy_simd()} (NPY_DISABLE_CPU_FEATURES={os.environ.get('NPY_DISABLE_CPU_FEATURES', 'unset')}); "
             f"CPU: {cpu_name()}", ""]
    if peak_mb is not None:
        lines += [f"total {sum(s for _, s in done):.0f} s; peak resident memory {peak_mb} MB", ""]
    if error:
        lines += ["```", error, "```", ""]
    lines += ["## Notebooks", ""]
    lines += [f"- [{name}](notebooks/{name}) ({seconds:.0f} s)" for name, seconds in done]
    for folder, pattern in (("figures", "*.png"), ("tables", "*")):
        files = sorted((out / folder).glob(pattern)) if (out / folder).is_dir() else []
        if files:
            lines += ["", f"## {folder.capitalize()}", ""]
            lines += [f"- [{p.name}]({folder}/{p.name})" for p in files]
    (out / "summary.md").write_text("\n".join(lines) + "\n")


def _kernel_manager_class():
    """The kernel manager papermill starts each notebook's kernel with: CurveZMQ-encrypted where it can be.

    ipykernel 7.4 warns on every kernel start that its channels run over TCP
    in plain text, eight alarming lines in a run whose kernels all live on
    this host. With ``transport_encryption="auto"`` jupyter_client provisions
    CurveZMQ keys whenever the kernelspec declares support (ipykernel's own
    does), and the kernel starts as before, without the warning; a kernel
    without that support runs unencrypted, as papermill's default does.
    """
    from jupyter_client.manager import AsyncKernelManager
    from traitlets import default

    class EncryptedKernelManager(AsyncKernelManager):
        @default("transport_encryption")
        def _where_the_kernel_supports_it(self):
            return "auto"

    return EncryptedKernelManager


def reproduce(config: ReproduceConfig = ReproduceConfig()) -> Path:
    """Execute every numbered notebook; return the report folder.

    Raises ``papermill.PapermillExecutionError`` (after recording it in
    ``summary.md``) when a notebook fails.
    """
    # Every check of the configuration comes before papermill's import (about 3 s) and before
    # the report folder is made, so a mistake costs neither.
    todo = select_notebooks(config.only)
    from .methods import resolve

    methods = ",".join(resolve(config.methods))
    import papermill as pm

    out = Path(config.out_dir or ROOT / "reports" / time.strftime("%Y%m%d-%H%M%S")).resolve()
    for sub in ("notebooks", "figures", "tables"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    params = {"DATA_DIR": str(Path(config.data_dir).resolve()), "OUT_DIR": str(out),
              "SEED": config.seed, "SMOKE": config.smoke, "TRIALS": config.trials, "METHODS": methods,
              "PUBLIC_DATA_DIR": str(Path(config.public_data_dir).resolve()), "CLUSTER": config.cluster,
              "WORKERS": config.workers}
    # The kernel imports driftlib from this checkout, whatever its working folder.
    os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    kernel_manager_class = _kernel_manager_class()
    done: list[tuple[str, float]] = []
    _write_summary(out, "unfinished", done)
    for i, nb in enumerate(todo, start=1):
        print(f"[{i}/{len(todo)}] {nb.name} ...", flush=True)
        start = time.time()
        declared = pm.inspect_notebook(str(nb))  # pass each notebook only what it declares
        try:
            pm.execute_notebook(str(nb), str(out / "notebooks" / nb.name),
                                parameters={k: v for k, v in params.items() if k in declared},
                                cwd=str(NOTEBOOKS), kernel_name="python3", progress_bar=False,
                                kernel_manager_class=kernel_manager_class,
                                # What cells print to stderr (the grid's progress) reaches this terminal.
                                stderr_file=sys.stderr)
        except pm.PapermillExecutionError as err:
            message = f"{nb.name}, cell {err.exec_count}: {err.ename}: {err.evalue}"
            _write_summary(out, "failed", done, message)
            print(f"FAILED {message}", file=sys.stderr, flush=True)
            raise
        done.append((nb.name, time.time() - start))
        print(f"[{i}/{len(todo)}] {nb.name} done in {done[-1][1]:.1f} s", flush=True)
        _write_summary(out, "unfinished", done)
    _write_summary(out, "complete", done, peak_mb=peak_rss_mb())
    print(f"report: {out / 'summary.md'}; peak resident memory {peak_rss_mb()} MB "
          f"(the largest process: a kernel or a grid worker)", flush=True)
    return out
