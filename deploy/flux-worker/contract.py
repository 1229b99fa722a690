"""The tensor contract of issue 8: the five models' names, inputs and outputs, and the checks
that every implementation (stand-in or real) applies to a request before computing anything.

Tensors are NCHW like diffusers, batch 1.
- flux_vae_encode: image FP32 [1,3,H,W] in [-1,1] -> latent FP32 [1,C,H/f,W/f] in diffusion
  space, (z - shift) * scale (FLUX: C = 16, f = 8, scale 0.3611, shift 0.1159).
- flux_vae_decode: latent FP32 [1,C,h,w] (diffusion space) -> image FP32 [1,3,h*f,w*f] in [-1,1].
- flux_text_encode: prompt BYTES [1] -> prompt_embeds FP32 [1,L,D] (T5; FLUX L = 512, D = 4096),
  pooled_prompt_embeds FP32 [1,P] (CLIP; FLUX P = 768), prompt_id BYTES [1]: the worker keeps the
  two embeddings under that id (PromptCache) for its velocity model (issue 14).
- flux_velocity: hidden_states FP32 [1,N,K] (2x2-packed latent tokens, K = 8C with the packed
  depth-control latent appended, 4C without), timestep FP32 [1] = sigma in [0,1], guidance FP32
  [1], img_ids FP32 [N,3], and the text either as prompt_id BYTES [1] (an id flux_text_encode
  returned; HTTP 410 when the worker no longer holds it) or as encoder_hidden_states FP32 [1,L,D]
  with pooled_projections FP32 [1,P]; txt_ids FP32 [L,3] optional (zeros) -> velocity FP32
  [1,N,4C], v = eps - x0.
- normals: image FP32 [1,3,H,W] RGB in [0,1], foreground FP32 [1,1,H,W] -> normals FP32
  [1,3,H,W], unit view-space normals (x right, y up, z toward the camera), background (0,0,1).
"""

import collections
import hashlib
import threading

import numpy as np

from protocol import ProtocolError, TensorSpec

# FLUX.1 VAE constants (diffusers AutoencoderKL config of black-forest-labs/FLUX.1-*).
FLUX_SCALING = 0.3611
FLUX_SHIFT = 0.1159
FLUX_CHANNELS = 16
FLUX_FACTOR = 8
T5_LENGTH = 512
T5_WIDTH = 4096
CLIP_WIDTH = 768

NAMES = ("flux_vae_encode", "flux_vae_decode", "flux_text_encode", "flux_velocity", "normals")
# The status of a velocity call naming a prompt id this worker does not hold (contract.hpp).
PROMPT_NOT_CACHED = 410


def prompt_id_of(prompt_bytes):
    """The id of a prompt: the hex SHA-256 of its UTF-8 bytes (the same text, the same id)."""
    return hashlib.sha256(bytes(prompt_bytes)).hexdigest()


class PromptCache:
    """The text encoder's outputs kept per prompt id for the velocity model, so that a velocity
    call names its prompt instead of carrying 8 MiB of embeddings (issue 14). Least recently used
    entries go beyond `capacity` (0: nothing is kept, every id is unknown). Thread-safe."""

    def __init__(self, capacity=16):
        self.capacity = max(0, int(capacity))
        self.entries = collections.OrderedDict()
        self.lock = threading.Lock()

    def put(self, prompt_id, embeds, pooled):
        with self.lock:
            if self.capacity == 0:
                return
            self.entries[prompt_id] = (embeds, pooled)
            self.entries.move_to_end(prompt_id)
            while len(self.entries) > self.capacity:
                self.entries.popitem(last=False)

    def get(self, prompt_id):
        with self.lock:
            item = self.entries.get(prompt_id)
            if item is not None:
                self.entries.move_to_end(prompt_id)
            return item


class Model:
    """A served model: its declared tensors and infer({name: array}) -> {name: array}.

    infer raises ProtocolError(400, ...) for a request that is well-formed but unusable (an image
    size that is not a multiple of the factor, inconsistent token counts); any other exception is
    a model failure and is answered with 500.
    """

    platform = "python"

    def __init__(self, name, inputs, outputs):
        self.name = name
        self.inputs = {spec.name: spec for spec in inputs}
        self.input_order = list(inputs)
        self.outputs = list(outputs)

    def metadata(self):
        return {
            "name": self.name,
            "versions": ["1"],
            "platform": self.platform,
            "inputs": [spec.metadata() for spec in self.input_order],
            "outputs": [spec.metadata() for spec in self.outputs],
        }

    def infer(self, tensors):
        raise NotImplementedError


def encode_specs(channels):
    return ([TensorSpec("image", "FP32", [1, 3, -1, -1])],
            [TensorSpec("latent", "FP32", [1, channels, -1, -1])])


def decode_specs(channels):
    return ([TensorSpec("latent", "FP32", [1, channels, -1, -1])],
            [TensorSpec("image", "FP32", [1, 3, -1, -1])])


def text_specs(length, width, pooled):
    return ([TensorSpec("prompt", "BYTES", [1])],
            [TensorSpec("prompt_embeds", "FP32", [1, length, width]),
             TensorSpec("pooled_prompt_embeds", "FP32", [1, pooled]),
             TensorSpec("prompt_id", "BYTES", [1])])


