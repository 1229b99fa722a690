#!/usr/bin/env python3
"""Round-trip time of one flux_velocity-sized call to the worker over loopback, JSON vs binary
tensor extension (issue 8's benchmark, worker side; the C++ client's numbers are in
bench/RESULTS.md). Starts a --stand-in worker, so the model time is ~0 and what is measured is
the protocol: encoding, HTTP, decoding, on both ends (this Python client included).

  python3 bench_protocol.py [--tokens 4096] [--repeats 5] [--text 512x4096]

The default is the issue's case: a 1x4096x128 latent with its depth control (1024x1024 image),
FLUX's text embeddings 512x4096 and pooled 768, sent with every call ("embeddings", the protocol
before issue 14) or named by the prompt id flux_text_encode returned ("prompt id": the worker
keeps the embeddings).
"""

import argparse
import http.client
import json
import os
import re
import statistics
import struct
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def body_json(inputs):
    req = {"inputs": [{"name": n, "datatype": "BYTES", "shape": [1], "data": [a]}
                      if isinstance(a, str) else
                      {"name": n, "datatype": "FP32", "shape": list(a.shape),
                       "data": a.reshape(-1).tolist()} for n, a in inputs.items()]}
    return json.dumps(req).encode(), {"Content-Type": "application/json"}


def body_binary(inputs):
    entries, chunks = [], []
    for name, arr in inputs.items():
        if isinstance(arr, str):
            raw = struct.pack("<I", len(arr)) + arr.encode()
            entries.append({"name": name, "datatype": "BYTES", "shape": [1],
                            "parameters": {"binary_data_size": len(raw)}})
        else:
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
        base = {"hidden_states": rng.normal(size=(1, n, 128)).astype(np.float32),
                "timestep": np.array([0.5], np.float32),
                "guidance": np.array([10.0], np.float32), "img_ids": ids}
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=600)
        # The prompt as the worker's text model encodes it: its embeddings for the "before" rows,
        # its id for the "after" rows.
        body, headers = body_json({"prompt": "A cow. Orthographic camera."})
        conn.request("POST", "/v2/models/flux_text_encode/infer", body, headers)
        text = json.loads(conn.getresponse().read())["outputs"]
        out = {o["name"]: o for o in text}
        embeddings = dict(base)
        embeddings["encoder_hidden_states"] = np.array(
            out["prompt_embeds"]["data"], np.float32).reshape(out["prompt_embeds"]["shape"])
        embeddings["pooled_projections"] = np.array(
            out["pooled_prompt_embeds"]["data"], np.float32).reshape(
                out["pooled_prompt_embeds"]["shape"])
        embeddings["txt_ids"] = np.zeros((length, 3), np.float32)
        by_id = dict(base)
        by_id["prompt_id"] = out["prompt_id"]["data"][0]
        results = {}
        for kind, make, inputs in (("binary, embeddings", body_binary, embeddings),
                                   ("binary, prompt id", body_binary, by_id),
                                   ("json, embeddings", body_json, embeddings),
                                   ("json, prompt id", body_json, by_id)):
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
            print(f"{kind:18s}: {wall * 1000:8.1f} ms per call (median of {args.repeats}), "
                  f"request {size / 1e6:7.2f} MB, of which stand-in model {model * 1000:.1f} ms")
    finally:
        proc.terminate()
        proc.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())
