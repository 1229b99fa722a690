#!/usr/bin/env python3
"""elevate3d GPU worker: serves FLUX.1-Depth-dev and Marigold-E2E normals over the Open Inference
Protocol (KServe v2 REST), the tensor contract of issue 8 (see contract.py).

Endpoints:
  GET  /v2/health/live, /v2/health/ready      200 {"live"|"ready": true}
  GET  /v2                                    server metadata, with the queue's state
  GET  /v2/models/{name}[/versions/1]         model metadata (inputs/outputs, dtypes, shapes)
  GET  /v2/models/{name}[/versions/1]/ready   200 {"name": ..., "ready": true}
  POST /v2/models/{name}[/versions/1]/infer   inference, JSON or binary tensor extension
Errors are JSON {"error": "..."} with a 4xx status for a bad request (400 malformed, 404 unknown
model or path, 405 method, 411 no Content-Length, 413 body too large) and 500 when a model fails.

Under load (issue 19): at most --slots inference calls run at once (1 for the real models, which
share one GPU) and at most --max-queue more wait for a slot. A call beyond them is answered 503
with Retry-After at once, and so is one that waited --request-timeout seconds without a slot.
Both refusals, and 413 for a Content-Length above --max-body-bytes, are sent from the headers
before any body byte is read; the body is then read and dropped when it is within DRAIN_LIMIT of
the limit (the connection stays usable), else the connection is closed. A connection that makes
no progress for --io-timeout seconds is dropped.

Only the standard library's http.server and numpy are needed for the server and the stand-in
models (--stand-in); the real models (models_flux.py, models_marigold.py) are imported only
without --stand-in and need torch, diffusers and a GPU (requirements.txt).
"""

import argparse
import hashlib
import hmac
import json
import math
import os
import signal
import socket
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import contract  # noqa: E402
import protocol  # noqa: E402
from protocol import ProtocolError  # noqa: E402

SERVER_NAME = "elevate3d-flux-worker"
SERVER_VERSION = "1.0"
# After a refusal sent before the body (413, 503), a body of at most this many bytes is still
# read and dropped, so that a client that writes its whole body before reading sees the answer
# instead of a reset connection, and the connection stays usable; a larger one closes it.
DRAIN_LIMIT = 64 << 20


class Gate:
    """The bounded request queue: at most `slots` inference calls run at once, at most `queue`
    more wait. Retry-After for a refused call: the expected wait until a slot frees for it, from
    the mean duration of the calls so far (moving average, weight 0.2 on the newest):
    ceil(mean * (waiting + 1) / slots) seconds, at least 1 and at most 60."""

    def __init__(self, slots, queue):
        if slots < 1 or queue < 0:
            raise SystemExit(f"--slots must be >= 1 and --max-queue >= 0 (got {slots}, {queue})")
        self.slots, self.queue = slots, queue
        self.cond = threading.Condition()
        self.running = self.waiting = 0
        self.mean = 0.0
        self.completed = 0
        self.refused = self.timed_out = 0

    def enter(self):
        """A waiting place for a new call, or False when slots + queue calls hold one."""
        with self.cond:
            if self.running + self.waiting >= self.slots + self.queue:
                self.refused += 1
                self.cond.notify_all()
                return False
            self.waiting += 1
            return True

    def acquire(self, timeout):
        """Waits up to `timeout` seconds for a slot; on False the caller still holds its waiting
        place and must leave(False)."""
        with self.cond:
            if not self.cond.wait_for(lambda: self.running < self.slots, timeout):
                self.timed_out += 1
                self.cond.notify_all()
                return False
            self.waiting -= 1
            self.running += 1
            return True

    def leave(self, ran, seconds=0.0):
        with self.cond:
            if ran:
                self.running -= 1
                self.completed += 1
                self.mean = seconds if self.completed == 1 else 0.8 * self.mean + 0.2 * seconds
            else:
                self.waiting -= 1
            self.cond.notify()

    def hold_until_turned_away(self, seen, timeout):
        """The `slow` fault's hold: returns once more than `seen` calls were refused or timed out,
        or after `timeout` seconds."""
        with self.cond:
            self.cond.wait_for(lambda: self.refused + self.timed_out > seen, timeout)

    def turned_away(self):
        with self.cond:
            return self.refused + self.timed_out

    def state(self):
        """The queue now, for the server metadata (GET /v2): what an operator watches."""
        with self.cond:
            return {"slots": self.slots, "max_queue": self.queue, "running": self.running,
                    "waiting": self.waiting, "refused": self.refused,
                    "timed_out": self.timed_out, "completed": self.completed,
                    "mean_call_seconds": round(self.mean, 6)}

    def retry_after(self):
        with self.cond:
            return int(min(60, max(1, math.ceil(self.mean * (self.waiting + 1) / self.slots))))

    def busy_message(self, retry_after):
        with self.cond:
            return (f"worker busy: {self.running} call(s) running and {self.waiting} waiting "
                    f"(--slots {self.slots}, --max-queue {self.queue}); retry after "
                    f"{retry_after} s")


