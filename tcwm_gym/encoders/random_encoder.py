"""A frozen, randomly initialised conv net with the token shape of a real encoder.

Two uses: the paper's random-feature ablation (does the world model need
*pretrained* features, or only a fixed nonlinear map of the pixels?) and fast tests
that must not depend on weight files. The network is a stack of stride-2 3x3
convolutions with ReLU, He-initialised from its own seeded generator (the global torch
RNG is untouched), then average-pooled to the requested grid and projected to ``dim``
channels by a 1x1 convolution. Same seed, same weights, on every machine.

Example:
    >>> from tcwm_gym.encoders.random_encoder import load_random_encoder
    >>> enc = load_random_encoder()  # 16 tokens x 320, like efficientnet-lite0 stride32 @128
    >>> enc.info.grid, enc.info.dim
    ((4, 4), 320)
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from tcwm_gym.encoders.base import EncoderInfo, FrozenEncoder

__all__ = ["RandomConvEncoder", "describe_random_encoder", "load_random_encoder"]

PREPROCESSING = "resize bilinear to {size}, (uint8-127)/128"
MAX_WIDTH = 128  # hidden channels cap: enough for a rich random map, cheap on CPU


def _check(dim: int, grid: int, input_size: int, seed: int) -> None:
    if dim < 1 or grid < 1:
        raise ValueError(f"dim and grid must be >= 1, got dim={dim}, grid={grid}")
    if input_size < grid:
        raise ValueError(f"input_size ({input_size}) must be >= grid ({grid})")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")


def describe_random_encoder(dim: int = 320, grid: int = 4, input_size: int = 128, seed: int = 0) -> EncoderInfo:
    """Return the :class:`EncoderInfo` of :func:`load_random_encoder` (nothing is built)."""
    _check(dim, grid, input_size, seed)
    return EncoderInfo(
        name="random",
        input_size=input_size,
        grid=(grid, grid),
        dim=dim,
        preprocessing=PREPROCESSING.format(size=input_size),
        weights=f"random(seed={seed})",
        layer=f"conv-pool{grid}x{grid}",
    )


class RandomConvEncoder(FrozenEncoder):
    """Frozen random conv net: ``(B, 3, S, S)`` -> ``(B, grid*grid, dim)``."""

    def __init__(self, info: EncoderInfo, seed: int):
        super().__init__(info)
        # Halve the resolution until it is within 2x of the grid; pooling does the rest.
        n_down = max(0, int(math.floor(math.log2(info.input_size / info.grid[0]))))
        layers: list[nn.Module] = []
        cin = 3
        # nn.Conv2d's default init draws from the global RNG: fork it so that building
        # an encoder never shifts the caller's random stream.
        with torch.random.fork_rng(devices=[]):
            for i in range(n_down):
                cout = min(MAX_WIDTH, 16 * 2**i)
                layers += [nn.Conv2d(cin, cout, 3, stride=2, padding=1), nn.ReLU(inplace=True)]
                cin = cout
            self.body = nn.Sequential(*layers)
            self.proj = nn.Conv2d(cin, info.dim, 1)
        self._init_weights(seed)
        self.to(memory_format=torch.channels_last)
        self.freeze()

    @torch.no_grad()
    def _init_weights(self, seed: int) -> None:
        # An explicit generator makes the weights a function of the seed alone.
        gen = torch.Generator().manual_seed(seed)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                fan_in = m.in_channels * m.kernel_size[0] * m.kernel_size[1]
                # He init keeps the activation scale roughly constant through the ReLUs.
                m.weight.copy_(torch.randn(m.weight.shape, generator=gen) * math.sqrt(2.0 / fan_in))
                m.bias.copy_(torch.randn(m.bias.shape, generator=gen) * 0.01)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - 127.0) / 128.0

    def forward_tokens(self, x: torch.Tensor) -> torch.Tensor:
        h = F.adaptive_avg_pool2d(self.body(x), self.info.grid)
        return self.proj(h).flatten(2).transpose(1, 2)


def load_random_encoder(dim: int = 320, grid: int = 4, input_size: int = 128, seed: int = 0) -> RandomConvEncoder:
    """Build a frozen random conv encoder.

    The defaults match ``efficientnet-lite0`` ``stride32`` at 128 px (16 tokens x 320);
    ``dim=112, input_size=64`` matches ``stride16`` at 64 px, ``dim=384, grid=16,
    input_size=224`` matches DINOv2 ViT-S/14.

    Args:
        dim: channels per token.
        grid: side of the square token grid (``N = grid**2``).
        input_size: side of the square input image (frames are resized).
        seed: weight seed; equal seeds give identical encoders.

    Raises:
        ValueError: for non-positive sizes or a negative seed.
    """
    return RandomConvEncoder(describe_random_encoder(dim, grid, input_size, seed), seed)