def velocity_specs(channels, control, length, width, pooled):
    k = (8 if control else 4) * channels
    return ([TensorSpec("hidden_states", "FP32", [1, -1, k]),
             TensorSpec("timestep", "FP32", [1]),
             TensorSpec("guidance", "FP32", [1]),
             TensorSpec("encoder_hidden_states", "FP32", [1, length, width], optional=True),
             TensorSpec("pooled_projections", "FP32", [1, pooled], optional=True),
             TensorSpec("prompt_id", "BYTES", [1], optional=True),
             TensorSpec("img_ids", "FP32", [-1, 3]),
             TensorSpec("txt_ids", "FP32", [length, 3], optional=True)],
            [TensorSpec("velocity", "FP32", [1, -1, 4 * channels])])


def encode_text(prompt_bytes, embeds, pooled, cache):
    """The text model's outputs for a prompt whose embeddings were computed: the two arrays plus
    the prompt's id, and the embeddings kept in `cache` under that id."""
    pid = prompt_id_of(prompt_bytes)
    cache.put(pid, embeds, pooled)
    return {"prompt_embeds": embeds, "pooled_prompt_embeds": pooled,
            "prompt_id": np.array([pid.encode("ascii")], dtype=object)}


def velocity_text(tensors, cache, length):
    """(encoder_hidden_states, pooled_projections, txt_ids) of a velocity request: from the cache
    when it names a prompt_id (ProtocolError 410 when the id is not held), else the two inputs
    themselves (ProtocolError 400 when one is missing); txt_ids default to zeros."""
    if "prompt_id" in tensors:
        if "encoder_hidden_states" in tensors or "pooled_projections" in tensors:
            raise ProtocolError(400, "give either 'prompt_id' or the embeddings, not both")
        raw = tensors["prompt_id"].reshape(-1)[0]
        pid = raw.decode("utf-8", "replace") if isinstance(raw, bytes) else str(raw)
        item = cache.get(pid)
        if item is None:
            raise ProtocolError(PROMPT_NOT_CACHED, f"prompt id '{pid}' is not cached on this "
                                f"worker (evicted, or never encoded here); encode the prompt "
                                f"with flux_text_encode again")
        embeds, pooled = item
    else:
        missing = [n for n in ("encoder_hidden_states", "pooled_projections") if n not in tensors]
        if missing:
            raise ProtocolError(400, f"missing input(s) {', '.join(missing)}: give the prompt's "
                                f"embeddings or its 'prompt_id'")
        embeds, pooled = tensors["encoder_hidden_states"], tensors["pooled_projections"]
    txt_ids = tensors.get("txt_ids")
    if txt_ids is None:
        txt_ids = np.zeros((embeds.shape[1] if embeds.ndim == 3 else length, 3), np.float32)
    return embeds, pooled, txt_ids


def normals_specs():
    return ([TensorSpec("image", "FP32", [1, 3, -1, -1]),
             TensorSpec("foreground", "FP32", [1, 1, -1, -1])],
            [TensorSpec("normals", "FP32", [1, 3, -1, -1])])


def check_finite(tensors):
    for name, arr in tensors.items():
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise ProtocolError(400, f"input '{name}' holds NaN or infinite values")


def check_image_size(name, arr, factor):
    """The image (or latent) spatial size must be positive and a multiple of factor."""
    height, width = arr.shape[-2:]
    if height == 0 or width == 0 or height % factor or width % factor:
        raise ProtocolError(400, f"input '{name}': size {height}x{width} must be a positive "
                            f"multiple of {factor} in both dimensions")


def check_velocity_inputs(tensors):
    """Checks that apply whatever computes the velocity; returns (sigma, guidance)."""
    check_finite(tensors)
    tokens = tensors["hidden_states"].shape[1]
    if tokens == 0:
        raise ProtocolError(400, "input 'hidden_states' has no tokens")
    if tensors["img_ids"].shape[0] != tokens:
        raise ProtocolError(400, f"input 'img_ids' has {tensors['img_ids'].shape[0]} rows but "
                            f"'hidden_states' has {tokens} tokens; send one (0, i, j) row per "
                            f"token")
    sigma = float(tensors["timestep"][0])
    if not 0.0 <= sigma <= 1.0:
        raise ProtocolError(400, f"input 'timestep' must be sigma in [0, 1] (the transformer "
                            f"multiplies it by 1000 itself), got {sigma}")
    return sigma, float(tensors["guidance"][0])


def check_normals_inputs(tensors):
    check_finite(tensors)
    image, foreground = tensors["image"], tensors["foreground"]
    if image.shape[2:] != foreground.shape[2:]:
        raise ProtocolError(400, f"input 'foreground' is {foreground.shape[2]}x"
                            f"{foreground.shape[3]} but 'image' is {image.shape[2]}x"
                            f"{image.shape[3]}")
    if image.shape[2] == 0 or image.shape[3] == 0:
        raise ProtocolError(400, "input 'image' is empty")


def marigold_to_view_space(normals):
    """Marigold-E2E-FT normals [1,3,H,W] in the model's frame (x left, y up, z toward the camera;
    derivation in models_marigold.py and README.md) -> DESIGN.md's view space (x right, y up,
    z toward the camera): the x component changes sign."""
    out = np.array(normals, dtype=np.float32, copy=True)
    out[:, 0] = -out[:, 0]
    return out


def prompt_text(tensors):
    raw = tensors["prompt"].reshape(-1)[0]
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ProtocolError(400, "input 'prompt' is not valid UTF-8") from None