class Recorder:
    """--record DIR: one JSON line per velocity call in DIR/velocity.jsonl (call number, sigma,
    tokens, K, whether the text came by prompt id, and the SHA-256 of the depth-control half of
    hidden_states), each distinct control tensor once as DIR/control_<sha[:16]>.f32 (float32
    little-endian, N x 4C), so that a test can check what the loop sent (issue 14)."""

    def __init__(self, folder):
        self.folder = folder
        os.makedirs(folder, exist_ok=True)
        self.lock = threading.Lock()
        self.calls = 0

    def velocity(self, inputs, channels4):
        import numpy as np

        hidden = inputs["hidden_states"][0]
        control = None
        if hidden.shape[1] == 2 * channels4:
            raw = np.ascontiguousarray(hidden[:, channels4:], dtype="<f4").tobytes()
            control = hashlib.sha256(raw).hexdigest()
        with self.lock:
            self.calls += 1
            entry = {"call": self.calls, "sigma": float(inputs["timestep"][0]),
                     "tokens": int(hidden.shape[0]), "k": int(hidden.shape[1]),
                     "prompt_id": "prompt_id" in inputs, "control": control}
            if control is not None:
                path = os.path.join(self.folder, f"control_{control[:16]}.f32")
                if not os.path.exists(path):
                    with open(path + ".tmp", "wb") as out:
                        out.write(raw)
                    os.replace(path + ".tmp", path)
            with open(os.path.join(self.folder, "velocity.jsonl"), "a") as out:
                out.write(json.dumps(entry) + "\n")


class Fault:
    """--fault MODEL:AFTER:MODE[:COUNT]: after AFTER answered calls to MODEL, the next COUNT calls
    (default: every later call) fail with MODE, to test a client's fault handling: 500 or 503
    (an error answer; 503 with Retry-After: 1), hang (no answer: the client's timeout), exit (the
    process dies mid-request, like a killed worker), shape (an output of the wrong shape), dtype
    (INT32 instead of FP32), nan (NaN values, binary outputs), slow (the call holds its slot until
    the queue turns another call away, refused or timed out, at most 30 s, then answers normally:
    fills the queue for the load tests without a guess about timing)."""

    MODES = ("500", "503", "hang", "exit", "shape", "dtype", "nan", "slow")

    def __init__(self, spec):
        parts = spec.split(":")
        if len(parts) not in (3, 4) or parts[2] not in self.MODES:
            raise SystemExit(f"--fault {spec!r}: expected MODEL:AFTER:MODE[:COUNT] with MODE one "
                             f"of {', '.join(self.MODES)}")
        self.model, self.mode = parts[0], parts[2]
        try:
            self.after = int(parts[1])
            self.count = int(parts[3]) if len(parts) == 4 else None
        except ValueError:
            raise SystemExit(f"--fault {spec!r}: AFTER and COUNT are integers") from None
        self.seen = 0
        self.lock = threading.Lock()

    def fires(self, model):
        if model != self.model:
            return False
        with self.lock:
            self.seen += 1
            n = self.seen - self.after
            return n > 0 and (self.count is None or n <= self.count)


class Worker:
    """The served models plus what the handlers share: the size limit and the request queue."""

    def __init__(self, models, max_body_bytes, gate, request_timeout, quiet, token=None,
                 recorder=None, fault=None):
        self.models = models
        self.recorder = recorder
        self.fault = fault
        # When set, every request but the health checks needs "Authorization: Bearer <token>".
        self.token = token
        self.max_body_bytes = max_body_bytes
        self.gate = gate
        self.request_timeout = request_timeout
        self.quiet = quiet


class Answered(Exception):
    """The response has been sent (a refusal before the body); nothing more to answer."""


