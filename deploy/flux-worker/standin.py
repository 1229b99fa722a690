"""Stand-in models: numpy functions with the contract's names, datatypes and shapes whose outputs
are closed-form, so that a test (Python or C++) can predict every value. They are NOT models of
anything: they exist to test the HTTP and tensor-contract layers without a GPU or weights.

Definitions (C = 16 latent channels, f = 8, s = FLUX_SCALING, t = FLUX_SHIFT):
- flux_vae_encode: box = f x f block average of the [-1,1] image (3 x H/f x W/f);
  z[c] = sum_k A[c,k] box[k] with A[c,k] = cos(0.5 (c+1)(k+1)) (C x 3, full column rank);
  latent = (z - t) * s, like the real worker's diffusion-space latent.
- flux_vae_decode: z = latent / s + t; rgb = pinv(A) z; every latent pixel becomes an f x f block;
  clipped to [-1,1]. So decode(encode(image)) is the block-averaged image (inside [-1,1]).
- flux_text_encode: b = the prompt's UTF-8 bytes (n of them); prompt_embeds[0,l,:] = b[l]/255
  for l < min(n, L), 0 for the padding rows; pooled_prompt_embeds[0,p] = m (p+1)/P with
  m = mean(b)/255 (0 for an empty prompt); prompt_id = SHA-256 of b, the embeddings kept under it.
- flux_velocity: with x the first 4C values of each token, ctrl the next 4C (the packed control
  latent; zero when the model takes no control), (i, j) = img_ids[n, 1:3], k the index inside the
  token, E and P the text (the inputs, or the embeddings kept under prompt_id) and g the guidance:
      x0_hat[n,k] = ctrl[n,k] + 0.01 i + 0.001 j + 0.0001 k + mean(E) + mean(P) + 0.01 g
      velocity = (x - x0_hat) / sigma
  i.e. the exact rectified-flow velocity toward x0_hat, so an Euler run to sigma = 0 lands on
  x0_hat exactly. sigma must be > 0.
- normals, mode "luminance" (the default): luminance Y = 0.2126 R + 0.7152 G + 0.0722 B read as a
  height field h = 8 Y (pixels); with numpy.gradient's per-pixel derivatives (central inside,
  one-sided at the border), n = normalize(-dh/dcol, +dh/drow, 1) (x right, y up = -row, z toward
  the camera); pixels with foreground < 0.5 get (0, 0, 1).
  Mode "sphere": the normals of the sphere whose silhouette is the foreground's disc (centre the
  foreground's centroid of pixel centres, radius sqrt(area / pi)): x = (col + 0.5 - cx) / r,
  y = -(row + 0.5 - cy) / r, z = sqrt(max(0, 1 - x^2 - y^2)), normalized. "sphere-flip-x" and
  "sphere-flip-y" negate x or y (a predictor in another frame), for `elevate3d doctor`'s checks.
"""

import numpy as np

import contract
from contract import Model
from protocol import ProtocolError

OFFSET_I = 0.01
OFFSET_J = 0.001
OFFSET_K = 0.0001
GUIDANCE_WEIGHT = 0.01
RELIEF_SCALE = 8.0
LUMA = (0.2126, 0.7152, 0.0722)


def mixing_matrix(channels):
    c = np.arange(channels, dtype=np.float64)[:, None] + 1.0
    k = np.arange(3, dtype=np.float64)[None, :] + 1.0
    return np.cos(0.5 * c * k)


