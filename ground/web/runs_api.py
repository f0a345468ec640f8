"""The Runs page's JSON and downloads, over the catalog of ``logs list`` through the same
functions (``ground.analysis.run_views``): ``/api/runs`` is ``logs list --json``,
``/api/runs/ID`` is
``logs show --json``, ``/api/compare`` is ``logs compare --json`` (plus its text table)."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any

from starlette.background import BackgroundTask
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Route

from ground.analysis.run_traces import run_tlog
from ground.analysis.run_views import export_run_csv, find_run, run_report, run_rows
from ground.commands.common import finite
from ground.errors import GcsError, InputError
from ground.runlog import RunCatalog, RunLogError

MAX_LISTED = 500
MAX_COMPARED = 12


def _json(doc: Any, status: int = 200) -> JSONResponse:
    return JSONResponse(finite(doc), status_code=status)


def _error(exc: GcsError) -> JSONResponse:
    return _json({"error": exc.message}, 404 if "no run" in exc.message else
                 400 if isinstance(exc, InputError) else 422)


def _catalog(path: Path) -> RunCatalog:
    try:
        return RunCatalog(path)
    except RunLogError as exc:
        raise GcsError(str(exc)) from exc


def list_doc(path: Path, limit: int) -> list[dict[str, Any]]:
    with _catalog(path) as catalog:
        return run_rows(catalog.list(limit))


def show_doc(path: Path, run_id: str) -> dict[str, Any]:
    with _catalog(path) as catalog:
        return find_run(catalog, run_id).to_json()


def report_doc(path: Path, run_id: str) -> dict[str, Any]:
    """The run's indicators and the paper's for its experiment and controller (or None)."""
    from paper.tables import paper_results

    with _catalog(path) as catalog:
        run = find_run(catalog, run_id)
    report = run_report(run)
    paper = paper_results().get((run.experiment or 0, run.controller or ""))
    return {"run": run.to_json(), "report": report, "paper": paper}


def trace_doc(path: Path, run_id: str) -> dict[str, Any]:
    """The run as telemetry saw it (t from the start, x from the start position) and the
    times it reached the paper's course features."""
    from ground.analysis.run_traces import traced_run
    from ground.analysis.telemetry import TelemetryError, feature_times_s
    from paper.course import PAPER_FEATURES

    with _catalog(path) as catalog:
        run = find_run(catalog, run_id)
    try:
        traced = traced_run(run)
    except TelemetryError as exc:
        raise GcsError(f"run {run.id}: no trace: {exc}") from exc
    tr = traced.trace
    features = dict(PAPER_FEATURES) if run.experiment in (1, 2, 3) else {}
    return {"run_id": run.id, "controller": run.controller, "experiment": run.experiment,
            "t_s": tr.t_s.tolist(), "x_m": tr.x_m.tolist(), "x_ref_m": tr.x_ref_m.tolist(),
            "v_m_s": list(map(float, traced.vx_m_s)), "phi_rad": tr.phi_rad.tolist(),
            "phi_ref_rad": tr.phi_ref_rad.tolist(), "tau_nm": tr.torque_nm.tolist(),
            "features_m": features, "feature_times_s": feature_times_s(tr, features)}


def compare_doc(path: Path, run_ids: list[str]) -> dict[str, Any]:
    from ground.analysis.telemetry import compare, compare_table

    if not 1 <= len(run_ids) <= MAX_COMPARED:
        raise InputError(f"compare 1 to {MAX_COMPARED} runs (?run=ID&run=ID)")
    with _catalog(path) as catalog:
        reports = [run_report(find_run(catalog, r)) for r in run_ids]
    return {"runs": run_ids, "rows": compare(reports), "table": compare_table(reports)}


def routes(catalog_path: Path) -> list[Route]:
    """The catalog routes (GET only: nothing here changes the catalog)."""

    async def runs(request: Request) -> Response:
        try:
            limit = min(MAX_LISTED, int(request.query_params.get("limit", MAX_LISTED)))
            return _json(await run_in_threadpool(list_doc, catalog_path, limit))
        except ValueError:
            return _json({"error": "limit must be a whole number"}, 400)
        except GcsError as exc:
            return _error(exc)

    def one(build: Any) -> Any:
        async def endpoint(request: Request) -> Response:
            try:
                return _json(await run_in_threadpool(build, catalog_path,
                                                     request.path_params["run_id"]))
            except GcsError as exc:
                return _error(exc)
        return endpoint

    async def tlog(request: Request) -> Response:
        try:
            run = await run_in_threadpool(_find, catalog_path, request.path_params["run_id"])
            path = run_tlog(run)
        except GcsError as exc:
            return _error(exc)
        return FileResponse(path, filename=path.name, media_type="application/octet-stream")

    async def csv(request: Request) -> Response:
        folder = Path(tempfile.mkdtemp(prefix="spherepilot-web-"))
        try:
            run = await run_in_threadpool(_find, catalog_path, request.path_params["run_id"])
            out = await run_in_threadpool(export_run_csv, run, folder / f"{run.id}.csv")
        except GcsError as exc:
            shutil.rmtree(folder, ignore_errors=True)
            return _error(exc)
        return FileResponse(out, filename=out.name, media_type="text/csv",
                            background=BackgroundTask(shutil.rmtree, folder, True))

    async def comparison(request: Request) -> Response:
        try:
            return _json(await run_in_threadpool(compare_doc, catalog_path,
                                                 request.query_params.getlist("run")))
        except GcsError as exc:
            return _error(exc)

    return [Route("/api/runs", runs), Route("/api/compare", comparison),
            Route("/api/runs/{run_id}", one(show_doc)),
            Route("/api/runs/{run_id}/report", one(report_doc)),
            Route("/api/runs/{run_id}/trace", one(trace_doc)),
            Route("/api/runs/{run_id}/tlog", tlog), Route("/api/runs/{run_id}/csv", csv)]


def _find(path: Path, run_id: str) -> Any:
    with _catalog(path) as catalog:
        return find_run(catalog, run_id)
