"""FLUX.1-Depth-dev behind the tensor contract: the four flux_* models over diffusers'
FluxControlPipeline components (FluxTransformer2DModel, AutoencoderKL, T5EncoderModel,
CLIPTextModel). Imported only without --stand-in; needs torch, diffusers, a GPU and the weights.

NOT RUN in this project's CI (no GPU there): written from diffusers' FluxControlPipeline source
(encode_prompt, the control-latent encoding, the transformer call of its denoising loop). Every
step below mirrors one line of that pipeline:
- control/image latents: vae.encode(image).latent_dist, then (z - shift_factor) * scaling_factor;
  we take the distribution's mode (its mean) instead of a sample so encoding is deterministic.
- decode: latent / scaling_factor + shift_factor, vae.decode, clamped to [-1, 1].
- text: pipeline.encode_prompt(prompt, max_sequence_length=512) -> T5 prompt_embeds [1,512,4096]
  and CLIP pooled_prompt_embeds [1,768]; kept in the worker's PromptCache under prompt_id, which
  velocity calls name instead of sending the 8 MiB of embeddings every step (issue 14).
- velocity: transformer(hidden_states, timestep=sigma, guidance, pooled_projections,
  encoder_hidden_states, txt_ids, img_ids); the pipeline passes t/1000 = sigma and the transformer
  multiplies timestep and guidance by 1000 inside. Its output is what
  FlowMatchEulerDiscreteScheduler steps with x <- x + (sigma_next - sigma) * out, i.e. v = eps - x0.
"""

import numpy as np
import torch

import contract
from contract import Model

DTYPE = torch.bfloat16


# Which pipeline components each served model needs; the others are not loaded (diffusers
# accepts None for a component), so a worker or a Triton instance serving only the text encoder
# does not hold the 12B transformer.
COMPONENTS = {
    "flux_vae_encode": {"vae"},
    "flux_vae_decode": {"vae"},
    "flux_text_encode": {"text_encoder", "text_encoder_2", "tokenizer", "tokenizer_2"},
    "flux_velocity": {"transformer"},
}
ALL_COMPONENTS = set().union(*COMPONENTS.values())


def load_pipeline(repo, device, quantize, cpu_offload, names, vae_tiling=False):
    from diffusers import FluxControlPipeline

    needed = set().union(*(COMPONENTS[n] for n in names))
    kwargs = {"torch_dtype": DTYPE}
    kwargs.update({c: None for c in ALL_COMPONENTS - needed})
    if quantize == "int8":
        # 8-bit weights (bitsandbytes LLM.int8) for the two large parts: the 12B transformer and
        # the 4.7B T5 encoder, as in diffusers' Flux quantization example.
        from diffusers import BitsAndBytesConfig as DiffusersBitsAndBytesConfig
        from diffusers import FluxTransformer2DModel
        from transformers import BitsAndBytesConfig, T5EncoderModel

        if "transformer" in needed:
            kwargs["transformer"] = FluxTransformer2DModel.from_pretrained(
                repo, subfolder="transformer", torch_dtype=DTYPE,
                quantization_config=DiffusersBitsAndBytesConfig(load_in_8bit=True))
        if "text_encoder_2" in needed:
            kwargs["text_encoder_2"] = T5EncoderModel.from_pretrained(
                repo, subfolder="text_encoder_2", torch_dtype=DTYPE,
                quantization_config=BitsAndBytesConfig(load_in_8bit=True))
    pipe = FluxControlPipeline.from_pretrained(repo, **kwargs)
    if cpu_offload:
        pipe.enable_model_cpu_offload(device=device)
    elif quantize == "int8":
        # bitsandbytes placed the quantized modules on the GPU while loading; they refuse .to().
        for name in ("vae", "text_encoder"):
            if getattr(pipe, name, None) is not None:
                getattr(pipe, name).to(device)
    else:
        pipe.to(device)
    if vae_tiling and pipe.vae is not None:
        pipe.vae.enable_tiling()
    pipe.set_progress_bar_config(disable=True)
    return pipe


