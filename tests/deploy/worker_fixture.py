"""Starts deploy/flux-worker/server.py with --stand-in on a free port and talks to it (stdlib only).

Shared by the worker's Python tests. The worker prints "... listening on http://HOST:PORT ..." as
its first stdout line; WorkerProcess waits for that line (bounded) and kills the process on exit.
"""

import http.client
import json
import os
import re
import struct
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
WORKER_DIR = os.path.normpath(os.path.join(HERE, "..", "..", "deploy", "flux-worker"))
SERVER = os.path.join(WORKER_DIR, "server.py")


class WorkerProcess:
    def __init__(self, *extra_args, env=None):
        # -B: no __pycache__ written into the source tree. stderr goes to a file: a pipe nobody
        # reads could fill up and block the worker.
        self.stderr = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [sys.executable, "-B", SERVER, "--stand-in", "--port", "0", "--quiet", *extra_args],
            stdout=subprocess.PIPE, stderr=self.stderr, text=True,
            env=None if env is None else {**os.environ, **env})
        line = self.proc.stdout.readline()
        match = re.search(r"listening on http://([^:]+):(\d+)", line)
        if not match:
            self.proc.kill()
            self.proc.wait()
            self.stderr.seek(0)
            err = self.stderr.read().decode(errors="replace")
            self.proc.stdout.close()
            self.stderr.close()
            raise RuntimeError(f"worker did not start: {line!r} {err}")
        self.host, self.port = match.group(1), int(match.group(2))

    def connect(self):
        return http.client.HTTPConnection(self.host, self.port, timeout=60)

    def close(self):
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.proc.stdout.close()
        self.stderr.close()


def request(conn, method, path, body=None, headers=None):
    """Returns (status, headers dict (lower-case keys), body bytes)."""
    conn.request(method, path, body=body, headers=headers or {})
    resp = conn.getresponse()
    data = resp.read()
    return resp.status, {k.lower(): v for k, v in resp.getheaders()}, data


def get_json(conn, path):
    status, _, data = request(conn, "GET", path)
    return status, json.loads(data)


def tensor_json(name, arr, datatype="FP32"):
    if datatype == "BYTES":
        return {"name": name, "datatype": "BYTES", "shape": list(arr.shape),
                "data": [x.decode("utf-8") for x in arr.reshape(-1)]}
    return {"name": name, "datatype": datatype, "shape": list(arr.shape),
            "data": np.asarray(arr).reshape(-1).tolist()}


def bytes_binary(items):
    return b"".join(struct.pack("<I", len(x)) + x for x in items)


def infer_json(conn, model, inputs, outputs=None, datatypes=None):
    """inputs: {name: array}; JSON request and response. Returns (status, response object)."""
    datatypes = datatypes or {}
    req = {"inputs": [tensor_json(n, a, datatypes.get(n, "FP32")) for n, a in inputs.items()]}
    if outputs is not None:
        req["outputs"] = [{"name": n} for n in outputs]
    status, _, data = request(conn, "POST", f"/v2/models/{model}/infer",
                              json.dumps(req).encode(), {"Content-Type": "application/json"})
    return status, json.loads(data)


def infer_binary(conn, model, inputs, datatypes=None):
    """Binary inputs, binary outputs requested. Returns (status, {name: array} or error obj)."""
    datatypes = datatypes or {}
    entries, chunks = [], []
    for name, arr in inputs.items():
        datatype = datatypes.get(name, "FP32")
        if datatype == "BYTES":
            raw = bytes_binary(list(arr.reshape(-1)))
        else:
            raw = np.ascontiguousarray(arr, dtype="<f4").tobytes()
        entries.append({"name": name, "datatype": datatype, "shape": list(arr.shape),
                        "parameters": {"binary_data_size": len(raw)}})
        chunks.append(raw)
    header = json.dumps({"inputs": entries,
                         "parameters": {"binary_data_output": True}}).encode()
    status, headers, data = request(
        conn, "POST", f"/v2/models/{model}/infer", header + b"".join(chunks),
        {"Inference-Header-Content-Length": str(len(header)),
         "Content-Type": "application/octet-stream"})
    if status != 200:
        return status, json.loads(data)
    return status, decode_binary_response(headers, data)


def decode_binary_response(headers, data):
    header_len = int(headers["inference-header-content-length"])
    response = json.loads(data[:header_len])
    offset = header_len
    result = {}
    for out in response["outputs"]:
        size = out["parameters"]["binary_data_size"]
        raw = data[offset:offset + size]
        if out["datatype"] == "BYTES":
            items, at = [], 0
            while at < len(raw):
                (n,) = struct.unpack_from("<I", raw, at)
                items.append(bytes(raw[at + 4:at + 4 + n]))
                at += 4 + n
            result[out["name"]] = np.array(items, dtype=object).reshape(out["shape"])
        else:
            dtype = {"FP32": "<f4", "INT32": "<i4"}[out["datatype"]]
            result[out["name"]] = np.frombuffer(raw, dtype=dtype).reshape(out["shape"])
        offset += size
    assert offset == len(data), "binary response has unclaimed bytes"
    return result


def outputs_from_json(response):
    return {o["name"]: np.array(o["data"], dtype=np.float32).reshape(o["shape"])
            for o in response["outputs"]}