def _split_model_path(parts):
    """parts after /v2/models: [name] or [name, versions, v] plus an optional action."""
    if not parts or not parts[0]:
        return None
    name, rest = parts[0], parts[1:]
    if len(rest) >= 2 and rest[0] == "versions":
        if rest[1] != "1":
            raise ProtocolError(404, f"model '{name}' has only version 1, not '{rest[1]}'")
        rest = rest[2:]
    if len(rest) > 1:
        return None
    return name, (rest[0] if rest else "")


class Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    server_version = f"{SERVER_NAME}/{SERVER_VERSION}"
    # A client that stops sending mid-request is dropped after this many seconds (--io-timeout).
    timeout = 120

    def setup(self):
        super().setup()
        # Headers and body go out in separate writes; without TCP_NODELAY, Nagle's algorithm
        # and the client's delayed ACK add ~40 ms to every response.
        self.connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    @property
    def worker(self):
        return self.server.worker

    def log_message(self, fmt, *args):
        if not self.worker.quiet:
            sys.stderr.write(f"{self.address_string()} {fmt % args}\n")

    # --- responses -------------------------------------------------------------------------
    def _send(self, status, body, content_type="application/json", extra=None):
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        for key, value in (extra or {}).items():
            self.send_header(key, value)
        if self.close_connection:
            self.send_header("Connection", "close")
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _send_json(self, status, obj):
        self._send(status, json.dumps(obj, separators=(",", ":")).encode("utf-8"))

    def _send_error_json(self, status, message):
        self._send_json(status, {"error": message})

    # --- request body ------------------------------------------------------------------------
    def _body_length(self):
        """The Content-Length, checked; 413 (answered before the body is read) above the limit."""
        if "chunked" in self.headers.get("Transfer-Encoding", "").lower():
            self.close_connection = True
            raise ProtocolError(411, "chunked requests are not supported; send Content-Length")
        length_text = self.headers.get("Content-Length")
        if length_text is None:
            self.close_connection = True
            raise ProtocolError(411, "the request needs a Content-Length header")
        try:
            length = int(length_text)
            if length < 0:
                raise ValueError
        except ValueError:
            self.close_connection = True
            raise ProtocolError(400, f"bad Content-Length {length_text!r}") from None
        if length > self.worker.max_body_bytes:
            self._refuse_unread(length, 413, f"request body of {length} bytes exceeds the limit "
                                f"of {self.worker.max_body_bytes} bytes (--max-body-bytes)")
            raise Answered()
        return length

    def _refuse_unread(self, length, status, message, extra=None):
        """Answers before reading the body, then drops a body within DRAIN_LIMIT (the connection
        stays usable) or closes the connection."""
        if length > DRAIN_LIMIT:
            self.close_connection = True
        self._send(status, json.dumps({"error": message}).encode(), extra=extra)
        if not self.close_connection:
            self._drain(length)

    def _read_body(self, length=None):
        if length is None:
            length = self._body_length()
        # One allocation, filled in place: tensors are decoded from it without another copy.
        body = bytearray(length)
        view = memoryview(body)
        got = 0
        while got < length:
            n = self.rfile.readinto(view[got:])
            if not n:
                self.close_connection = True
                raise ProtocolError(400, f"request body ended after {got} of {length} bytes")
            got += n
        return body

    def _drain(self, length):
        left = length
        while left > 0:
            chunk = self.rfile.read(min(left, 1 << 20))
            if not chunk:
                self.close_connection = True
                return
            left -= len(chunk)

    # --- routing -----------------------------------------------------------------------------
    def _route(self):
        path = self.path.split("?", 1)[0].rstrip("/")
        parts = path.split("/")[1:]  # leading '/'
        if not parts or parts[0] != "v2":
            raise ProtocolError(404, f"no such endpoint '{self.path}'; the API is under /v2")
        return parts[1:]

    def do_GET(self):
        self._handle(self._get)

    def do_HEAD(self):
        self._handle(self._get)

    def do_POST(self):
        self._handle(self._post)

    def do_PUT(self):
        self._handle(self._not_allowed)

    def do_DELETE(self):
        self._handle(self._not_allowed)

    def _not_allowed(self):
        self.close_connection = True
        raise ProtocolError(405, f"method {self.command} is not supported")

    def _check_token(self):
        token = self.worker.token
        if token is None or self.path.split("?", 1)[0].rstrip("/") in ("/v2/health/live",
                                                                         "/v2/health/ready"):
            return
        given = self.headers.get("Authorization", "")
        if not hmac.compare_digest(given.encode(), f"Bearer {token}".encode()):
            if self.command == "POST":
                self._read_body_or_close()
            raise ProtocolError(401, "missing or wrong bearer token (Authorization: Bearer ...)")

    def _handle(self, action):
        try:
            self._check_token()
            action()
        except Answered:
            pass
        except ProtocolError as err:
            self._send_error_json(err.status, err.message)
        except (BrokenPipeError, ConnectionResetError, TimeoutError):
            # The client went away or stalled past `timeout`: nothing can be answered.
            self.close_connection = True
        except Exception as err:  # a model failure must not take the server down
            self._send_error_json(500, f"internal error: {type(err).__name__}: {err}")

    def _model(self, name):
        model = self.worker.models.get(name)
        if model is None:
            raise ProtocolError(404, f"unknown model '{name}'; this worker serves "
                                f"{', '.join(sorted(self.worker.models))}")
        return model

    def _get(self):
        parts = self._route()
        if parts in ([], [""]):
            self._send_json(200, {"name": SERVER_NAME, "version": SERVER_VERSION,
                                  "extensions": ["binary_tensor_data"],
                                  "queue": self.worker.gate.state()})
            return
        if parts == ["health", "live"]:
            self._send_json(200, {"live": True})
            return
        if parts == ["health", "ready"]:
            self._send_json(200, {"ready": True})
            return
        if parts[0] == "models":
            split = _split_model_path(parts[1:])
            if split is not None:
                name, action = split
                model = self._model(name)
                if action == "":
                    self._send_json(200, model.metadata())
                    return
                if action == "ready":
                    self._send_json(200, {"name": name, "ready": True})
                    return
                if action == "infer":
                    raise ProtocolError(405, "inference needs POST")
        raise ProtocolError(404, f"no such endpoint '{self.path}'")

    def _post(self):
        parts = self._route()
        split = _split_model_path(parts[1:]) if parts and parts[0] == "models" else None
        if split is None or split[1] != "infer":
            self._read_body_or_close()
            raise ProtocolError(404, f"no such endpoint '{self.path}'; POST "
                                f"/v2/models/NAME/infer")
        model = self.worker.models.get(split[0])
        length = self._body_length()
        gate = self.worker.gate
        # Before this call holds a place: what the `slow` fault waits to see grow.
        self.turned_away_before = gate.turned_away()
        if not gate.enter():
            retry = gate.retry_after()
            self._refuse_unread(length, 503, gate.busy_message(retry),
                                {"Retry-After": str(retry)})
            return
        arrived = time.monotonic()
        ran, start = False, 0.0
        try:
            body = self._read_body(length)
            if model is None:
                self._model(split[0])  # raises 404 with the list of models
            # Decoded and checked before the slot is taken: the slot is for the model alone.
            call = self._decode(model, body)
            timeout = self.worker.request_timeout - (time.monotonic() - arrived)
            if not gate.acquire(max(0.0, timeout)):
                retry = gate.retry_after()
                self._send(503, json.dumps({"error": (
                    f"no slot became free within the request timeout of "
                    f"{self.worker.request_timeout:g} s (--request-timeout); retry after "
                    f"{retry} s")}).encode(), extra={"Retry-After": str(retry)})
                return
            ran, start = True, time.perf_counter()
            self._infer(model, *call)
        finally:
            gate.leave(ran, time.perf_counter() - start if ran else 0.0)

    def _decode(self, model, body):
        header_length = self._header_length(len(body))
        inputs, request = protocol.parse_request(body, header_length, model.inputs)
        selection = protocol.requested_outputs(request, model.outputs)
        request_id = request.get("id")
        if request_id is not None and not isinstance(request_id, str):
            raise ProtocolError(400, "'id' must be a string")
        return inputs, selection, request_id

    def _infer(self, model, inputs, selection, request_id):
        fault = self.worker.fault
        mode = fault.mode if fault is not None and fault.fires(model.name) else None
        if mode == "exit":
            os._exit(3)
        if mode == "hang":
            time.sleep(3600)
        if mode == "slow":
            self.worker.gate.hold_until_turned_away(self.turned_away_before, 30)
        if mode in ("500", "503"):
            if mode == "503":
                self._send(503, json.dumps({"error": "fault injected: busy"}).encode(),
                           extra={"Retry-After": "1"})
                return
            raise ProtocolError(500, "fault injected: model failure")
        start = time.perf_counter()
        outputs = model.infer(inputs)
        elapsed = time.perf_counter() - start
        if self.worker.recorder is not None and model.name == "flux_velocity":
            self.worker.recorder.velocity(inputs, model.outputs[0].shape[-1])
        specs = model.outputs
        if mode == "shape":
            outputs = {k: v[..., :-1] if getattr(v, "dtype", None) != object else v
                       for k, v in outputs.items()}
        elif mode == "nan":
            outputs = {k: v * float("nan") if getattr(v, "dtype", None) != object else v
                       for k, v in outputs.items()}
        elif mode == "dtype":
            specs = [protocol.TensorSpec(sp.name, "INT32" if sp.datatype == "FP32" else
                                         sp.datatype, sp.shape) for sp in model.outputs]
            outputs = {k: v.astype("int32") if getattr(v, "dtype", None) != object else v
                       for k, v in outputs.items()}
        body, out_header = protocol.encode_response(model.name, request_id, outputs, selection,
                                                    specs)
        extra = {"X-Inference-Seconds": f"{elapsed:.6f}"}
        if out_header is None:
            self._send(200, body, extra=extra)
        else:
            extra["Inference-Header-Content-Length"] = str(out_header)
            self._send(200, body, content_type="application/octet-stream", extra=extra)

    def _read_body_or_close(self):
        try:
            self._read_body()
        except ProtocolError:
            self.close_connection = True

    def _header_length(self, body_length):
        text = self.headers.get("Inference-Header-Content-Length")
        if text is None:
            return None
        try:
            value = int(text)
        except ValueError:
            raise ProtocolError(400, f"Inference-Header-Content-Length {text!r} is not an "
                                f"integer") from None
        if value < 0 or value > body_length:
            raise ProtocolError(400, f"Inference-Header-Content-Length {value} is outside the "
                                f"body of {body_length} bytes")
        return value


class Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True
    # socketserver's listen backlog is 5: a burst of more clients overflows the SYN queue and
    # those clients wait a second for TCP's retransmission (seen as a 1 s p99 with elevate3d
    # serve, which had the same backlog). Admission is the bounded queue's job, not the kernel's.
    request_queue_size = 128


def load_models(args):
    names = [n.strip() for n in args.models.split(",") if n.strip()]
    unknown = [n for n in names if n not in contract.NAMES]
    if unknown:
        raise SystemExit(f"--models: unknown model(s) {', '.join(unknown)}; choose from "
                         f"{', '.join(contract.NAMES)}")
    if args.stand_in:
        import standin

        length, width = args.stand_in_text_shape
        models = standin.build(control=not args.stand_in_no_control, length=length, width=width,
                               pooled=args.stand_in_pooled, normals=args.stand_in_normals,
                               prompt_cache=args.prompt_cache)
    else:
        models = {}
        flux_names = [n for n in names if n.startswith("flux_")]
        if flux_names:
            import models_flux

            models.update(models_flux.build(args.flux_model, args.device, args.quantize,
                                            args.cpu_offload, flux_names,
                                            vae_tiling=args.vae_tiling,
                                            prompt_cache=args.prompt_cache))
        if "normals" in names:
            import models_marigold

            models.update(models_marigold.build(args.normals_model, args.device,
                                                args.normals_dtype, args.processing_resolution))
    return {n: m for n, m in models.items() if n in names}