class FluxParts:
    """The loaded pipeline and the sizes the contract's metadata is built from (read from the
    component configs, so that they are known for components that are not loaded)."""

    def __init__(self, repo, device, quantize, cpu_offload, names, vae_tiling=False,
                 prompt_cache=16):
        from diffusers import AutoencoderKL, FluxTransformer2DModel
        from transformers import AutoConfig

        vae = AutoencoderKL.load_config(repo, subfolder="vae")
        transformer = FluxTransformer2DModel.load_config(repo, subfolder="transformer")
        self.scaling, self.shift = vae["scaling_factor"], vae["shift_factor"]
        self.channels = vae["latent_channels"]
        self.factor = 2 ** (len(vae["block_out_channels"]) - 1)
        self.control = transformer["in_channels"] == 8 * self.channels
        if not self.control and transformer["in_channels"] != 4 * self.channels:
            raise RuntimeError(f"{repo}: transformer takes {transformer['in_channels']} values "
                               f"per token, expected {4 * self.channels} or {8 * self.channels}")
        self.length = contract.T5_LENGTH
        self.width = AutoConfig.from_pretrained(repo, subfolder="text_encoder_2").d_model
        self.pooled = AutoConfig.from_pretrained(repo, subfolder="text_encoder").hidden_size
        self.pipe = load_pipeline(repo, device, quantize, cpu_offload, names, vae_tiling)
        # Shared by the text encoder and the velocity model (contract.PromptCache).
        self.prompts = contract.PromptCache(prompt_cache)
        self.device = self.pipe._execution_device

    def tensor(self, array, dtype):
        return torch.from_numpy(np.ascontiguousarray(array)).to(self.device, dtype)


def _numpy(tensor):
    return tensor.detach().float().cpu().numpy()


class FluxEncode(Model):
    platform = "diffusers_flux"

    def __init__(self, parts):
        super().__init__("flux_vae_encode", *contract.encode_specs(parts.channels))
        self.parts = parts

    @torch.inference_mode()
    def infer(self, tensors):
        contract.check_finite(tensors)
        contract.check_image_size("image", tensors["image"], self.parts.factor)
        p = self.parts
        image = p.tensor(np.clip(tensors["image"], -1.0, 1.0), p.pipe.vae.dtype)
        z = p.pipe.vae.encode(image).latent_dist.mode()
        return {"latent": _numpy((z - p.shift) * p.scaling)}


class FluxDecode(Model):
    platform = "diffusers_flux"

    def __init__(self, parts):
        super().__init__("flux_vae_decode", *contract.decode_specs(parts.channels))
        self.parts = parts

    @torch.inference_mode()
    def infer(self, tensors):
        contract.check_finite(tensors)
        contract.check_image_size("latent", tensors["latent"], 1)
        p = self.parts
        z = p.tensor(tensors["latent"], p.pipe.vae.dtype) / p.scaling + p.shift
        image = p.pipe.vae.decode(z, return_dict=False)[0]
        return {"image": _numpy(image.clamp(-1.0, 1.0))}


class FluxTextEncode(Model):
    platform = "diffusers_flux"

    def __init__(self, parts):
        super().__init__("flux_text_encode",
                         *contract.text_specs(parts.length, parts.width, parts.pooled))
        self.parts = parts

    @torch.inference_mode()
    def infer(self, tensors):
        prompt = contract.prompt_text(tensors)
        p = self.parts
        embeds, pooled, _ = p.pipe.encode_prompt(prompt=prompt, prompt_2=None, device=p.device,
                                                 num_images_per_prompt=1,
                                                 max_sequence_length=p.length)
        return contract.encode_text(tensors["prompt"].reshape(-1)[0], _numpy(embeds),
                                    _numpy(pooled), p.prompts)


class FluxVelocity(Model):
    platform = "diffusers_flux"

    def __init__(self, parts):
        super().__init__("flux_velocity",
                         *contract.velocity_specs(parts.channels, parts.control, parts.length,
                                                  parts.width, parts.pooled))
        self.parts = parts

    @torch.inference_mode()
    def infer(self, tensors):
        sigma, guidance = contract.check_velocity_inputs(tensors)
        p = self.parts
        embeds, pooled, txt_ids = contract.velocity_text(tensors, p.prompts, p.length)
        # The pipeline runs the transformer in the embeddings' dtype (bf16), the timestep
        # included; guidance stays float32 there too.
        out = p.pipe.transformer(
            hidden_states=p.tensor(tensors["hidden_states"], DTYPE),
            timestep=torch.tensor([sigma], device=p.device, dtype=DTYPE),
            guidance=torch.tensor([guidance], device=p.device, dtype=torch.float32),
            pooled_projections=p.tensor(pooled, DTYPE),
            encoder_hidden_states=p.tensor(embeds, DTYPE),
            txt_ids=p.tensor(txt_ids, DTYPE),
            img_ids=p.tensor(tensors["img_ids"], DTYPE),
            return_dict=False)[0]
        return {"velocity": _numpy(out)}


def build(repo, device, quantize, cpu_offload, names, vae_tiling=False, prompt_cache=16):
    """The requested flux_* models (names), sharing one pipeline holding only what they need."""
    parts = FluxParts(repo, device, quantize, cpu_offload, names, vae_tiling, prompt_cache)
    kinds = {"flux_vae_encode": FluxEncode, "flux_vae_decode": FluxDecode,
             "flux_text_encode": FluxTextEncode, "flux_velocity": FluxVelocity}
    return {name: kinds[name](parts) for name in names}
