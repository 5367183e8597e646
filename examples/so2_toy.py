"""The paper's SO(2) toy study (appendix): Euclidean vs manifold flow matching on the unit circle.

An unconditional flow to the single point (1, 0) (angle 0) on the unit circle, learnt two ways:

- Euclidean: 2-D straight-line CFM on (cos, sin) from N(0, I) noise, velocity target
  ``x1 - x0``; the sample is projected onto the circle (its angle) at the end;
- SO(2): the angle flows along the geodesic ``theta_t = theta_0 + t wrap(theta_1 - theta_0)``
  from a uniform start, angular-velocity target ``wrap(theta_1 - theta_0)``; the network
  reads ``(cos theta_t, sin theta_t, t)``.

Both use the same MLP (3 hidden layers of 256, SiLU, scalar t input), trained with the
paper's settings by default: batch 1000 of fresh samples per epoch, 2000 epochs, Adam lr
1e-3 with a cosine schedule; then 10000 samples, 50 Euler steps. That takes about a
minute per formulation on 2 CPU cores; ``--epochs 300`` is a quicker check. The paper
reports a mean angle error of 0.093 deg (Euclidean) vs 0.216 deg (SO(2)): the geodesic
target jumps from +pi to -pi at the antipode of the target, which a smooth network
cannot fit, so samples starting near it land late or on the wrong side.

    python examples/so2_toy.py [--epochs 2000] [--out outputs/so2_toy.png]

Prints the mean error of both and saves a figure: both vector fields and the error
against the starting angle. Needs matplotlib (``pip install -e ".[examples]"``).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import torch
from torch import Tensor, nn

PAPER_ERROR_DEG = {"euclidean": 0.093, "so2": 0.216}


def wrap(angle: Tensor) -> Tensor:
    """Angles mapped to [-pi, pi)."""
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


def mlp(in_dim: int, out_dim: int, hidden: int = 256, layers: int = 3) -> nn.Sequential:
    dims = [in_dim] + [hidden] * layers
    blocks: list[nn.Module] = []
    for a, b in zip(dims[:-1], dims[1:], strict=True):
        blocks += [nn.Linear(a, b), nn.SiLU()]
    return nn.Sequential(*blocks, nn.Linear(dims[-1], out_dim))


class Euclidean:
    """Straight-line CFM in R^2 towards (1, 0)."""

    name = "euclidean"

    def __init__(self) -> None:
        self.net = mlp(3, 2)
        self.target = torch.tensor([1.0, 0.0])

    def velocity(self, x: Tensor, t: Tensor) -> Tensor:
        """(N, 2) points, (N,) times -> (N, 2)."""
        return self.net(torch.cat([x, t[:, None]], dim=-1))

    def loss(self, batch: int) -> Tensor:
        x0 = torch.randn(batch, 2)
        t = torch.rand(batch)
        x_t = t[:, None] * self.target + (1 - t[:, None]) * x0
        return ((self.velocity(x_t, t) - (self.target - x0)) ** 2).mean()

    def start(self, n: int) -> Tensor:
        return torch.randn(n, 2)

    def start_angle(self, x0: Tensor) -> Tensor:
        return torch.atan2(x0[:, 1], x0[:, 0])

    def step(self, x: Tensor, t: Tensor, dt: float) -> Tensor:
        return x + dt * self.velocity(x, t)

    def final_angle(self, x: Tensor) -> Tensor:
        return torch.atan2(x[:, 1], x[:, 0])  # projection onto the circle


class SO2:
    """Geodesic CFM on the angle towards 0, uniform start."""

    name = "so2"

    def __init__(self) -> None:
        self.net = mlp(3, 1)

    def velocity(self, theta: Tensor, t: Tensor) -> Tensor:
        """(N,) angles, (N,) times -> (N,) angular velocities."""
        return self.net(torch.stack([theta.cos(), theta.sin(), t], dim=-1))[:, 0]

    def loss(self, batch: int) -> Tensor:
        theta0 = self.start(batch)
        t = torch.rand(batch)
        omega = wrap(0.0 - theta0)  # the geodesic's constant angular velocity
        theta_t = theta0 + t * omega
        return ((self.velocity(theta_t, t) - omega) ** 2).mean()

    def start(self, n: int) -> Tensor:
        return (torch.rand(n) * 2 - 1) * math.pi

    def start_angle(self, theta0: Tensor) -> Tensor:
        return theta0

    def step(self, theta: Tensor, t: Tensor, dt: float) -> Tensor:
        return theta + dt * self.velocity(theta, t)

    def final_angle(self, theta: Tensor) -> Tensor:
        return wrap(theta)


def train(flow, epochs: int, batch: int, lr: float) -> float:
    """Adam with a cosine schedule over ``epochs`` batches; returns seconds taken."""
    optimizer = torch.optim.Adam(flow.net.parameters(), lr=lr)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=epochs)
    start = time.perf_counter()
    for _ in range(epochs):
        loss = flow.loss(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        schedule.step()
    return time.perf_counter() - start


@torch.no_grad()
def sample(flow, n: int, steps: int) -> tuple[Tensor, Tensor]:
    """(start angles, absolute final angle errors) in radians, uniform Euler steps."""
    x = flow.start(n)
    start = flow.start_angle(x)
    for i in range(steps):
        x = flow.step(x, torch.full((n,), i / steps), 1.0 / steps)
    return start, flow.final_angle(x).abs()


@torch.no_grad()
def plot(flows: dict, results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16, 5))
    circle = torch.linspace(-math.pi, math.pi, 400)
    t_show = 0.5

    ax = axes[0]
    grid = torch.linspace(-2, 2, 21)
    gx, gy = torch.meshgrid(grid, grid, indexing="xy")
    points = torch.stack([gx.flatten(), gy.flatten()], dim=-1)
    v = flows["euclidean"].velocity(points, torch.full((len(points),), t_show))
    ax.quiver(points[:, 0], points[:, 1], v[:, 0], v[:, 1], angles="xy", color="tab:blue")
    ax.plot(circle.cos(), circle.sin(), "k-", lw=1)
    ax.plot([1], [0], "r*", ms=14)
    ax.set(title=f"Euclidean: learnt velocity at t = {t_show}", aspect="equal", xlabel="x", ylabel="y")

    ax = axes[1]
    theta0 = torch.linspace(-math.pi, math.pi, 48, dtype=torch.float32)[:-1]
    for t_val, color in ((0.0, "tab:green"), (t_show, "tab:orange"), (0.9, "tab:purple")):
        # Where the training paths are at time t: theta_t = (1 - t) theta_0.
        theta = (1 - t_val) * theta0
        omega = flows["so2"].velocity(theta, torch.full_like(theta, t_val))
        radius = 1 + 0.15 * (t_val / 0.9)
        px, py = radius * theta.cos(), radius * theta.sin()
        # Tangent of the circle times the angular velocity.
        ax.quiver(
            px,
            py,
            -py * omega,
            px * omega,
            angles="xy",
            scale=40,
            width=0.004,
            color=color,
            label=f"t = {t_val}",
        )
    ax.plot(circle.cos(), circle.sin(), "k-", lw=1)
    ax.plot([1], [0], "r*", ms=14)
    ax.legend(loc="lower left")
    ax.set(title="SO(2): learnt angular velocity along the paths", aspect="equal", xlabel="x", ylabel="y")

    ax = axes[2]
    bins = torch.linspace(-math.pi, math.pi, 73)
    centres = torch.rad2deg((bins[:-1] + bins[1:]) / 2)
    for name, (start, error) in results.items():
        idx = torch.bucketize(start, bins).clamp(1, len(bins) - 1) - 1
        mean = torch.stack(
            [error[idx == i].mean() if (idx == i).any() else torch.tensor(float("nan")) for i in range(72)]
        )
        ax.semilogy(
            centres,
            torch.rad2deg(mean),
            "o-",
            ms=3,
            label=f"{name}: mean {torch.rad2deg(error.mean()):.3f} deg",
        )
    ax.set(
        title="final angle error vs starting angle", xlabel="starting angle (deg)", ylabel="mean error (deg)"
    )
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=2000, help="paper: 2000")
    parser.add_argument("--batch", type=int, default=1000, help="paper: 1000")
    parser.add_argument("--lr", type=float, default=1e-3, help="paper: 1e-3 (Adam, cosine)")
    parser.add_argument("--samples", type=int, default=10000, help="paper: 10000")
    parser.add_argument("--steps", type=int, default=50, help="Euler steps, paper: 50")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("outputs/so2_toy.png"))
    parser.add_argument("--no-plot", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    flows, results = {}, {}
    print(f"{args.epochs} epochs of batch {args.batch}, {args.samples} samples, {args.steps} Euler steps")
    print("| formulation | mean angle error (deg) | paper (deg) | median (deg) | max (deg) | train (s) |")
    print("|---|---:|---:|---:|---:|---:|")
    for cls in (Euclidean, SO2):
        torch.manual_seed(args.seed)
        flow = cls()
        seconds = train(flow, args.epochs, args.batch, args.lr)
        start, error = sample(flow, args.samples, args.steps)
        flows[flow.name], results[flow.name] = flow, (start, error)
        deg = torch.rad2deg(error)
        print(
            f"| {flow.name} | {deg.mean():.3f} | {PAPER_ERROR_DEG[flow.name]} | {deg.median():.3f} "
            f"| {deg.max():.2f} | {seconds:.0f} |",
            flush=True,
        )
    if not args.no_plot:
        plot(flows, results, args.out)
        print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
