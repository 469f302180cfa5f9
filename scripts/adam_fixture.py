"""Writes learner/fixtures/adam_torch.json: torch.optim.Adam's trajectory on a fixed problem.

    .venv/bin/python scripts/adam_fixture.py

The learner's own Adam (learner/src/algo/adam.rs) must follow the same trajectory (a unit test
reads this file). The problem: x (3,) and w (2, 2) from fixed values, loss
sum(c * x^2) + sum((w - t)^4), 12 steps of lr 0.05 with torch's default betas and eps.
"""

import json
from pathlib import Path

import torch

STEPS = 12
LR = 0.05
X0 = [3.0, -2.0, 0.5]
W0 = [[0.1, -0.4], [1.5, 0.0]]
C = [1.0, 10.0, 0.1]
T = [[1.0, 0.0], [0.0, -1.0]]


def main() -> None:
    x = torch.tensor(X0, dtype=torch.float32, requires_grad=True)
    w = torch.tensor(W0, dtype=torch.float32, requires_grad=True)
    c, t = torch.tensor(C), torch.tensor(T)
    adam = torch.optim.Adam([x, w], lr=LR)
    trajectory = []
    for _ in range(STEPS):
        adam.zero_grad()
        loss = (c * x**2).sum() + ((w - t) ** 4).sum()
        loss.backward()
        adam.step()
        trajectory.append({"x": x.tolist(), "w": w.flatten().tolist()})
    out = Path(__file__).resolve().parents[1] / "learner" / "fixtures" / "adam_torch.json"
    fixture = {
        "torch": torch.__version__,
        "lr": LR,
        "x0": X0,
        "w0": sum(W0, []),
        "c": C,
        "t": sum(T, []),
        "trajectory": trajectory,
    }
    out.write_text(json.dumps(fixture, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
