"""What CSCA's update can cost at least: its two conv stacks alone against EF and CSCA.

One encoder step (a forward without gradient, as for the target, then a forward and backward)
at 64 px, batch 32, one thread, glibc malloc tuned, 7 interleaved rounds of 5 steps, CPU time:
EF, the whole CSCA encoder, and CSCA's two per-modality conv stacks run exactly as CSCA runs
them (same layers, inputs normalised and made channels-last) with no CSCA block between them.

    .venv/bin/python benchmarks/results/csca_cost/floor.py
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # run as a script from anywhere

from agents.malloc import tune_malloc
from encoders import make_encoder
from encoders.base import flatten_features

BATCH, SIZE, ROUNDS, STEPS = 32, 64, 7, 5


def encoder(name: str) -> torch.nn.Module:
    torch.manual_seed(0)
    return make_encoder(name, image_size=SIZE).to(memory_format=torch.channels_last)


def conv_stacks(csca: torch.nn.Module, seg: torch.Tensor, tac: torch.Tensor) -> torch.Tensor:
    """CSCA's two CNNs, layer by layer as its forward runs them, with no block between."""
    fa = (seg.float() / 2.0).contiguous(memory_format=torch.channels_last)
    fb = (tac.float() / 255.0).contiguous(memory_format=torch.channels_last)
    for layer in range(4):
        fa, fb = csca.seg_cnn.layer(layer, fa), csca.tactile_cnn.layer(layer, fb)
    return flatten_features(fa).sum() + flatten_features(fb).sum()


def step(loss: Callable[[], torch.Tensor]) -> None:
    with torch.no_grad():
        loss()
    loss().backward()


def main() -> None:
    torch.set_num_threads(1)
    tune_malloc()
    seg = torch.randint(0, 3, (BATCH, 1, SIZE, SIZE), dtype=torch.uint8)
    tac = torch.randint(0, 256, (BATCH, 1, SIZE, SIZE), dtype=torch.uint8)
    ef, csca = encoder("ef"), encoder("csca")
    runs: dict[str, Callable[[], torch.Tensor]] = {
        "ef": lambda: ef(seg, tac).sum(),
        "csca": lambda: csca(seg, tac).sum(),
        "csca_conv_stacks": lambda: conv_stacks(csca, seg, tac),
    }
    for loss in runs.values():
        for _ in range(3):
            step(loss)
    ms: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(ROUNDS):
        for name, loss in runs.items():
            start = time.process_time()
            for _ in range(STEPS):
                step(loss)
            ms[name].append((time.process_time() - start) / STEPS * 1e3)
    for name, values in ms.items():
        ratio = statistics.median(a / b for a, b in zip(values, ms["ef"], strict=True))
        print(f"{name}: {statistics.median(values):.1f} ms a step, {ratio:.2f}x EF's")


if __name__ == "__main__":
    main()
