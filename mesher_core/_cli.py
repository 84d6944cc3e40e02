"""The ``frod`` command: ``frod mesh``, and ``frod serve`` / ``frod worker`` for the service."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

__all__ = ["main"]


class _ProgressBar:
    """One status line on stderr (rows, nodes, elapsed), only when stderr is a terminal."""

    def __init__(self, stream) -> None:
        self.stream = stream
        self.enabled = stream.isatty()
        self.started = time.perf_counter()
        self.last = 0.0

    def __call__(self, progress) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < 0.1 and progress.stage != "done":
            return
        self.last = now
        self.stream.write(f"\r{progress.stage:<10} rows {progress.rows:>5}  nodes "
                          f"{progress.nodes:>9}  {now - self.started:7.1f} s")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _mesh_command(args: argparse.Namespace) -> int:
    import mesher_core as mc

    try:
        fmt = args.format or mc.format_for_path(args.output)
    except ValueError as exc:
        print(f"frod: {exc}", file=sys.stderr)
        return 2
    bar = _ProgressBar(sys.stderr)

    def say_large(message, category, *rest, **options) -> None:
        if issubclass(category, mc.LargeMeshWarning):
            text = str(message).replace("a max_triangles budget", "--max-triangles N")
            print(f"frod: {args.geometry}: warning: {text}", file=sys.stderr, flush=True)
        else:
            shown(message, category, *rest, **options)

    shown, warnings.showwarning = warnings.showwarning, say_large
    try:
        geometry = mc.load_geometry(args.geometry)
        mesh = mc.generate(geometry, engine=args.engine, progress=bar,
                           max_triangles=args.max_triangles)
    except FileNotFoundError:
        bar.close()
        print(f"frod: {args.geometry}: no such file", file=sys.stderr)
        return 2
    except mc.MesherError as exc:
        bar.close()
        print(f"frod: {args.geometry}: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        # A layer law over a finely spaced wall can ask for tens of millions of wedges.
        bar.close()
        print(f"frod: {args.geometry}: ran out of memory while meshing; coarsen the boundary "
              "spacing, or pass --max-triangles to stop at once when the mesh would be larger",
              file=sys.stderr)
        return 1
    finally:
        warnings.showwarning = shown
    bar.close()
    report = mc.quality(mesh, geometry.tolerance) if args.report else None
    if geometry.layers is not None and "layer" in mesh.cell_data:
        # the report has the coverage already: measured once
        _say_bare_walls(args.geometry, report["layers"]["coverage"] if report else None, mesh)
    mc.write_mesh(mesh, args.output, fmt)
    if report is not None:
        with open(args.report, "w", encoding="utf-8") as handle:
            json.dump(report, handle, indent=1)
    if args.preview:
        from .io import write_preview_svg

        write_preview_svg(mesh, args.preview)
    return 0


def _say_bare_walls(source: str, coverage, mesh) -> None:
    """One line per wall or wake curve that the layers mostly missed: its faces are finer than
    the first cell height (the longest wall face over the maximum aspect ratio), so the rows
    stopped at once; the user asked for a layered mesh and should not get an isotropic one
    without being told. ``coverage`` is the report's ``layers.coverage``, or None to measure
    it here."""
    from ._quality import curves_with_sparse_layers, layer_coverage

    if coverage is None:
        coverage = layer_coverage(mesh)
    for name in curves_with_sparse_layers(coverage, including_bare=True):
        cover = coverage[name]
        print(f"frod: {source}: note: layers cover {cover['faces_with_layer']} of "
              f"{cover['faces']} faces of {name!r}: faces much finer than the longest "
              f"wall face grow none (a lower max_aspect_ratio, or coarser faces there, "
              f"gives them a layer)", file=sys.stderr)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError("must be at least 1")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="frod", description="FroD 2-D mesh generator")
    sub = parser.add_subparsers(dest="command", required=True)
    mesh = sub.add_parser("mesh", help="mesh a frod.geometry/1 document")
    mesh.add_argument("geometry", help="the geometry document (JSON)")
    mesh.add_argument("-o", "--output", required=True, help="output file")
    from .io import FORMATS

    mesh.add_argument("--format", choices=sorted(FORMATS),
                      help="output format (default: from the output's extension)")
    mesh.add_argument("--engine", choices=["frod", "triangle"], default="frod")
    mesh.add_argument("--report", help="write the quality report (JSON) here")
    mesh.add_argument("--preview", help="also write an SVG picture of the mesh here")
    mesh.add_argument("--max-triangles", type=_positive_int, metavar="N",
                      help="fail (exit code 2) instead of making a mesh of more than N "
                           "triangles; the stretched layers are estimated before they are "
                           "built (default: no limit)")
    sub.add_parser("serve", help="run the HTTP service", add_help=False)
    sub.add_parser("worker", help="run a distributed-queue worker", add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ("serve", "worker"):
        # The service lives in its own package; the mesher core does not import it otherwise.
        from service import cli as service_cli

        run = service_cli.run_serve if argv[0] == "serve" else service_cli.run_worker
        return run(argv[1:])
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    return _mesh_command(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