def parse_args(argv):
    def text_shape(value):
        try:
            length, width = (int(v) for v in value.lower().split("x"))
            if length <= 0 or width <= 0:
                raise ValueError
        except ValueError:
            raise argparse.ArgumentTypeError("expected LxD, e.g. 512x4096") from None
        return length, width

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to bind (default loopback; 0.0.0.0 to serve a network)")
    parser.add_argument("--port", type=int, default=8000, help="0 picks a free port")
    parser.add_argument("--port-file", help="also write the bound port to this file")
    parser.add_argument("--models", default=",".join(contract.NAMES),
                        help="comma-separated subset of models to serve")
    parser.add_argument("--max-body-bytes", type=int, default=512 << 20,
                        help="largest request body accepted (default 512 MiB); a larger "
                             "Content-Length is answered 413 before the body is read")
    parser.add_argument("--slots", type=int,
                        help="inference calls run at once (default 1 for the real models, which "
                             "share one GPU; 4 for the stand-ins)")
    parser.add_argument("--max-queue", type=int, default=16,
                        help="inference calls that may wait for a slot (default 16); more are "
                             "answered 503 with Retry-After before their body is read")
    parser.add_argument("--request-timeout", type=float, default=120.0,
                        help="seconds a call may wait for a slot, then 503 with Retry-After "
                             "(default 120)")
    parser.add_argument("--io-timeout", type=float, default=120.0,
                        help="seconds a connection may make no progress before it is dropped "
                             "(default 120)")
    parser.add_argument("--quiet", action="store_true", help="no per-request log lines")
    parser.add_argument("--stand-in", action="store_true",
                        help="serve the closed-form numpy stand-ins (standin.py), no GPU")
    parser.add_argument("--stand-in-text-shape", type=text_shape, default=(512, 4096),
                        help="stand-in prompt_embeds L x D (default 512x4096, FLUX's)")
    parser.add_argument("--stand-in-pooled", type=int, default=768,
                        help="stand-in pooled_prompt_embeds width (default 768)")
    parser.add_argument("--stand-in-no-control", action="store_true",
                        help="stand-in velocity without a depth-control latent (K = 4C)")
    parser.add_argument("--stand-in-normals", default="luminance",
                        choices=["luminance", "sphere", "sphere-flip-x", "sphere-flip-y"],
                        help="stand-in normals: luminance relief (default) or the sphere of the "
                             "foreground disc, optionally with x or y flipped (standin.py)")
    parser.add_argument("--prompt-cache", type=int, default=16,
                        help="prompts whose text embeddings the worker keeps for velocity calls "
                             "that name them by prompt_id (default 16; 0: none)")
    parser.add_argument("--record",
                        help="(testing) log every velocity call and its depth-control tensor "
                             "into this folder")
    parser.add_argument("--fault",
                        help="(testing) MODEL:AFTER:MODE[:COUNT]: fail calls to MODEL after "
                             "AFTER answered ones; MODE: " + ", ".join(Fault.MODES))
    parser.add_argument("--flux-model", default="black-forest-labs/FLUX.1-Depth-dev",
                        help="Hugging Face id or local folder of a FluxControlPipeline")
    parser.add_argument("--normals-model", default="GonzaloMG/marigold-e2e-ft-normals",
                        help="Hugging Face id or local folder of Marigold-E2E-FT normals")
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--quantize", choices=["none", "int8"], default="none",
                        help="int8 weights (bitsandbytes) for the FLUX transformer and T5")
    parser.add_argument("--cpu-offload", action="store_true",
                        help="keep FLUX components on the CPU until used (smaller GPUs, slower)")
    parser.add_argument("--vae-tiling", action="store_true",
                        help="decode/encode large images in tiles (less GPU memory, seams "
                             "possible)")
    parser.add_argument("--token-env",
                        help="environment variable holding a bearer token every request except "
                             "the health checks must carry")
    parser.add_argument("--normals-dtype", choices=["fp32", "bf16", "fp16"], default="fp32")
    parser.add_argument("--processing-resolution", type=int, default=768,
                        help="Marigold processing resolution (longer side; default 768)")
    return parser.parse_args(argv)


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    token = None
    if args.token_env:
        token = os.environ.get(args.token_env)
        if not token:
            raise SystemExit(f"--token-env {args.token_env}: that environment variable is unset "
                             f"or empty")
    if args.request_timeout <= 0 or args.io_timeout <= 0:
        raise SystemExit("--request-timeout and --io-timeout must be > 0 seconds")
    models = load_models(args)
    slots = args.slots if args.slots is not None else (4 if args.stand_in else 1)
    worker = Worker(models, args.max_body_bytes, Gate(slots, args.max_queue),
                    args.request_timeout, quiet=args.quiet, token=token,
                    recorder=Recorder(args.record) if args.record else None,
                    fault=Fault(args.fault) if args.fault else None)
    handler = type("ConfiguredHandler", (Handler,), {"timeout": args.io_timeout})
    server = Server((args.host, args.port), handler)
    server.worker = worker
    host, port = server.server_address[:2]
    if args.port_file:
        tmp = f"{args.port_file}.tmp"
        with open(tmp, "w") as out:
            out.write(f"{port}\n")
        os.replace(tmp, args.port_file)
    kind = "stand-in" if args.stand_in else "real"
    print(f"{SERVER_NAME} listening on http://{host}:{port} ({kind} models: "
          f"{', '.join(sorted(models))})", flush=True)

    def stop(signum, frame):
        threading.Thread(target=server.shutdown, daemon=True).start()

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    try:
        server.serve_forever(poll_interval=0.2)
    finally:
        server.server_close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
