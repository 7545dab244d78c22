"""CLIP image features of a stage's first frame, as Wan 2.1 I2V reads them."""

import numpy as np
import torch
import torch.nn.functional as F
from transformers import CLIPVisionModelWithProjection

from services.planner.backends.lvp.offload import running_on

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


class ImageEncoder:
    """`encoder(image)` -> [1, 257, 1280] (ViT-H/14; tokens x width of the config) on `device`, in the encoder's
    dtype: the penultimate hidden state, as upstream Wan uses (its `use_31_block`). The image is resized to the
    encoder's square input with bicubic interpolation and no crop, as upstream does."""

    def __init__(self, model: CLIPVisionModelWithProjection, device: torch.device) -> None:
        self.model, self.device = model, device
        self.size = model.config.image_size

    @torch.no_grad()
    def __call__(self, image: np.ndarray) -> torch.Tensor:
        """`image`: (H, W, 3) float32 RGB in [0, 1] (the stage's first frame, as the reference keeps it: float)."""
        dtype = self.model.dtype
        pixels = torch.from_numpy(image).to(self.device).permute(2, 0, 1)[None].float()
        pixels = F.interpolate(pixels, size=(self.size, self.size), mode="bicubic", align_corners=False)
        mean = torch.tensor(CLIP_MEAN, device=self.device).view(1, 3, 1, 1)
        std = torch.tensor(CLIP_STD, device=self.device).view(1, 3, 1, 1)
        pixels = ((pixels - mean) / std).to(dtype)
        with running_on(self.model, self.device) as model:
            return model(pixel_values=pixels, output_hidden_states=True).hidden_states[-2]
