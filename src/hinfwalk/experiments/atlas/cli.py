"""The ``hinfwalk atlas`` commands (a Typer sub-app; ``hinfwalk.cli`` mounts it as ``atlas``).

::

    hinfwalk atlas SPEC --out DIR [--scheduler ADDR] [--workers N]    run (or resume) a sweep
    hinfwalk atlas specs                                              the shipped specs and the families
    hinfwalk atlas show DIR [--json]                                  its summary table

``SPEC`` is a shipped spec name (``paper``, ``design_space``, ``smoke``) or a TOML file. Errors
(invalid spec, unreachable scheduler) are one line and exit with status 2.
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from typer.core import TyperGroup

__all__ = ["atlas_app"]

console = Console()


class _DefaultRun(TyperGroup):
    """``atlas SPEC ...`` means ``atlas run SPEC ...``; ``atlas show DIR`` is the other command."""

    def parse_args(self, ctx, args):
        if args and not args[0].startswith("-") and args[0] not in self.commands:
            args = ["run", *args]
        return super().parse_args(ctx, args)


atlas_app = typer.Typer(
    cls=_DefaultRun,
    help="Robustness atlas: the largest disturbance each design survives (scan, "
    "then bisection; on a local process pool or Dask), basins, Parquet, figures.",
    no_args_is_help=True,
    add_completion=False,
)


def _fail(exc: Exception) -> None:
    """The error as one line on standard error, exit 2."""
    from rich.markup import escape

    msg = " ".join(str(exc).split())
    Console(stderr=True).print(
        f"[red]error:[/] {escape(msg)}", highlight=False, soft_wrap=True
    )  # "designs[x]" is not markup
    raise typer.Exit(2)


@atlas_app.command("run")
def atlas_run(
    spec: str = typer.Argument(..., help="A shipped atlas spec (paper, design_space, smoke) or a TOML file."),
    out: Path = typer.Option(..., "--out", help="Output folder (rerunning into it resumes)."),
    scheduler: str = typer.Option(
        None,
        "--scheduler",
        help="Address of a Dask scheduler (default: $DASK_SCHEDULER_ADDRESS), or 'local' for an embedded Dask "
        "cluster; neither: a local process pool.",
    ),
    workers: int = typer.Option(
        None, "--workers", help="Worker processes of the local pool or cluster (default: one per core)."
    ),
    progress: str = typer.Option("auto", "--progress", help="auto, bar, lines or none."),
    timeout: float = typer.Option(10.0, "--timeout", help="Seconds to reach the scheduler."),
):
    """Run (or resume) a robustness atlas: Parquet rows as results arrive, then figures and atlas.md."""
    from .execute import AtlasError
    from .run import run_atlas, show_atlas
    from .spec import AtlasSpecError

    if progress not in ("auto", "bar", "lines", "none"):
        _fail(ValueError(f"--progress must be auto, bar, lines or none; got {progress!r}"))
    try:
        res = run_atlas(spec, out, scheduler=scheduler, workers=workers, progress=progress, connect_timeout=timeout)
    except (AtlasSpecError, AtlasError) as exc:
        _fail(exc)
    show_atlas(res.out, console=console)
    reused = (
        f"; {res.reused_rows} reused from earlier sweeps into {res.out} or identical cases" if res.reused_rows else ""
    )
    console.print(f"wrote {res.out}/atlas.md, max_magnitude.parquet, runs/", highlight=False, soft_wrap=True)
    console.print(f"{res.executed} runs simulated in {res.wall_time:.0f} s{reused}", highlight=False, soft_wrap=True)


@atlas_app.command("show")
def atlas_show(
    out: Path = typer.Argument(..., help="An atlas output folder."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
):
    """The summary table of an atlas folder (largest magnitude survived per design and family)."""
    from .execute import AtlasError
    from .run import show_atlas

    try:
        show_atlas(out, as_json=as_json, console=console)
    except AtlasError as exc:
        _fail(exc)


@atlas_app.command("specs")
def atlas_specs():
    """The shipped atlas specs and the disturbance families (the keys of a spec's \\[families] table)."""
    import textwrap

    from rich.markup import escape

    from .families import FAMILIES
    from .spec import list_specs, load_spec

    width = min(console.width, 100)

    def say(text: str, indent: str = "") -> None:
        for line in textwrap.wrap(
            text, width=width, initial_indent=indent, subsequent_indent=indent, break_on_hyphens=False
        ) or [indent]:
            console.print(escape(line), highlight=False, soft_wrap=True)

    console.print("[bold]shipped atlas specs[/] (hinfwalk atlas NAME --out DIR)", highlight=False)
    for name in list_specs():
        s = load_spec(name)
        grids = ", ".join(f"{g.name} ({len(g.x.values)} x {len(g.y.values)})" for g in s.grids)
        console.print(
            f"[bold]{escape(name)}[/]  {len(s.designs)} design{'s' if len(s.designs) != 1 else ''}"
            + (f"; grids {escape(grids)}" if grids else ""),
            highlight=False,
            soft_wrap=True,
        )
        say(s.title, "    ")
        say("families: " + ", ".join(s.families), "    ")
    console.print("")
    console.print("[bold]disturbance families[/] (the keys of a spec's \\[families] table)", highlight=False)
    fw = max(len(f) for f in FAMILIES)
    for fam in FAMILIES.values():
        claim = "" if fam.claim is None else f"; paper {fam.claim:g}"
        console.print(
            f"[bold]{escape(fam.name):<{fw}}[/]  [{fam.lo:g}, {fam.hi:g}] {escape(fam.unit)} by {fam.resolution:g}, "
            f"{fam.direction}{claim}",
            highlight=False,
            soft_wrap=True,
        )
        say(fam.label, "    ")
