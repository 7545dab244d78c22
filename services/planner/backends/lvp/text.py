"""UMT5 text embeddings of instructions, computed once per distinct text."""

import html
from collections import OrderedDict

import ftfy
import torch
from transformers import UMT5EncoderModel
from transformers.tokenization_utils_base import PreTrainedTokenizerBase

from services.planner.backends.lvp.offload import running_on

TEXT_TOKENS = 512
"""Wan's transformer splits its cross-attention context as [image tokens, text tokens] at `len - 512`: the text
context must be exactly 512 tokens long, zero past the prompt."""


def clean_prompt(text: str) -> str:
    """The reference tokenizer's cleaning: ftfy's mojibake and entity repair, HTML entities unescaped twice
    (`&amp;amp;` -> `&`), then whitespace runs collapsed to one space and the ends stripped."""
    text = html.unescape(html.unescape(ftfy.fix_text(text)))
    return " ".join(text.split())


class TextEncoder:
    """`encoder(text)` -> [1, 512, d_model] in the encoder's dtype on `device`: UMT5's last hidden state for the
    prompt's tokens (end-of-text included, after `clean_prompt`), zeros after them. Results are cached, most recent
    `cache_size`."""

    def __init__(
        self, model: UMT5EncoderModel, tokenizer: PreTrainedTokenizerBase, device: torch.device, cache_size: int = 32
    ) -> None:
        self.model, self.tokenizer, self.device = model, tokenizer, device
        self.cache_size = cache_size
        self._cache: OrderedDict[str, torch.Tensor] = OrderedDict()

    def __call__(self, text: str) -> torch.Tensor:
        if text in self._cache:
            self._cache.move_to_end(text)
            return self._cache[text]
        embedding = self._encode(text)
        self._cache[text] = embedding
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return embedding

    @torch.no_grad()
    def _encode(self, text: str) -> torch.Tensor:
        tokens = self.tokenizer(
            [clean_prompt(text)],
            padding="max_length",
            max_length=TEXT_TOKENS,
            truncation=True,
            add_special_tokens=True,
            return_attention_mask=True,
            return_tensors="pt",
        )
        ids, mask = tokens.input_ids.to(self.device), tokens.attention_mask.to(self.device)
        with running_on(self.model, self.device) as model:
            hidden = model(input_ids=ids, attention_mask=mask).last_hidden_state
        return hidden * mask[..., None].to(hidden.dtype)
