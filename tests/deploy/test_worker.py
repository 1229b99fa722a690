#!/usr/bin/env python3
"""Tests of the GPU worker's HTTP and tensor-contract layers (deploy/flux-worker) against its
stand-in models, whose closed-form outputs (standin.py docstring) are recomputed here
independently. Plain python3 + numpy; run directly or through CTest."""

import filecmp
import hashlib
import http.client
import json
import math
import os
import py_compile
import socket
import subprocess
import sys
import tempfile
import threading
import unittest

sys.dont_write_bytecode = True

import numpy as np  # noqa: E402

from worker_fixture import (WORKER_DIR, WorkerProcess, bytes_binary, get_json,  # noqa: E402
                            infer_binary, infer_json, outputs_from_json, request)

SCALE, SHIFT, C, F = 0.3611, 0.1159, 16, 8


def mixing(c, k):
    return math.cos(0.5 * (c + 1) * (k + 1))


def expected_latent(image):
    """Encode by explicit loops (independent of the worker's reshape/einsum)."""
    _, _, h, w = image.shape
    out = np.zeros((1, C, h // F, w // F))
    for y in range(h // F):
        for x in range(w // F):
            box = image[0, :, y * F:(y + 1) * F, x * F:(x + 1) * F].astype(np.float64)
            mean = box.reshape(3, -1).mean(axis=1)
            for c in range(C):
                z = sum(mixing(c, k) * mean[k] for k in range(3))
                out[0, c, y, x] = (z - SHIFT) * SCALE
    return out


def pack(latent):
    """diffusers' _pack_latents by loops: token (i, j) holds rows 2i..2i+1, cols 2j..2j+1,
    value index c*4 + dy*2 + dx."""
    _, ch, h, w = latent.shape
    tokens = np.zeros((1, (h // 2) * (w // 2), ch * 4), dtype=np.float32)
    for i in range(h // 2):
        for j in range(w // 2):
            for c in range(ch):
                for dy in range(2):
                    for dx in range(2):
                        tokens[0, i * (w // 2) + j, c * 4 + dy * 2 + dx] = latent[
                            0, c, 2 * i + dy, 2 * j + dx]
    return tokens


def image_ids(h, w):
    return np.array([[0, i, j] for i in range(h // 2) for j in range(w // 2)], dtype=np.float32)


class WorkerTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.worker = WorkerProcess()
        # A second worker with small text embeddings keeps the JSON velocity request small.
        cls.small = WorkerProcess("--stand-in-text-shape", "6x5", "--stand-in-pooled", "4")
        cls.limited = WorkerProcess("--max-body-bytes", "4096")

    @classmethod
    def tearDownClass(cls):
        cls.worker.close()
        cls.small.close()
        cls.limited.close()

    def setUp(self):
        self.conn = self.worker.connect()

    def tearDown(self):
        self.conn.close()

    def assert_still_serving(self, conn=None):
        fresh = self.worker.connect()
        for c in ([conn] if conn is not None else []) + [fresh]:
            status, body = get_json(c, "/v2/health/ready")
            self.assertEqual(status, 200)
            self.assertEqual(body, {"ready": True})
        fresh.close()

    # --- health and metadata -----------------------------------------------------------------
    def test_health_and_server_metadata(self):
        self.assertEqual(get_json(self.conn, "/v2/health/live"), (200, {"live": True}))
        self.assertEqual(get_json(self.conn, "/v2/health/ready"), (200, {"ready": True}))
        status, meta = get_json(self.conn, "/v2")
        self.assertEqual(status, 200)
        self.assertIn("binary_tensor_data", meta["extensions"])
        self.assertEqual(get_json(self.conn, "/v2/models/normals/ready"),
                         (200, {"name": "normals", "ready": True}))

    def test_model_metadata_follows_the_contract(self):
        want = {
            "flux_vae_encode": ([("image", "FP32", [1, 3, -1, -1])],
                                [("latent", "FP32", [1, 16, -1, -1])]),
            "flux_vae_decode": ([("latent", "FP32", [1, 16, -1, -1])],
                                [("image", "FP32", [1, 3, -1, -1])]),
            "flux_text_encode": ([("prompt", "BYTES", [1])],
                                 [("prompt_embeds", "FP32", [1, 512, 4096]),
                                  ("pooled_prompt_embeds", "FP32", [1, 768]),
                                  ("prompt_id", "BYTES", [1])]),
            "flux_velocity": ([("hidden_states", "FP32", [1, -1, 128]),
                               ("timestep", "FP32", [1]), ("guidance", "FP32", [1]),
                               ("encoder_hidden_states", "FP32", [1, 512, 4096]),
                               ("pooled_projections", "FP32", [1, 768]),
                               ("prompt_id", "BYTES", [1]),
                               ("img_ids", "FP32", [-1, 3]), ("txt_ids", "FP32", [512, 3])],
                              [("velocity", "FP32", [1, -1, 64])]),
            "normals": ([("image", "FP32", [1, 3, -1, -1]),
                         ("foreground", "FP32", [1, 1, -1, -1])],
                        [("normals", "FP32", [1, 3, -1, -1])]),
        }
        for name, (inputs, outputs) in want.items():
            for path in (f"/v2/models/{name}", f"/v2/models/{name}/versions/1"):
                status, meta = get_json(self.conn, path)
                self.assertEqual(status, 200, path)
                self.assertEqual(meta["name"], name)
                self.assertEqual([(t["name"], t["datatype"], t["shape"]) for t in meta["inputs"]],
                                 inputs)
                self.assertEqual(
                    [(t["name"], t["datatype"], t["shape"]) for t in meta["outputs"]], outputs)
        status, body = get_json(self.conn, "/v2/models/flux_unknown")
        self.assertEqual(status, 404)
        self.assertIn("flux_velocity", body["error"])
        status, body = get_json(self.conn, "/v2/models/normals/versions/2")
        self.assertEqual(status, 404)

    # --- stand-in values ---------------------------------------------------------------------
    def test_encode_json_and_binary_match_closed_form(self):
        rng = np.random.default_rng(1)
        image = rng.uniform(-1, 1, (1, 3, 16, 24)).astype(np.float32)
        status, response = infer_json(self.conn, "flux_vae_encode", {"image": image})
        self.assertEqual(status, 200, response)
        self.assertEqual(response["model_name"], "flux_vae_encode")
        latent_json = outputs_from_json(response)["latent"]
        status, out = infer_binary(self.conn, "flux_vae_encode", {"image": image})
        self.assertEqual(status, 200, out)
        latent_bin = out["latent"]
        self.assertEqual(latent_bin.shape, (1, 16, 2, 3))
        np.testing.assert_array_equal(latent_json, latent_bin)
        np.testing.assert_allclose(latent_bin, expected_latent(image), atol=2e-6)

    def test_decode_inverts_encode_up_to_block_averaging(self):
        rng = np.random.default_rng(2)
        image = rng.uniform(-0.9, 0.9, (1, 3, 16, 32)).astype(np.float32)
        _, out = infer_binary(self.conn, "flux_vae_encode", {"image": image})
        status, back = infer_binary(self.conn, "flux_vae_decode", {"latent": out["latent"]})
        self.assertEqual(status, 200, back)
        blocks = image.reshape(1, 3, 2, 8, 4, 8).mean(axis=(3, 5))
        want = np.repeat(np.repeat(blocks, 8, axis=2), 8, axis=3)
        np.testing.assert_allclose(back["image"], want, atol=1e-5)
        # A latent far out of range decodes to an image clipped to [-1, 1].
        _, big = infer_binary(self.conn, "flux_vae_decode",
                              {"latent": np.full((1, 16, 1, 1), 50.0, np.float32)})
        self.assertLessEqual(float(big["image"].max()), 1.0)
        self.assertGreaterEqual(float(big["image"].min()), -1.0)

    def test_text_encode_is_the_prompt_bytes(self):
        prompt = "Orthographic camera. Vache é".encode("utf-8")
        raw = np.frombuffer(prompt, dtype=np.uint8).astype(np.float64)
        status, out = infer_binary(self.conn, "flux_text_encode",
                                   {"prompt": np.array([prompt], dtype=object)},
                                   {"prompt": "BYTES"})
        self.assertEqual(status, 200, out)
        embeds, pooled = out["prompt_embeds"], out["pooled_prompt_embeds"]
        self.assertEqual(embeds.shape, (1, 512, 4096))
        np.testing.assert_allclose(embeds[0, :len(prompt), 17], raw / 255, atol=1e-7)
        np.testing.assert_allclose(embeds[0, :len(prompt), 4095], raw / 255, atol=1e-7)
        self.assertEqual(float(np.abs(embeds[0, len(prompt):]).max()), 0.0)
        want = raw.mean() / 255 * np.arange(1, 769) / 768
        np.testing.assert_allclose(pooled[0], want, atol=1e-7)
        # The id names the prompt: its SHA-256.
        self.assertEqual(out["prompt_id"].reshape(-1)[0].decode(),
                         hashlib.sha256(prompt).hexdigest())
        # JSON prompt, only the pooled output asked for.
        status, response = infer_json(self.conn, "flux_text_encode",
                                      {"prompt": np.array([prompt], dtype=object)},
                                      outputs=["pooled_prompt_embeds"],
                                      datatypes={"prompt": "BYTES"})
        self.assertEqual(status, 200, response)
        self.assertEqual([o["name"] for o in response["outputs"]], ["pooled_prompt_embeds"])
        np.testing.assert_array_equal(outputs_from_json(response)["pooled_prompt_embeds"], pooled)

    def velocity_inputs(self, h, w, sigma, length=512, width=4096, pooled=768, seed=3):
        rng = np.random.default_rng(seed)
        x = rng.normal(size=(1, C, h, w)).astype(np.float32)
        ctrl = rng.normal(size=(1, C, h, w)).astype(np.float32)
        hidden = np.concatenate([pack(x), pack(ctrl)], axis=2)
        inputs = {
            "hidden_states": hidden,
            "timestep": np.array([sigma], np.float32),
            "guidance": np.array([10.0], np.float32),
            "encoder_hidden_states": rng.uniform(0, 1, (1, length, width)).astype(np.float32),
            "pooled_projections": rng.uniform(0, 1, (1, pooled)).astype(np.float32),
            "img_ids": image_ids(h, w),
            "txt_ids": np.zeros((length, 3), np.float32),
        }
        return inputs, x, ctrl

    @staticmethod
    def expected_velocity(inputs, x, ctrl):
        """x0_hat in latent layout, then packed: checks the worker's token/id/index use."""
        _, ch, h, w = x.shape
        text = (inputs["encoder_hidden_states"].astype(np.float64).mean() +
                inputs["pooled_projections"].astype(np.float64).mean() + 0.01 * 10.0)
        x0 = np.zeros((1, ch, h, w))
        for c in range(ch):
            for r in range(h):
                for col in range(w):
                    k = c * 4 + (r % 2) * 2 + (col % 2)
                    x0[0, c, r, col] = (ctrl[0, c, r, col] + 0.01 * (r // 2) +
                                        0.001 * (col // 2) + 0.0001 * k + text)
        sigma = float(inputs["timestep"][0])
        return pack(((x - x0) / sigma).astype(np.float32))

    def test_velocity_binary_matches_closed_form(self):
        inputs, x, ctrl = self.velocity_inputs(4, 6, 0.7)
        status, out = infer_binary(self.conn, "flux_velocity", inputs)
        self.assertEqual(status, 200, out)
        self.assertEqual(out["velocity"].shape, (1, 6, 64))
        np.testing.assert_allclose(out["velocity"], self.expected_velocity(inputs, x, ctrl),
                                   atol=1e-5)

    def test_velocity_json_matches_binary(self):
        inputs, x, ctrl = self.velocity_inputs(2, 4, 0.25, length=6, width=5, pooled=4)
        conn = self.small.connect()
        status, response = infer_json(conn, "flux_velocity", inputs)
        self.assertEqual(status, 200, response)
        status, out = infer_binary(conn, "flux_velocity", inputs)
        self.assertEqual(status, 200, out)
        v_json = outputs_from_json(response)["velocity"]
        np.testing.assert_array_equal(v_json, out["velocity"])
        np.testing.assert_allclose(v_json, self.expected_velocity(inputs, x, ctrl), atol=1e-5)
        # A velocity that overflows float32 cannot travel as JSON: 500 with a message, and the
        # server goes on serving.
        inputs["hidden_states"][:, :, :64] = 3e38  # the noisy latent; the control stays small
        inputs["timestep"] = np.array([0.01], np.float32)
        status, response = infer_json(conn, "flux_velocity", inputs)
        self.assertEqual(status, 500)
        self.assertIn("non-finite", response["error"])
        self.assertEqual(get_json(conn, "/v2/health/ready")[0], 200)
        conn.close()

    def test_euler_to_zero_lands_on_the_stand_in_target(self):
        # The stand-in is the exact rectified-flow velocity toward x0_hat (v = eps - x0), so the
        # Euler rule of the contract, x <- x + (s_next - s) v, ends on x0_hat at s = 0.
        inputs, x, ctrl = self.velocity_inputs(2, 2, 1.0, length=6, width=5, pooled=4, seed=4)
        target = pack(x) - self.expected_velocity(inputs, x, ctrl)  # x0_hat = x - 1 * v
        tokens = inputs["hidden_states"][:, :, :64].copy()
        sigmas = [1.0, 0.75, 0.4, 0.1, 0.0]
        conn = self.small.connect()
        for s, s_next in zip(sigmas, sigmas[1:]):
            inputs["hidden_states"] = np.concatenate([tokens, pack(ctrl)], axis=2)
            inputs["timestep"] = np.array([s], np.float32)
            _, out = infer_binary(conn, "flux_velocity", inputs)
            tokens = tokens + (s_next - s) * out["velocity"]
        conn.close()
        np.testing.assert_allclose(tokens, target, atol=1e-5)

    def test_normals_from_luminance_ramps(self):
        h, w = 8, 10
        cols = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
        rows = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
        fg = np.ones((1, 1, h, w), np.float32)
        fg[0, 0, 0, 0] = 0.0
        # Brighter to the right: height rises to the right, the surface faces left (n_x < 0).
        ramp_x = np.stack([0.2 + 0.05 * cols] * 3)[None].astype(np.float32)
        status, out = infer_binary(self.conn, "normals", {"image": ramp_x, "foreground": fg})
        self.assertEqual(status, 200, out)
        n = out["normals"]
        want = np.array([-8 * 0.05, 0.0, 1.0]) / math.hypot(8 * 0.05, 1.0)
        np.testing.assert_allclose(n[0, :, 3, 4], want, atol=1e-5)
        np.testing.assert_allclose(n[0, :, 0, 0], [0, 0, 1], atol=0)  # background
        np.testing.assert_allclose(np.linalg.norm(n[0], axis=0), 1.0, atol=1e-5)
        # Brighter downward: height rises toward the bottom, the surface faces up (n_y > 0).
        ramp_y = np.stack([0.1 + 0.02 * rows] * 3)[None].astype(np.float32)
        _, out = infer_binary(self.conn, "normals", {"image": ramp_y, "foreground": fg})
        want = np.array([0.0, 8 * 0.02, 1.0]) / math.hypot(8 * 0.02, 1.0)
        np.testing.assert_allclose(out["normals"][0, :, 5, 2], want, atol=1e-5)
        # Luminance weights: a pure green ramp tilts 0.7152 as much as a grey one.
        green = np.zeros_like(ramp_x)
        green[0, 1] = 0.05 * cols
        _, out = infer_binary(self.conn, "normals", {"image": green, "foreground": fg})
        slope = 8 * 0.05 * 0.7152
        np.testing.assert_allclose(out["normals"][0, 0, 4, 4], -slope / math.hypot(slope, 1),
                                   atol=1e-5)

    def test_nested_json_data_and_request_id(self):
        image = np.zeros((1, 3, 8, 8), np.float32)
        req = {"id": "req-7", "inputs": [{"name": "image", "datatype": "FP32",
                                          "shape": [1, 3, 8, 8], "data": image.tolist()}]}
        status, _, data = request(self.conn, "POST", "/v2/models/flux_vae_encode/infer",
                                  json.dumps(req).encode())
        self.assertEqual(status, 200, data)
        response = json.loads(data)
        self.assertEqual(response["id"], "req-7")
        np.testing.assert_allclose(response["outputs"][0]["data"],
                                   [(mixing(c, 0) * 0 - SHIFT) * SCALE for c in range(16)],
                                   atol=1e-7)

    def test_concurrent_requests(self):
        rng = np.random.default_rng(5)
        images = [rng.uniform(-1, 1, (1, 3, 8, 16)).astype(np.float32) for _ in range(8)]
        results = [None] * len(images)

        def run(i):
            conn = self.worker.connect()
            results[i] = infer_binary(conn, "flux_vae_encode", {"image": images[i]})
            conn.close()

        threads = [threading.Thread(target=run, args=(i,)) for i in range(len(images))]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        for image, (status, out) in zip(images, results):
            self.assertEqual(status, 200)
            np.testing.assert_allclose(out["latent"], expected_latent(image), atol=2e-6)

    # --- errors: a 4xx with a message, and the server keeps serving ----------------------------
    def post_error(self, model, body, headers=None, want=400, needle=None, conn=None):
        conn = conn or self.conn
        status, hdrs, data = request(conn, "POST", f"/v2/models/{model}/infer", body, headers)
        self.assertEqual(status, want, data)
        self.assertTrue(hdrs["content-type"].startswith("application/json"))
        message = json.loads(data)["error"]
        if needle:
            self.assertIn(needle, message)
        return message

    def image_request(self, **override):
        entry = {"name": "image", "datatype": "FP32", "shape": [1, 3, 8, 8],
                 "data": [0.0] * 192}
        entry.update(override)
        return json.dumps({"inputs": [entry]}).encode()

    def test_malformed_json(self):
        self.post_error("flux_vae_encode", b'{"inputs": [', needle="not valid JSON")
        self.post_error("flux_vae_encode", b'[1, 2]', needle="JSON object")
        self.post_error("flux_vae_encode", b'{"inputs": []}', needle="non-empty")
        self.post_error("flux_vae_encode", b'\xff\xfe', needle="not valid JSON")
        self.assert_still_serving(self.conn)

    def test_wrong_dtype(self):
        self.post_error("flux_vae_encode", self.image_request(datatype="FP64"),
                        needle="datatype FP64 does not match the model's FP32")
        self.post_error("flux_vae_encode", self.image_request(datatype="FLOAT"),
                        needle="unknown datatype")
        self.post_error("flux_vae_encode", self.image_request(data=["a"] * 192),
                        needle="must hold FP32 values")
        prompt = json.dumps({"inputs": [{"name": "prompt", "datatype": "BYTES", "shape": [1],
                                         "data": [3]}]}).encode()
        self.post_error("flux_text_encode", prompt, needle="list of strings")
        self.assert_still_serving(self.conn)

    def test_shape_mismatch(self):
        self.post_error("flux_vae_encode", self.image_request(shape=[1, 4, 8, 8]),
                        needle="does not match the model's [1, 3, -1, -1]")
        self.post_error("flux_vae_encode", self.image_request(shape=[1, 3, 8, 9],
                                                              data=[0.0] * 216),
                        needle="multiple of 8")
        self.post_error("flux_vae_encode", self.image_request(data=[0.0] * 191),
                        needle="holds 192 elements but 'data' has 191")
        self.post_error("flux_vae_encode", self.image_request(data=[[0.0, 1.0], [2.0]]),
                        needle="not a regular array")
        self.post_error("flux_vae_encode", self.image_request(shape=[1, 3, -8, 8]),
                        needle="non-negative")
        inputs, _, _ = self.velocity_inputs(4, 4, 0.5)
        inputs["img_ids"] = inputs["img_ids"][:3]
        status, out = infer_binary(self.conn, "flux_velocity", inputs)
        self.assertEqual(status, 400)
        self.assertIn("'img_ids' has 3 rows", out["error"])
        inputs, _, _ = self.velocity_inputs(2, 2, 999.0)
        status, out = infer_binary(self.conn, "flux_velocity", inputs)
        self.assertEqual(status, 400)
        self.assertIn("sigma in [0, 1]", out["error"])
        self.assert_still_serving(self.conn)

    def test_missing_unexpected_and_duplicate_inputs(self):
        entry = json.loads(self.image_request())["inputs"][0]
        body = json.dumps({"inputs": [entry]}).encode()
        self.post_error("normals", body, needle="missing input(s) foreground")
        other = dict(entry, name="mask")
        self.post_error("flux_vae_encode", json.dumps({"inputs": [entry, other]}).encode(),
                        needle="unexpected input 'mask'")
        self.post_error("flux_vae_encode", json.dumps({"inputs": [entry, entry]}).encode(),
                        needle="appears twice")
        self.post_error("flux_vae_encode", json.dumps(
            {"inputs": [entry], "outputs": [{"name": "latents"}]}).encode(),
            needle="unknown output 'latents'")
        nan = dict(entry, data=[float("nan")] + [0.0] * 191)
        self.post_error("flux_vae_encode", json.dumps({"inputs": [nan]}).encode(),
                        needle="NaN")
        self.assert_still_serving(self.conn)

    def test_unknown_model_and_endpoints(self):
        self.post_error("flux_nope", self.image_request(), want=404, needle="unknown model")
        status, _, data = request(self.conn, "GET", "/v1/models")
        self.assertEqual(status, 404)
        self.assertIn("error", json.loads(data))
        status, _, data = request(self.conn, "GET", "/v2/models/normals/infer")
        self.assertEqual(status, 405)
        self.assert_still_serving(self.conn)
        conn = self.worker.connect()
        status, _, data = request(conn, "DELETE", "/v2/models/normals")
        self.assertEqual(status, 405)
        conn.close()
        self.assert_still_serving()

    def binary_image_request(self, declared, sent, header_delta=0):
        header = json.dumps({"inputs": [{"name": "image", "datatype": "FP32",
                                         "shape": [1, 3, 8, 8],
                                         "parameters": {"binary_data_size": declared}}]}).encode()
        body = header + b"\0" * sent
        return body, {"Inference-Header-Content-Length": str(len(header) + header_delta)}

    def test_truncated_and_inconsistent_binary(self):
        body, headers = self.binary_image_request(768, 700)
        self.post_error("flux_vae_encode", body, headers, needle="truncated")
        body, headers = self.binary_image_request(768, 800)
        self.post_error("flux_vae_encode", body, headers, needle="not claimed")
        body, headers = self.binary_image_request(700, 700)
        self.post_error("flux_vae_encode", body, headers, needle="does not match shape")
        body, headers = self.binary_image_request(768, 768, header_delta=10_000)
        self.post_error("flux_vae_encode", body, headers, needle="outside the body")
        body, headers = self.binary_image_request(768, 768)
        self.post_error("flux_vae_encode", body, {}, needle="not valid JSON")
        # BYTES in binary: the length prefix claims more than is there.
        prompt = bytes_binary([b"hello"])[:-2]
        header = json.dumps({"inputs": [{"name": "prompt", "datatype": "BYTES", "shape": [1],
                                         "parameters": {"binary_data_size": len(prompt)}}]})
        self.post_error("flux_text_encode", header.encode() + prompt,
                        {"Inference-Header-Content-Length": str(len(header))},
                        needle="runs past")
        self.assert_still_serving(self.conn)

    def test_oversized_body(self):
        conn = self.limited.connect()
        body = json.dumps({"inputs": [{"name": "image", "datatype": "FP32",
                                       "shape": [1, 3, 16, 24], "data": [0.5] * 1152}]}).encode()
        self.assertGreater(len(body), 4096)
        self.post_error("flux_vae_encode", body, want=413, needle="exceeds the limit of 4096",
                        conn=conn)
        status, _ = get_json(conn, "/v2/health/ready")  # drained: the connection is still good
        self.assertEqual(status, 200)
        conn.close()
        # A body announced far beyond the limit is refused before it is sent.
        sock = socket.create_connection((self.limited.host, self.limited.port), timeout=30)
        sock.sendall(b"POST /v2/models/flux_vae_encode/infer HTTP/1.1\r\nHost: x\r\n"
                     b"Content-Length: 1000000000000\r\n\r\n")
        reply = b""
        while True:
            chunk = sock.recv(65536)
            if not chunk:
                break
            reply += chunk
        sock.close()
        self.assertTrue(reply.startswith(b"HTTP/1.1 413"), reply[:100])
        self.assertIn(b"exceeds the limit", reply)
        small = self.limited.connect()
        self.assertEqual(get_json(small, "/v2/health/ready")[0], 200)
        small.close()

    def test_missing_content_length(self):
        sock = socket.create_connection((self.worker.host, self.worker.port), timeout=30)
        sock.sendall(b"POST /v2/models/normals/infer HTTP/1.1\r\nHost: x\r\n"
                     b"Transfer-Encoding: chunked\r\n\r\n0\r\n\r\n")
        reply = sock.recv(65536)
        sock.close()
        self.assertTrue(reply.startswith(b"HTTP/1.1 411"), reply[:100])
        self.assert_still_serving()


    def test_bearer_token(self):
        worker = WorkerProcess("--token-env", "E3D_TEST_TOKEN", env={"E3D_TEST_TOKEN": "s3cret"})
        try:
            conn = worker.connect()
            self.assertEqual(get_json(conn, "/v2/health/ready")[0], 200)  # health stays open
            status, body = get_json(conn, "/v2/models/normals")
            self.assertEqual(status, 401)
            self.assertIn("bearer token", body["error"])
            status, _, _ = request(conn, "POST", "/v2/models/flux_vae_encode/infer",
                                   self.image_request(), {"Authorization": "Bearer wrong"})
            self.assertEqual(status, 401)
            status, _, data = request(conn, "POST", "/v2/models/flux_vae_encode/infer",
                                      self.image_request(), {"Authorization": "Bearer s3cret"})
            self.assertEqual(status, 200, data)
            conn.close()
        finally:
            worker.close()


class OfflineTest(unittest.TestCase):
    """Checks that need no running worker."""

    def test_real_model_modules_compile(self):
        # They need torch to import, which CI lacks; at least they must be valid Python.
        for name in ("models_flux.py", "models_marigold.py", "triton_backend.py"):
            with tempfile.TemporaryDirectory() as tmp:
                py_compile.compile(os.path.join(WORKER_DIR, name),
                                   cfile=os.path.join(tmp, "x.pyc"), doraise=True)

    def test_triton_repository_matches_the_contract(self):
        # The checked-in Triton layout is make_repository.py's output: regenerate and compare.
        with tempfile.TemporaryDirectory() as tmp:
            subprocess.run([sys.executable, "-B",
                            os.path.join(WORKER_DIR, "triton", "make_repository.py"),
                            "--out", tmp], check=True, capture_output=True)
            checked_in = os.path.join(WORKER_DIR, "triton", "model_repository")
            for name in ("flux_vae_encode", "flux_vae_decode", "flux_text_encode",
                         "flux_velocity", "normals"):
                for part in ("config.pbtxt", os.path.join("1", "model.py")):
                    self.assertTrue(filecmp.cmp(os.path.join(tmp, name, part),
                                                os.path.join(checked_in, name, part),
                                                shallow=False), f"{name}/{part} is stale")

    def test_marigold_frame_conversion(self):
        sys.path.insert(0, WORKER_DIR)
        import contract

        # Marigold-E2E-FT's frame is (left, up, toward the camera): a surface facing the
        # viewer's right is (-1, 0, 0) there and (1, 0, 0) in DESIGN.md's view space.
        model = np.zeros((1, 3, 1, 2), np.float32)
        model[0, :, 0, 0] = [-1.0, 0.0, 0.0]
        model[0, :, 0, 1] = [0.6, 0.0, 0.8]  # tilted toward the viewer's left, facing them
        view = contract.marigold_to_view_space(model)
        np.testing.assert_array_equal(view[0, :, 0, 0], [1.0, 0.0, 0.0])
        np.testing.assert_allclose(view[0, :, 0, 1], [-0.6, 0.0, 0.8], atol=1e-7)
        np.testing.assert_array_equal(model[0, 0, 0, 0], -1.0)  # input untouched


class PromptCacheRecordFaultTest(unittest.TestCase):
    """Issue 14: prompt ids instead of embeddings, the --record log, --fault injection and the
    sphere normals modes of the stand-in."""

    @staticmethod
    def encode_prompt(conn, prompt, outputs=None):
        status, response = infer_json(conn, "flux_text_encode",
                                      {"prompt": np.array([prompt], dtype=object)},
                                      outputs=outputs, datatypes={"prompt": "BYTES"})
        return status, response

    @staticmethod
    def velocity_by_id(conn, inputs, pid):
        sent = {k: v for k, v in inputs.items()
                if k not in ("encoder_hidden_states", "pooled_projections", "txt_ids")}
        sent["prompt_id"] = np.array([pid.encode()], dtype=object)
        return infer_binary(conn, "flux_velocity", sent, {"prompt_id": "BYTES"})

    def text_inputs(self, conn, prompt):
        status, response = infer_binary(conn, "flux_text_encode",
                                        {"prompt": np.array([prompt], dtype=object)},
                                        {"prompt": "BYTES"})
        self.assertEqual(status, 200, response)
        return response

    def test_velocity_by_prompt_id_equals_inline_embeddings(self):
        worker = WorkerProcess("--stand-in-text-shape", "6x5", "--stand-in-pooled", "4")
        try:
            conn = worker.connect()
            text = self.text_inputs(conn, b"a cow")
            pid = text["prompt_id"].reshape(-1)[0].decode()
            inputs, _, _ = WorkerTest.velocity_inputs(None, 4, 6, 0.4, length=6, width=5,
                                                       pooled=4)
            inputs["encoder_hidden_states"] = text["prompt_embeds"]
            inputs["pooled_projections"] = text["pooled_prompt_embeds"]
            status, inline = infer_binary(conn, "flux_velocity", inputs)
            self.assertEqual(status, 200, inline)
            status, by_id = self.velocity_by_id(conn, inputs, pid)
            self.assertEqual(status, 200, by_id)
            np.testing.assert_array_equal(by_id["velocity"], inline["velocity"])
            # An id the worker never gave: 410, naming it and what to do.
            status, error = self.velocity_by_id(conn, inputs, "0" * 64)
            self.assertEqual(status, 410)
            self.assertIn("not cached", error["error"])
            # Both forms at once are refused.
            both = dict(inputs)
            both["prompt_id"] = np.array([pid.encode()], dtype=object)
            status, error = infer_binary(conn, "flux_velocity", both, {"prompt_id": "BYTES"})
            self.assertEqual(status, 400)
            conn.close()
        finally:
            worker.close()

    def test_prompt_cache_evicts_the_least_recently_used(self):
        worker = WorkerProcess("--stand-in-text-shape", "6x5", "--stand-in-pooled", "4",
                               "--prompt-cache", "1")
        try:
            conn = worker.connect()
            inputs, _, _ = WorkerTest.velocity_inputs(None, 2, 2, 0.4, length=6, width=5,
                                                       pooled=4)
            first = self.text_inputs(conn, b"first")["prompt_id"].reshape(-1)[0].decode()
            self.assertEqual(self.velocity_by_id(conn, inputs, first)[0], 200)
            second = self.text_inputs(conn, b"second")["prompt_id"].reshape(-1)[0].decode()
            self.assertEqual(self.velocity_by_id(conn, inputs, second)[0], 200)
            self.assertEqual(self.velocity_by_id(conn, inputs, first)[0], 410)
            conn.close()
        finally:
            worker.close()

    def test_record_logs_every_velocity_call_and_its_control(self):
        with tempfile.TemporaryDirectory() as folder:
            worker = WorkerProcess("--stand-in-text-shape", "6x5", "--stand-in-pooled", "4",
                                   "--record", folder)
            try:
                conn = worker.connect()
                inputs, _, ctrl = WorkerTest.velocity_inputs(None, 4, 6, 0.3, length=6, width=5,
                                                              pooled=4)
                for _ in range(2):
                    self.assertEqual(infer_binary(conn, "flux_velocity", inputs)[0], 200)
                conn.close()
            finally:
                worker.close()
            with open(os.path.join(folder, "velocity.jsonl")) as log:
                lines = [json.loads(line) for line in log]
            self.assertEqual([e["call"] for e in lines], [1, 2])
            self.assertEqual(lines[0]["tokens"], 6)
            self.assertAlmostEqual(lines[0]["sigma"], 0.3, places=6)
            raw = np.ascontiguousarray(pack(ctrl)[0], dtype="<f4").tobytes()
            self.assertEqual(lines[0]["control"], hashlib.sha256(raw).hexdigest())
            stored = os.path.join(folder, f"control_{lines[0]['control'][:16]}.f32")
            np.testing.assert_array_equal(np.fromfile(stored, "<f4"), pack(ctrl)[0].reshape(-1))

    def test_faults_answer_as_injected(self):
        inputs = {"image": np.zeros((1, 3, 8, 8), np.float32)}
        for mode, check in (("503", lambda st, out: st == 503),
                            ("500", lambda st, out: st == 500),
                            ("shape", lambda st, out: st == 200 and out["latent"].shape[-1] == 0),
                            ("dtype", lambda st, out: st == 200 and
                             out["latent"].dtype == np.int32),
                            ("nan", lambda st, out: st == 200 and
                             np.isnan(out["latent"]).all())):
            worker = WorkerProcess("--fault", f"flux_vae_encode:1:{mode}:1")
            try:
                conn = worker.connect()
                self.assertEqual(infer_binary(conn, "flux_vae_encode", inputs)[0], 200)
                status, out = infer_binary(conn, "flux_vae_encode", inputs)
                self.assertTrue(check(status, out), f"{mode}: {status} {out}")
                # COUNT 1: the call after is answered normally again.
                self.assertEqual(infer_binary(conn, "flux_vae_encode", inputs)[0], 200)
                conn.close()
            finally:
                worker.close()
        # exit: the worker process dies on the faulty call.
        worker = WorkerProcess("--fault", "flux_vae_encode:0:exit")
        try:
            conn = worker.connect()
            with self.assertRaises((ConnectionError, http.client.HTTPException, OSError)):
                infer_binary(conn, "flux_vae_encode", inputs)
            self.assertEqual(worker.proc.wait(timeout=10), 3)
        finally:
            worker.close()

    def test_sphere_normals_modes(self):
        h = w = 32
        yy, xx = np.mgrid[0:h, 0:w]
        fg = (((xx + 0.5 - 16) ** 2 + (yy + 0.5 - 16) ** 2) <= 12 ** 2).astype(np.float32)
        inputs = {"image": np.full((1, 3, h, w), 0.5, np.float32), "foreground": fg[None, None]}
        for mode, sx, sy in (("sphere", 1, 1), ("sphere-flip-x", -1, 1), ("sphere-flip-y", 1, -1)):
            worker = WorkerProcess("--stand-in-normals", mode)
            try:
                conn = worker.connect()
                status, out = infer_binary(conn, "normals", inputs)
                conn.close()
            finally:
                worker.close()
            self.assertEqual(status, 200)
            n = out["normals"][0]
            # Right of the centre the sphere faces right, above it faces up (y up).
            self.assertGreater(sx * n[0, 16, 26], 0.6)
            self.assertGreater(sy * n[1, 6, 16], 0.6)
            self.assertGreater(n[2, 16, 16], 0.99)
            np.testing.assert_allclose(np.linalg.norm(n[:, fg > 0.5], axis=0), 1.0, atol=1e-5)
            np.testing.assert_array_equal(n[:, 0, 0], [0.0, 0.0, 1.0])


class LoadTest(unittest.TestCase):
    """Issue 19: the bounded queue (503 with Retry-After, answered before the body), the request
    timeout, and 413 answered from the headers. The call that fills the queue is held by the
    `slow` fault (it keeps its slot until the queue turns another call away), and the tests wait
    for the worker to report it running (GET /v2's queue state), so that "the queue is full" is a
    fact, not a guess about timing."""

    ENCODE = "/v2/models/flux_vae_encode/infer"

    @staticmethod
    def wait_running(worker, n=1):
        conn = worker.connect()
        try:
            for _ in range(600):  # at most ~30 s: a broken worker fails the test, not hangs it
                status, meta = get_json(conn, "/v2")
                if status == 200 and meta["queue"]["running"] >= n:
                    return meta["queue"]
                threading.Event().wait(0.05)
        finally:
            conn.close()
        raise AssertionError("the held call never started")

    @staticmethod
    def slow_call(worker, results):
        conn = worker.connect()
        results.append(infer_binary(conn, "flux_vae_encode",
                                    {"image": np.zeros((1, 3, 8, 8), np.float32)}))
        conn.close()

    @staticmethod
    def headers_only(worker, path, length):
        """Sends a POST's headers and no body; returns the answer's head and the socket."""
        sock = socket.create_connection((worker.host, worker.port), timeout=10)
        sock.sendall(f"POST {path} HTTP/1.1\r\nHost: x\r\nContent-Length: {length}\r\n\r\n"
                     .encode())
        reply = b""
        while b"\r\n\r\n" not in reply:
            chunk = sock.recv(65536)  # times out (test error) if the worker waits for the body
            if not chunk:
                break
            reply += chunk
        return reply, sock

    def test_full_queue_is_refused_with_503_before_the_body(self):
        worker = WorkerProcess("--slots", "1", "--max-queue", "0",
                               "--fault", "flux_vae_encode:0:slow:1")
        try:
            results = []
            held = threading.Thread(target=self.slow_call, args=(worker, results))
            held.start()
            queue = self.wait_running(worker)
            self.assertEqual((queue["slots"], queue["max_queue"]), (1, 0))
            reply, sock = self.headers_only(worker, self.ENCODE, 200)
            self.assertTrue(reply.startswith(b"HTTP/1.1 503"), reply[:200])
            self.assertIn(b"Retry-After: 1\r\n", reply)
            # The refusal is answered, the body then read and dropped: the connection goes on.
            while not reply.endswith(b"}"):
                reply += sock.recv(65536)
            self.assertIn(b"worker busy: 1 call(s) running and 0 waiting", reply)
            sock.sendall(b" " * 200 + b"GET /v2/health/ready HTTP/1.1\r\nHost: x\r\n\r\n")
            self.assertTrue(sock.recv(65536).startswith(b"HTTP/1.1 200"))
            sock.close()
            # Health and metadata are not queued.
            conn = worker.connect()
            self.assertEqual(get_json(conn, "/v2/health/ready")[0], 200)
            self.assertEqual(get_json(conn, "/v2/models/normals")[0], 200)
            conn.close()
            held.join(30)
            self.assertEqual(results[0][0], 200)
            # The slot is free again: the next call runs.
            conn = worker.connect()
            status, _ = infer_binary(conn, "flux_vae_encode",
                                     {"image": np.zeros((1, 3, 8, 8), np.float32)})
            self.assertEqual(status, 200)
            self.assertEqual(get_json(conn, "/v2")[1]["queue"]["refused"], 1)
            conn.close()
        finally:
            worker.close()

    def test_a_call_waiting_past_the_request_timeout_gets_503(self):
        worker = WorkerProcess("--slots", "1", "--max-queue", "1", "--request-timeout", "0.5",
                               "--fault", "flux_vae_encode:0:slow:1")
        try:
            results = []
            held = threading.Thread(target=self.slow_call, args=(worker, results))
            held.start()
            self.wait_running(worker)
            conn = worker.connect()
            status, headers, data = request(
                conn, "POST", self.ENCODE, json.dumps({"inputs": [{
                    "name": "image", "datatype": "FP32", "shape": [1, 3, 8, 8],
                    "data": [0.0] * 192}]}).encode())
            self.assertEqual(status, 503, data)
            self.assertIn("request timeout of 0.5 s", json.loads(data)["error"])
            self.assertGreaterEqual(int(headers["retry-after"]), 1)
            self.assertEqual(get_json(conn, "/v2")[1]["queue"]["timed_out"], 1)
            conn.close()
            held.join(30)
            self.assertEqual(results[0][0], 200)
        finally:
            worker.close()

    def test_413_is_answered_before_the_body_and_the_connection_goes_on(self):
        worker = WorkerProcess("--max-body-bytes", "4096")
        try:
            reply, sock = self.headers_only(worker, self.ENCODE, 5000)
            self.assertTrue(reply.startswith(b"HTTP/1.1 413"), reply[:200])
            while not reply.endswith(b"}"):
                reply += sock.recv(65536)
            self.assertIn(b"request body of 5000 bytes exceeds the limit of 4096", reply)
            # The body the client sends anyway is dropped; the next request on the connection
            # is answered.
            sock.sendall(b"x" * 5000 + b"GET /v2/health/ready HTTP/1.1\r\nHost: x\r\n\r\n")
            self.assertTrue(sock.recv(65536).startswith(b"HTTP/1.1 200"))
            sock.close()
        finally:
            worker.close()


if __name__ == "__main__":
    unittest.main(verbosity=2)
