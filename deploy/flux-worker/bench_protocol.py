#!/usr/bin/env python3
"""Round-trip time of one flux_velocity-sized call to the worker over loopback, JSON vs binary
tensor extension (issue 8's benchmark, worker side; the C++ client's numbers are in
bench/RESULTS.md). Starts a --stand-in worker, so the model time is ~0 and what is measured is
the protocol: encoding, HTTP, decoding, on both ends (this Python client included).

  python3 bench_protocol.py [--tokens 4096] [--repeats 5] [--text 512x4096]

The default is the issue's case: a 1x4096x64 latent (1024x1024 image; 128 values per token with
the depth control), FLUX's text embeddings 512x4096 and pooled 768.
"""

import argparse
import http.client
import json
import os
import re
import statistics
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def body_json(inputs):
    req = {"inputs": [{"name": n, "datatype": "FP32", "shape": list(a.shape),
                       "data": a.reshape(-1).tolist()} for n, a in inputs.items()]}
    return json.dumps(req).encode(), {"Content-Type": "application/json"}


def body_binary(inputs):
    entries, chunks = [], []
    for name, arr in inputs.items():
        raw = np.ascontiguousarray(arr, dtype="<f4").tobytes()
        entries.append({"name": name, "datatype": "FP32", "shape": list(arr.shape),
                        "parameters": {"binary_data_size": len(raw)}})
        chunks.append(raw)
    header = json.dumps({"inputs": entries, "parameters": {"binary_data_output": True}}).encode()
    return header + b"".join(chunks), {"Inference-Header-Content-Length": str(len(header))}


def decode(headers, data):
    size = headers.get("Inference-Header-Content-Length")
    if size is None:
        out = json.loads(data)["outputs"][0]
        return np.array(out["data"], np.float32).reshape(out["shape"])
    header = json.loads(data[:int(size)])
    return np.frombuffer(data[int(size):], "<f4").reshape(header["outputs"][0]["shape"])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tokens", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--text", default="512x4096")
    args = parser.parse_args()
    length, width = (int(v) for v in args.text.split("x"))
    proc = subprocess.Popen([sys.executable, "-B", os.path.join(HERE, "server.py"), "--stand-in",
                             "--port", "0", "--quiet", "--stand-in-text-shape", args.text],
                            stdout=subprocess.PIPE, text=True)
    try:
        port = int(re.search(r":(\d+) ", proc.stdout.readline()).group(1))
        rng = np.random.default_rng(0)
        n = args.tokens
        side = int(round(n ** 0.5))
        ids = np.array([[0, i // side, i % side] for i in range(n)], np.float32)
        inputs = {"hidden_states": rng.normal(size=(1, n, 128)).astype(np.float32),
                  "timestep": np.array([0.5], np.float32),
                  "guidance": np.array([10.0], np.float32),
                  "encoder_hidden_states": rng.normal(size=(1, length, width)).astype(np.float32),
                  "pooled_projections": rng.normal(size=(1, 768)).astype(np.float32),
                  "img_ids": ids, "txt_ids": np.zeros((length, 3), np.float32)}
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=600)
        results = {}
        for kind, make in (("binary", body_binary), ("json", body_json)):
            times, server = [], []
            for _ in range(args.repeats):
                start = time.perf_counter()
                body, headers = make(inputs)
                conn.request("POST", "/v2/models/flux_velocity/infer", body, headers)
                resp = conn.getresponse()
                data = resp.read()
                velocity = decode(dict(resp.getheaders()), data)
                times.append(time.perf_counter() - start)
                server.append(float(resp.getheader("X-Inference-Seconds")))
                assert resp.status == 200 and velocity.shape == (1, n, 64)
            results[kind] = (statistics.median(times), statistics.median(server), len(body))
        conn.close()
        for kind, (wall, model, size) in results.items():
            print(f"{kind:6s}: {wall * 1000:8.1f} ms per call (median of {args.repeats}), "
                  f"request {size / 1e6:6.1f} MB, of which stand-in model {model * 1000:.1f} ms")
    finally:
        proc.terminate()
        proc.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())
