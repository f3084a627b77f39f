"""A small JSON interface of the design server (for scripts, the benchmark and the tests).

* ``GET /api/health``: ``{"ok": true, "tabs": N, "pending": M}``;
* ``GET /api/evaluate?poles=C2&plane=x1x2&grid=41[&map=1]``: K, the numbers and the region-map counts
  (``map=1`` adds the classes, rows from the lowest y: 0 fell, 1 held, 2 caught), and ``seconds``;
* ``GET /api/response?poles=C2&x0=0,0.3,0,0``: verdict, MP, peak |u|, settling time.

The work runs on the server's compute thread, never on the request thread.  Bad input gives HTTP 400
with ``{"error": "..."}``.

Every response is strict JSON (RFC 8259, what a browser's ``JSON.parse`` accepts): a value that is not a
finite number (the peak voltage of a run that blew up, say) is sent as ``null``, and the response then
names it in ``"non_finite": ["peak_abs_u", ...]`` (absent when every number is finite).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import math
import uuid
from typing import TYPE_CHECKING

import numpy as np
import tornado.web

from ..errors import InputError
from .engine import CAUGHT, FELL, HELD, check_grid, parse_pole_text

if TYPE_CHECKING:
    from typing import Any

    from .app import Registry
    from .engine import Engine, Worker

TIMEOUT_S = 120.0


def _finite(v):
    return None if v is None or not math.isfinite(v) else float(v)


def strict_json(obj: Any) -> str:
    """``obj`` as strict JSON: non-finite floats become ``null`` and are listed under ``"non_finite"``
    (dotted paths); ``json.dumps(..., allow_nan=False)`` guarantees no ``NaN``/``Infinity`` slips through."""
    bad: list[str] = []

    def clean(v, path):
        if isinstance(v, dict):
            return {k: clean(x, f"{path}.{k}" if path else str(k)) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x, f"{path}[{i}]") for i, x in enumerate(v)]
        if isinstance(v, np.ndarray):
            return clean(v.tolist(), path)
        if isinstance(v, bool | np.bool_):
            return bool(v)
        if isinstance(v, int | np.integer):
            return int(v)
        if isinstance(v, float | np.floating):
            if not math.isfinite(float(v)):
                bad.append(path)
                return None
            return float(v)
        return v

    out = clean(obj, "")
    if bad and isinstance(out, dict):
        out["non_finite"] = bad[:20] + ([f"... {len(bad) - 20} more"] if len(bad) > 20 else [])
    return json.dumps(out, allow_nan=False)


class _Base(tornado.web.RequestHandler):
    def initialize(self, engine, worker, registry):
        self.engine, self.worker, self.registry = engine, worker, registry

    def set_default_headers(self):
        self.set_header("Content-Type", "application/json")
        self.set_header("Cache-Control", "no-store")

    def write_error(self, status_code, **kwargs):
        self.finish(strict_json({"error": self._reason}))

    def reply(self, obj, status=200):
        self.set_status(status)
        self.finish(strict_json(obj))

    def arg(self, name, default=None, limit=500):
        v = self.get_query_argument(name, default)
        if v is not None and len(v) > limit:
            raise InputError(f"the argument {name} is too long")
        return v

    async def on_worker(self, fn):
        fut: concurrent.futures.Future = concurrent.futures.Future()

        def done(result, error):
            if error is not None:
                fut.set_exception(error)
            else:
                fut.set_result(result)

        self.worker.submit(("api", uuid.uuid4().hex), fn, done, priority=1)
        return await asyncio.wait_for(asyncio.wrap_future(fut), TIMEOUT_S)

    async def guarded(self, coro_fn):
        try:
            await coro_fn()
        except InputError as exc:
            self.reply({"error": str(exc)}, 400)
        except asyncio.TimeoutError:
            self.reply({"error": "the computation took too long"}, 503)


class HealthHandler(_Base):
    def get(self) -> None:
        self.reply({"ok": True, "tabs": self.registry.count(), "pending": self.worker.pending()})


class EvaluateHandler(_Base):
    async def get(self) -> None:
        async def work():
            poles = parse_pole_text(self.arg("poles", "C2"), self.engine.settings.optimized_path)
            plane = self.arg("plane", "x1x2", 10)
            n = check_grid(self.arg("grid", "41", 12))
            want_map = self.arg("map", "0", 2) == "1"
            r = await self.on_worker(lambda: self.engine.evaluate(poles, plane, n))
            out = {
                "poles": [[float(z.real), float(z.imag)] for z in r.poles],
                "K": [float(k) for k in r.K],
                "plane": r.plane,
                "grid": r.n,
                "numbers": r.numbers,
                "counts": {"caught": int((r.classes == CAUGHT).sum()),
                           "held_not_caught": int((r.classes == HELD).sum()),
                           "fell": int((r.classes == FELL).sum())},
                "seconds": r.seconds,
            }
            if want_map:
                out["classes"] = np.asarray(r.classes).tolist()
            self.reply(out)

        await self.guarded(work)


class ResponseHandler(_Base):
    async def get(self) -> None:
        async def work():
            poles = parse_pole_text(self.arg("poles", "C2"), self.engine.settings.optimized_path)
            text = self.arg("x0", "0,0.3,0,0", 200)
            try:
                x0 = [float(v) for v in text.split(",")]
            except ValueError:
                raise InputError(f"x0 needs 4 comma-separated numbers, got {text!r}") from None
            if len(x0) != 4 or not all(math.isfinite(v) for v in x0):
                raise InputError(f"x0 needs 4 comma-separated finite numbers, got {text!r}")
            r = await self.on_worker(lambda: self.engine.response(poles, x0))
            self.reply({"K": [float(k) for k in r.K], "x0": x0, "held": r.held, "caught": r.caught, "mp": r.mp,
                        "peak_abs_u": r.peak_u, "settling_time": _finite(r.settling), "seconds": r.seconds,
                        "fell_at_s": r.fell_at})

        await self.guarded(work)


def api_routes(engine: Engine, worker: Worker, registry: Registry) -> list[tuple[str, type, dict]]:
    kw = dict(engine=engine, worker=worker, registry=registry)
    return [
        (r"/api/health", HealthHandler, kw),
        (r"/api/evaluate", EvaluateHandler, kw),
        (r"/api/response", ResponseHandler, kw),
    ]
