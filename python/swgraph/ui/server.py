"""The viewer's server: a local aiohttp app over one graph file and its cache.

Every request needs the token the server printed (in the URL's `token`, the `X-Swgraph-Token` header, or the
cookie the page gets). One compute at a time: a run, or a frame the viewer asked for that the cache lacks.
Runs queue: a correction made while a run waits is taken by that run, one made during a run starts another
after it. The API is in the README (`swgraph ui`)."""
import asyncio
import json
import os
import re
import secrets
import threading
import time

import cv2
import numpy as np
from aiohttp import web

from ..corrections import key_pose, parse_pose, pose_document, pose_keys, skeleton_of, unkey_pose
from ..errors import GraphError, NotComputed
from ..graph import open_cache, shown_path
from ..graphfile import load
from .. import srgb
from . import paint

STATIC = os.path.join(os.path.dirname(__file__), "static")
NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
COOKIE = "swgraph_token"


class Session:
    """One graph file, its cache, and the queue of runs."""

    def __init__(self, graph_path, cache_dir=None, jobs=0):
        self.path = os.path.abspath(graph_path)
        self.jobs = jobs
        self._graph, self._stamp = None, None
        self._graph_lock = threading.Lock()
        g = self.graph()  # a graph that does not load is the command's error, before anything is served
        self.cache = open_cache(cache_dir or g.default_cache_dir())
        self.compute = threading.Lock()  # one compute at a time
        self.edit = threading.Lock()  # one edit of the graph file at a time
        self.cond = threading.Condition()
        self.next_id, self.pending, self.running, self.last = 0, None, None, None
        self.listeners = set()  # (event loop, asyncio.Queue) per open event stream
        self.progress = None
        threading.Thread(target=self._work, name="swgraph-ui-runs", daemon=True).start()

    def graph(self):
        """The graph as the file says now (loaded again when the file changes)."""
        with self._graph_lock:
            st = os.stat(self.path)
            stamp = (st.st_mtime_ns, st.st_size, st.st_ino)
            if stamp != self._stamp:
                g = load(self.path)
                g.resolve_range()
                self._graph, self._stamp = g, stamp
            return self._graph

    # ---- runs ---------------------------------------------------------------------------------------------
    def request_run(self):
        """Queue a run of the graph's outputs; the id of the run that will take this request."""
        with self.cond:
            if self.pending is None:
                self.next_id += 1
                self.pending = self.next_id
                self.cond.notify()
            run = self.pending
        self.publish("state", self.state())
        return run

    def state(self):
        with self.cond:
            return {"running": self.running, "queued": self.pending, "last": self.last, "progress": self.progress}

    def busy(self):
        with self.cond:
            return self.running is not None or self.pending is not None

    def wait_idle(self, timeout=None):
        """Block until no run is running or queued (tests, scripts)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self.cond:
            while self.running is not None or self.pending is not None:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self.cond.wait(left)
        return True

    def _work(self):
        while True:
            with self.cond:
                while self.pending is None:
                    self.cond.wait()
                run, self.pending, self.running = self.pending, None, self.pending
                self.progress = None
            self.publish("state", self.state())
            started = time.monotonic()
            last_sent = [0.0]

            def progress(node, frame, done, total, cached):
                elapsed = time.monotonic() - started
                rate = done / elapsed if elapsed > 0 else 0.0
                p = {"run": run, "node": node, "frame": frame, "done": done, "total": total, "cached": cached,
                     "rate": rate, "eta": (total - done) / rate if rate > 0 else None}
                with self.cond:
                    self.progress = p
                now = time.monotonic()
                if now - last_sent[0] >= 0.1 or done == total:  # a page needs ten a second at most
                    last_sent[0] = now
                    self.publish("progress", p)

            result = {"run": run}
            try:
                with self.compute:
                    report = self.graph().run(cache=self.cache, jobs=self.jobs, progress=progress)
                result.update(ok=True, seconds=report["seconds"], nodes=report["nodes"])
            except GraphError as e:
                result.update(ok=False, error=str(e))
            except Exception as e:  # a run's failure is the page's to show, not the server's end
                result.update(ok=False, error=f"{type(e).__name__}: {e}")
            with self.cond:
                self.running, self.last = None, result
                self.cond.notify_all()
            self.publish("done", result)
            self.publish("state", self.state())

    def publish(self, event, data):
        for loop, q in list(self.listeners):
            loop.call_soon_threadsafe(q.put_nowait, (event, data))

    # ---- values -------------------------------------------------------------------------------------------
    def value(self, port, frame):
        """A value from the cache; computed (one at a time) where the cache lacks it and no run is on it."""
        g = self.graph()
        try:
            return g.value(port, frame, cache=self.cache, cached_only=True)
        except NotComputed:
            if self.busy():
                raise
        with self.compute:
            return g.value(port, frame, cache=self.cache)

    def computed_prefix(self, port, frames):
        """The values of a sequential output over the longest run of frames from the first that the cache holds
        (a run computes them in order)."""
        g = self.graph()
        engine = g.engine(self.cache)
        node, output = port.split(".", 1)
        lo, hi, best = 0, len(frames), []
        while lo < hi:  # the longest prefix held, found by halving: each try one engine request
            mid = (lo + hi + 1) // 2
            try:
                best = engine.values(node, output, frames[:mid], 0, True)
                lo = mid
            except NotComputed:
                hi = mid - 1
        return best


def preview_png(image, channel=None):
    """An Image as 8-bit PNG bytes: RGB through the sRGB encoding; one channel (a matte, a depth) as grey, a
    channel outside 0..1 (depth) scaled by its largest value."""
    px = image.full()
    names = list(image.channels)
    if px.ndim == 2:
        px = px[..., None]
    if channel is not None:
        if channel not in names:
            raise KeyError(f"no channel '{channel}' (it has {', '.join(names)})")
        c = px[..., names.index(channel)]
        if channel not in ("R", "G", "B", "A"):
            c = np.nan_to_num(c, nan=0.0, posinf=0.0, neginf=0.0)
            top = float(np.abs(c).max())
            c = c / top if top > 1 else c
        out = (np.clip(c, 0, 1) * 255 + 0.5).astype(np.uint8)
    elif all(n in names for n in "RGB"):
        out = srgb.encode8(np.nan_to_num(px[..., [names.index(n) for n in "BGR"]], nan=0.0))
    else:
        c = px[..., names.index("A") if "A" in names else 0]
        out = (np.clip(np.nan_to_num(c), 0, 1) * 255 + 0.5).astype(np.uint8)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(out))  # OpenCV's defaults: faster than level 1 (docs/ui.md)
    return buf.tobytes()


# ---- the app --------------------------------------------------------------------------------------------------
def error(status, message):
    return web.json_response({"error": message}, status=status)


def make_app(session, token):
    routes = web.RouteTableDef()

    @web.middleware
    async def require_token(request, handler):
        given = request.query.get("token") or request.headers.get("X-Swgraph-Token") or request.cookies.get(COOKIE)
        if not given or not secrets.compare_digest(given, token):
            return error(403, "forbidden: open the URL `swgraph ui` printed (it carries the token)")
        try:
            return await handler(request)
        except web.HTTPException:
            raise
        except RequestError as e:
            return error(e.status, e.message)
        except GraphError as e:
            return error(400, str(e))

    async def blocking(fn, *args):
        return await asyncio.get_running_loop().run_in_executor(None, fn, *args)

    def graph():
        try:
            return session.graph()
        except GraphError as e:
            raise RequestError(409, f"the graph file does not load: {e}") from None

    def node_of(request, kind=None):
        name = request.match_info["node"]
        if not NAME.match(name):
            raise RequestError(400, f"'{name}' is not a node name")
        g = graph()
        if name not in g.nodes:
            raise RequestError(404, f"the graph has no node '{name}'")
        if kind and g.nodes[name].type != kind:
            raise RequestError(400, f"'{name}' is a {g.nodes[name].type}, not a {kind} node")
        return g, name

    def frame_of(request, g):
        try:
            frame = int(request.match_info["frame"])
        except ValueError:
            raise RequestError(400, f"'{request.match_info['frame']}' is not a frame number") from None
        first, last = g.range
        if not first <= frame <= last:
            raise RequestError(400, f"frame {frame} is outside the graph's frames {first}-{last}")
        return frame

    @routes.get("/")
    async def index(request):
        r = web.FileResponse(os.path.join(STATIC, "index.html"))
        r.set_cookie(COOKIE, token, httponly=True, samesite="Strict")
        return r

    @routes.get("/favicon.ico")
    async def favicon(request):
        return web.Response(status=204)

    @routes.get("/static/{name}")
    async def static(request):
        name = request.match_info["name"]
        if name not in ("app.js", "style.css"):
            raise RequestError(404, f"no file '{name}'")
        return web.FileResponse(os.path.join(STATIC, name))

    @routes.get("/api/graph")
    async def api_graph(request):
        g = graph()
        types = g._types
        nodes, images, tracks = {}, [], {}
        for name, n in g.nodes.items():
            outs = [{"name": o["name"], "type": o["type"]} for o in types[n.type]["outputs"]]
            nodes[name] = {"type": n.type, "outputs": outs,
                           "inputs": {k: str(c) for k, c in n.inputs.items()}}
            images += [f"{name}.{o['name']}" for o in outs if o["type"] == "Image"]
            if n.type == "Track":
                sk = skeleton_of(g, name)
                tracks[name] = {"skeleton": {"name": sk.name, "links": [{"name": l.name, "parent": l.parent}
                                                                          for l in sk.links]},
                                "keys": pose_keys(g, name),
                                "image": str(n.inputs["image"]) if "image" in n.inputs else None}
        paints = [name for name, n in g.nodes.items() if n.type == "DepthPaint" and n.params.get("script")]
        return web.json_response({"file": shown_path(session.path), "range": list(g.range), "nodes": nodes,
                                  "images": images, "tracks": tracks, "paints": paints, "outputs": g.output_nodes(),
                                  "defaults": default_views(g), "run": session.state()})

    @routes.get(r"/api/image/{node}/{output}/{frame}.png")
    async def api_image(request):
        g, name = node_of(request)
        output = request.match_info["output"]
        outs = {o["name"]: o["type"] for o in g._types[g.nodes[name].type]["outputs"]}
        if output not in outs:
            raise RequestError(404, f"node '{name}' has no output '{output}'")
        if outs[output] != "Image":
            raise RequestError(400, f"{name}.{output} is a {outs[output]}, not an image")
        frame = frame_of(request, g)
        channel = request.query.get("channel")

        def make():
            try:
                v = session.value(f"{name}.{output}", frame)
            except NotComputed:
                raise RequestError(409, f"{name}.{output} at frame {frame} is not computed yet (a run is on it)")
            try:
                return preview_png(v, channel)
            except KeyError as e:
                raise RequestError(400, f"{name}.{output}: {e.args[0]}") from None
        return web.Response(body=await blocking(make), content_type="image/png",
                            headers={"Cache-Control": "no-store"})

    @routes.get(r"/api/pose/{node}/{frame}")
    async def api_pose(request):
        g, name = node_of(request, "Track")
        frame = frame_of(request, g)

        def get():
            try:
                return session.value(f"{name}.pose", frame)
            except NotComputed:
                raise RequestError(409, f"{name}.pose at frame {frame} is not computed yet (a run is on it)")
        pose = await blocking(get)
        doc = pose_document(pose, skeleton_of(g, name), frame)
        doc["keyed"] = frame in pose_keys(g, name)
        return web.json_response(doc)

    @routes.put(r"/api/pose/{node}/{frame}")
    async def api_put_pose(request):
        g, name = node_of(request, "Track")
        frame = frame_of(request, g)
        try:
            body = await request.json()
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise RequestError(400, "the body is not JSON (a pose in the `swgraph pose` format)") from None
        pose = parse_pose(body, skeleton_of(g, name), "pose")

        def edit():
            with session.edit:
                key_pose(session.path, name, frame, pose)
        await blocking(edit)
        return web.json_response({"keyed": frame, "run": session.request_run()})

    @routes.delete(r"/api/pose/{node}/{frame}")
    async def api_delete_pose(request):
        g, name = node_of(request, "Track")
        frame = frame_of(request, g)
        if frame not in pose_keys(g, name):
            raise RequestError(404, f"no pose key on '{name}' at frame {frame}")

        def edit():
            with session.edit:
                unkey_pose(session.path, name, frame)
        await blocking(edit)
        return web.json_response({"removed": frame, "run": session.request_run()})

    @routes.get(r"/api/flags/{node}")
    async def api_flags(request):
        g, name = node_of(request, "Track")
        frames = list(range(g.range[0], g.range[1] + 1))

        def get():
            out = {}
            for output in ("flagged", "auto_restart"):
                vals = session.computed_prefix(f"{name}.{output}", frames)
                out[output] = [float(v) for v in vals] + [None] * (len(frames) - len(vals))
            return out
        out = await blocking(get)
        out.update(first=frames[0], keys=pose_keys(g, name))
        return web.json_response(out)

    @routes.get(r"/api/paint/{node}")
    async def api_paint(request):
        g, name = node_of(request, "DepthPaint")
        path = paint.script_path(g, name)
        base, ops = paint.read_script(path)
        image = g.nodes[name].inputs.get("image")
        return web.json_response({"script": shown_path(path), "base": base, "ops": ops,
                                  "image": f"{image.node}.{image.output}" if image else None,
                                  "sides": f"{name}.sides", "layer": f"{name}.layer"})

    @routes.put(r"/api/paint/{node}")
    async def api_put_paint(request):
        g, name = node_of(request, "DepthPaint")
        path = paint.script_path(g, name)
        try:
            body = await request.json()
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise RequestError(400, "the body is not JSON ({\"ops\": [...], \"base\": depth})") from None
        if not isinstance(body, dict) or "ops" not in body:
            raise RequestError(400, "the body is {\"ops\": [...]} (and \"base\" to change the base depth)")
        try:
            text = paint.edited_text(path, body.get("base"), body["ops"])
        except GraphError as e:
            raise RequestError(400, f"{shown_path(path)}: {e.message}") from None

        def check_and_write():
            # The node itself judges the new script (every op's keys, depths, regions) before the file changes.
            trial = load(session.path)
            trial.resolve_range()
            trial.nodes[name].set("script", "")
            trial.nodes[name].set("script_text", text)
            try:
                trial.value(f"{name}.layer", trial.range[0], cache=open_cache(None))
            except GraphError as e:
                raise RequestError(400, e.message.replace("script_text", shown_path(path))) from None
            with session.edit:
                paint.write_text_atomic(path, text)
        await blocking(check_and_write)
        return web.json_response({"written": shown_path(path), "run": session.request_run()})

    @routes.post("/api/run")
    async def api_run(request):
        return web.json_response({"run": session.request_run()})

    @routes.get("/api/run")
    async def api_run_state(request):
        return web.json_response(session.state())

    @routes.get("/api/events")
    async def api_events(request):
        resp = web.StreamResponse(headers={"Content-Type": "text/event-stream", "Cache-Control": "no-store"})
        await resp.prepare(request)
        q = asyncio.Queue()
        listener = (asyncio.get_running_loop(), q)
        session.listeners.add(listener)
        try:
            await resp.write(f"event: state\ndata: {json.dumps(session.state())}\n\n".encode())
            while True:
                try:
                    event, data = await asyncio.wait_for(q.get(), timeout=15)
                    await resp.write(f"event: {event}\ndata: {json.dumps(data)}\n\n".encode())
                except asyncio.TimeoutError:
                    await resp.write(b": still here\n\n")  # keeps proxies and the browser from timing out
        except (ConnectionResetError, asyncio.CancelledError):
            pass
        finally:
            session.listeners.discard(listener)
        return resp

    app = web.Application(middlewares=[require_token])
    app.add_routes(routes)
    return app


class RequestError(Exception):
    def __init__(self, status, message):
        super().__init__(message)
        self.status, self.message = status, message


def default_views(g):
    """What the viewer shows first: the image a Track follows, its matte, and the final matte (a Write's
    image that is a SplineRefine's, else the first SplineRefine's matte)."""
    base, overlays = None, []
    track = next((n for n in g.nodes.values() if n.type == "Track"), None)
    if track is not None and "image" in track.inputs:
        base = f"{track.inputs['image'].node}.{track.inputs['image'].output}"
        overlays.append(f"{track.name}.matte")
    refines = {n.name for n in g.nodes.values() if n.type == "SplineRefine"}
    final = next((str(n.inputs["image"]).split("@")[0] for n in g.nodes.values() if n.type == "Write" and
                  "image" in n.inputs and n.inputs["image"].node in refines), None)
    if final is None and refines:
        final = f"{sorted(refines)[0]}.matte"
    if final:
        overlays.append(final)
    if base is None:
        base = next((f"{n.name}.image" for n in g.nodes.values() if n.type in ("Read", "Synth")), None)
    return {"base": base, "overlays": overlays}


class Server:
    """The app served from a thread of its own: start() returns the URL (with the token)."""

    def __init__(self, graph_path, host="127.0.0.1", port=8765, cache=None, jobs=0):
        self.session = Session(graph_path, cache, jobs)
        self.token = secrets.token_urlsafe(24)
        self.host, self.port = host, port
        self._loop = None
        self._ready = threading.Event()
        self._error = None

    def start(self):
        threading.Thread(target=self._serve, name="swgraph-ui", daemon=True).start()
        self._ready.wait()
        if self._error:
            raise self._error
        return self.url

    @property
    def base(self):
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    @property
    def url(self):
        return f"{self.base}/?token={self.token}"

    def _serve(self):
        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)
        runner = web.AppRunner(make_app(self.session, self.token), access_log=None)
        try:
            loop.run_until_complete(runner.setup())
            site = web.TCPSite(runner, self.host, self.port)
            loop.run_until_complete(site.start())
            self.port = site._server.sockets[0].getsockname()[1]  # the port given, or the one chosen for 0
        except OSError as e:
            self._error = GraphError(f"cannot listen on {self.host}:{self.port}: {e.strerror}", port="--port")
            self._ready.set()
            return
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            loop.run_until_complete(runner.cleanup())
            loop.close()

    def stop(self):
        if self._loop is not None:
            self._loop.call_soon_threadsafe(self._loop.stop)