class StandInEncode(Model):
    platform = "elevate3d_standin"

    def __init__(self, channels):
        super().__init__("flux_vae_encode", *contract.encode_specs(channels))
        self.mix = mixing_matrix(channels)

    def infer(self, tensors):
        image = tensors["image"]
        contract.check_finite(tensors)
        contract.check_image_size("image", image, contract.FLUX_FACTOR)
        f = contract.FLUX_FACTOR
        _, _, height, width = image.shape
        box = image.astype(np.float64).reshape(3, height // f, f, width // f, f).mean(axis=(2, 4))
        z = np.einsum("ck,khw->chw", self.mix, box)
        latent = (z - contract.FLUX_SHIFT) * contract.FLUX_SCALING
        return {"latent": latent[None].astype(np.float32)}


class StandInDecode(Model):
    platform = "elevate3d_standin"

    def __init__(self, channels):
        super().__init__("flux_vae_decode", *contract.decode_specs(channels))
        self.unmix = np.linalg.pinv(mixing_matrix(channels))

    def infer(self, tensors):
        latent = tensors["latent"]
        contract.check_finite(tensors)
        contract.check_image_size("latent", latent, 1)
        z = latent[0].astype(np.float64) / contract.FLUX_SCALING + contract.FLUX_SHIFT
        rgb = np.einsum("kc,chw->khw", self.unmix, z)
        f = contract.FLUX_FACTOR
        image = np.repeat(np.repeat(rgb, f, axis=1), f, axis=2)
        return {"image": np.clip(image, -1.0, 1.0)[None].astype(np.float32)}


class StandInTextEncode(Model):
    platform = "elevate3d_standin"

    def __init__(self, length, width, pooled, cache):
        super().__init__("flux_text_encode", *contract.text_specs(length, width, pooled))
        self.length, self.width, self.pooled = length, width, pooled
        self.cache = cache

    def infer(self, tensors):
        contract.prompt_text(tensors)  # rejects invalid UTF-8 like the real tokenizer would
        raw = np.frombuffer(tensors["prompt"].reshape(-1)[0], dtype=np.uint8).astype(np.float64)
        embeds = np.zeros((1, self.length, self.width), dtype=np.float32)
        rows = min(raw.size, self.length)
        embeds[0, :rows, :] = (raw[:rows] / 255.0)[:, None]
        mean = raw.mean() / 255.0 if raw.size else 0.0
        pooled = mean * (np.arange(self.pooled, dtype=np.float64) + 1.0) / self.pooled
        return contract.encode_text(tensors["prompt"].reshape(-1)[0], embeds,
                                    pooled[None].astype(np.float32), self.cache)


class StandInVelocity(Model):
    platform = "elevate3d_standin"

    def __init__(self, channels, control, length, width, pooled, cache):
        super().__init__("flux_velocity",
                         *contract.velocity_specs(channels, control, length, width, pooled))
        self.channels, self.control, self.length = channels, control, length
        self.cache = cache

    def infer(self, tensors):
        sigma, guidance = contract.check_velocity_inputs(tensors)
        if sigma <= 0.0:
            raise ProtocolError(400, "input 'timestep': the stand-in velocity needs sigma > 0")
        hidden = tensors["hidden_states"][0].astype(np.float64)
        width = 4 * self.channels
        x = hidden[:, :width]
        x0 = hidden[:, width:2 * width].copy() if self.control else np.zeros_like(x)
        ids = tensors["img_ids"].astype(np.float64)
        x0 += (OFFSET_I * ids[:, 1:2] + OFFSET_J * ids[:, 2:3] +
               OFFSET_K * np.arange(width, dtype=np.float64)[None, :])
        embeds, pooled, _ = contract.velocity_text(tensors, self.cache, self.length)
        x0 += (embeds.astype(np.float64).mean() + pooled.astype(np.float64).mean() +
               GUIDANCE_WEIGHT * guidance)
        return {"velocity": ((x - x0) / sigma)[None].astype(np.float32)}


NORMALS_MODES = ("luminance", "sphere", "sphere-flip-x", "sphere-flip-y")


def sphere_normals(foreground):
    """[3,H,W] normals of the sphere whose silhouette is the foreground disc (docstring above)."""
    rows, cols = np.nonzero(foreground >= 0.5)
    n = np.zeros((3,) + foreground.shape)
    n[2] = 1.0
    if rows.size == 0:
        return n
    cy, cx = rows.mean() + 0.5, cols.mean() + 0.5
    radius = max(np.sqrt(rows.size / np.pi), 1e-6)
    x = (cols + 0.5 - cx) / radius
    y = -(rows + 0.5 - cy) / radius
    z = np.sqrt(np.maximum(0.0, 1.0 - x * x - y * y))
    length = np.sqrt(x * x + y * y + z * z)
    n[0, rows, cols], n[1, rows, cols], n[2, rows, cols] = x / length, y / length, z / length
    return n


class StandInNormals(Model):
    platform = "elevate3d_standin"

    def __init__(self, mode="luminance"):
        super().__init__("normals", *contract.normals_specs())
        if mode not in NORMALS_MODES:
            raise ValueError(f"normals mode {mode!r}; choose from {', '.join(NORMALS_MODES)}")
        self.mode = mode

    def infer(self, tensors):
        contract.check_normals_inputs(tensors)
        if self.mode != "luminance":
            n = sphere_normals(tensors["foreground"][0, 0])
            if self.mode == "sphere-flip-x":
                n[0] = -n[0]
            elif self.mode == "sphere-flip-y":
                n[1] = -n[1]
            return {"normals": n[None].astype(np.float32)}
        rgb = tensors["image"][0].astype(np.float64)
        luma = LUMA[0] * rgb[0] + LUMA[1] * rgb[1] + LUMA[2] * rgb[2]
        height = RELIEF_SCALE * luma
        if min(height.shape) >= 2:
            d_row, d_col = np.gradient(height)
        else:  # numpy.gradient needs two samples along an axis
            d_row = np.gradient(height, axis=0) if height.shape[0] >= 2 else np.zeros_like(height)
            d_col = np.gradient(height, axis=1) if height.shape[1] >= 2 else np.zeros_like(height)
        n = np.stack([-d_col, d_row, np.ones_like(height)])
        n /= np.linalg.norm(n, axis=0, keepdims=True)
        background = tensors["foreground"][0, 0] < 0.5
        n[:, background] = np.array([0.0, 0.0, 1.0])[:, None]
        return {"normals": n[None].astype(np.float32)}


def build(channels=contract.FLUX_CHANNELS, control=True, length=contract.T5_LENGTH,
          width=contract.T5_WIDTH, pooled=contract.CLIP_WIDTH, normals="luminance",
          prompt_cache=16):
    """All five stand-in models, by name; the text encoder and the velocity share one
    PromptCache of `prompt_cache` entries."""
    cache = contract.PromptCache(prompt_cache)
    models = [StandInEncode(channels), StandInDecode(channels),
              StandInTextEncode(length, width, pooled, cache),
              StandInVelocity(channels, control, length, width, pooled, cache),
              StandInNormals(normals)]
    return {m.name: m for m in models}
