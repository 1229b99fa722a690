"""Marigold-E2E-FT normals (GonzaloMG/marigold-e2e-ft-normals) behind the contract's `normals`
model. Imported only without --stand-in; needs torch, diffusers, a GPU and the weights.

NOT RUN in this project's CI (no GPU there). Written from the authors' inference code
(VisualComputingInstitute/diffusion-e2e-ft, Marigold/marigold/marigold_pipeline.py and README):
the end-to-end fine-tuned model is a single-step deterministic predictor, so the normal latent
starts from zeros, one DDIM step with "trailing" timestep spacing (t = 999), ensemble size 1,
processing resolution 768 on the longer side:
  rgb in [-1,1] -> vae.encoder -> quant_conv -> mean * scaling_factor = image latent
  unet(cat[image latent, zeros], t, empty-prompt CLIP embedding) -> DDIM step -> normal latent
  vae.decode(latent / scaling_factor) -> clip to [-1,1] -> unit length -> resize to the input.

Frame conversion (derived, documented in README.md): the model's output frame is
(x left, y up, z toward the camera). Its training targets (training/dataloaders/load.py) take
Hypersim's camera-space normals (OpenGL: x right, y up, z backward), flip y and z to OpenCV
(x right, y down, z forward), orient them toward the camera, then negate all three: (left, up,
toward the camera). This matches the frame of the DSINE ground truth it is benchmarked against
without conversion, and the Elevate3D authors' code flips the red (x) channel of its output.
DESIGN.md's view space is (x right, y up, z toward the camera), so n_view = (-n_x, n_y, n_z)
(contract.marigold_to_view_space).
"""

import numpy as np
import torch
import torch.nn.functional as F

import contract
from contract import Model

DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}


def processing_size(height, width, resolution):
    """Longer side = resolution (0 keeps the input size), both sides multiples of 8 (the VAE)."""
    scale = 1.0 if resolution <= 0 else resolution / max(height, width)
    return (max(8, int(round(height * scale / 8)) * 8), max(8, int(round(width * scale / 8)) * 8))


class MarigoldNormals(Model):
    platform = "diffusers_marigold_e2e_ft"

    def __init__(self, repo, device, dtype, resolution):
        super().__init__("normals", *contract.normals_specs())
        from diffusers import AutoencoderKL, DDIMScheduler, UNet2DConditionModel
        from transformers import CLIPTextModel, CLIPTokenizer

        self.device, self.dtype, self.resolution = device, DTYPES[dtype], resolution
        self.unet = UNet2DConditionModel.from_pretrained(repo, subfolder="unet",
                                                         torch_dtype=self.dtype).to(device)
        self.vae = AutoencoderKL.from_pretrained(repo, subfolder="vae",
                                                 torch_dtype=self.dtype).to(device)
        self.scheduler = DDIMScheduler.from_pretrained(repo, subfolder="scheduler",
                                                       timestep_spacing="trailing")
        tokenizer = CLIPTokenizer.from_pretrained(repo, subfolder="tokenizer")
        text_encoder = CLIPTextModel.from_pretrained(repo, subfolder="text_encoder",
                                                     torch_dtype=self.dtype).to(device)
        with torch.inference_mode():
            ids = tokenizer("", padding="do_not_pad", max_length=tokenizer.model_max_length,
                            truncation=True, return_tensors="pt").input_ids.to(device)
            self.empty_text = text_encoder(ids)[0]
        del text_encoder  # only the empty prompt's embedding is ever needed

    @torch.inference_mode()
    def infer(self, tensors):
        contract.check_normals_inputs(tensors)
        _, _, height, width = tensors["image"].shape
        rgb = torch.from_numpy(np.clip(tensors["image"], 0.0, 1.0)).to(self.device)
        size = processing_size(height, width, self.resolution)
        if size != (height, width):
            rgb = F.interpolate(rgb, size=size, mode="bilinear", align_corners=False,
                                antialias=True)
        rgb = (rgb * 2.0 - 1.0).to(self.dtype)

        moments = self.vae.quant_conv(self.vae.encoder(rgb))
        mean, _ = torch.chunk(moments, 2, dim=1)
        image_latent = mean * self.vae.config.scaling_factor
        latent = torch.zeros_like(image_latent)  # E2E-FT: deterministic, zero "noise"
        self.scheduler.set_timesteps(1, device=self.device)
        for t in self.scheduler.timesteps:
            noise = self.unet(torch.cat([image_latent, latent], dim=1), t,
                              encoder_hidden_states=self.empty_text, return_dict=False)[0]
            latent = self.scheduler.step(noise, t, latent).prev_sample
        normals = self.vae.decode(latent / self.vae.config.scaling_factor, return_dict=False)[0]
        normals = normals.float().clamp(-1.0, 1.0)
        normals = normals / (normals.norm(dim=1, keepdim=True) + 1e-5)
        if size != (height, width):
            normals = F.interpolate(normals, size=(height, width), mode="bilinear",
                                    align_corners=False)
            normals = normals / (normals.norm(dim=1, keepdim=True) + 1e-5)
        view = contract.marigold_to_view_space(normals.cpu().numpy())
        background = tensors["foreground"][0, 0] < 0.5
        view[0][:, background] = np.array([0.0, 0.0, 1.0], dtype=np.float32)[:, None]
        return {"normals": view.astype(np.float32)}


def build(repo, device, dtype, resolution):
    model = MarigoldNormals(repo, device, dtype, resolution)
    return {model.name: model}
