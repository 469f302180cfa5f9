"""Encoder-sized convolutions, forward and backward, float32 against bf16 autocast (CPU).

.venv/bin/python scripts/bf16_probe.py
"""

import time

import torch

torch.set_num_threads(2)
torch.manual_seed(0)
net = torch.nn.Sequential(
    torch.nn.Conv2d(3, 16, 3, 2, 1),
    torch.nn.ReLU(),
    torch.nn.Conv2d(16, 32, 3, 2, 1),
    torch.nn.ReLU(),
    torch.nn.Flatten(),
    torch.nn.Linear(32 * 8 * 8, 8),
)
x = torch.rand(416, 3, 32, 32).contiguous(memory_format=torch.channels_last)


def step(bf16):
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        y = net(x).float().square().mean()
    y.backward()


for bf16 in (False, True, False, True):
    for _ in range(3):
        step(bf16)
    t = time.perf_counter()
    n = 20
    for _ in range(n):
        step(bf16)
    print(
        "bf16" if bf16 else "fp32",
        f"{(time.perf_counter() - t) / n * 1000:.1f} ms fwd+bwd, 416 frames, 2 threads",
    )
print(torch.__version__, torch.backends.mkldnn.is_available())
