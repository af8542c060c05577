"""
How close DFP's gradient step comes to the machine's arithmetic limit, at batch 128, one torch
thread: the time of one ``train()`` gradient step (sampling, forward, loss, backward, Adam) against
the time the same run measures for the matmuls of that step alone, at the network's own layer
shapes (forward, and the backward's input and weight gradients), as single float32 ``torch.mm``
calls. Their ratio is the fraction of the arithmetic limit the step achieves.

Networks: the thesis' (DFP's defaults) and the shipped MountainCar entry's, on MountainCar-v0;
EnsembleDFP(5) with the thesis' network.

    PYTHONPATH=benchmarks python docs/reports/diagnostics/update_efficiency.py --steps 300
"""

import argparse
import time
from typing import Any

import gymnasium as gym
import torch as th
from benchmark_utils import load_entry, make_env, make_model
from torch import nn

from sb3_dfp import DFP, EnsembleDFP
from sb3_dfp.common.torch_layers import EnsembleLinear
from sb3_dfp.envs import MountainCarMeasurements

BATCH_SIZE = 128


def matmul_shapes(policy: Any, batch_size: int) -> list[tuple[int, int, int]]:
    """
    The (m, k, n) of every matmul of a gradient step: per linear layer (and per group of a batched
    one) the forward (batch, in) x (in, out), the weight gradient (in, batch) x (batch, out) and,
    but for the first layer of an input module, the input gradient (batch, out) x (out, in).
    """
    network = policy.network  # the trained weights (an averaged copy takes no gradient step)
    input_modules = [network.measurement_net, network.goal_net]
    if network.perception is not None and not any(True for _ in network.perception[0].parameters()):
        # (perception: the features extractor, then its MLP)
        input_modules.append(network.perception[1])
    first_layers = {id(net[0]) for net in input_modules if len(net)}
    shapes = []
    for module in network.modules():
        if isinstance(module, nn.Linear):
            groups, (n_in, n_out) = 1, (module.in_features, module.out_features)
        elif isinstance(module, EnsembleLinear):
            groups, n_in, n_out = module.weight.shape
        else:
            continue
        for _ in range(groups):
            shapes += [(batch_size, n_in, n_out), (n_in, batch_size, n_out)]
            if id(module) not in first_layers:
                shapes.append((batch_size, n_out, n_in))
    return shapes


def matmul_seconds(shapes: list[tuple[int, int, int]], repeats: int) -> float:
    """Time of one pass over ``shapes`` as single ``torch.mm`` calls (the best of ``repeats``)."""
    operands = [(th.randn(m, k), th.randn(k, n)) for m, k, n in shapes]
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for left, right in operands:
            th.mm(left, right)
        best = min(best, time.perf_counter() - start)
    return best


def gradient_step_seconds(model: DFP, steps: int) -> float:
    model.train(gradient_steps=10, batch_size=BATCH_SIZE)  # warm up
    start = time.perf_counter()
    model.train(gradient_steps=steps, batch_size=BATCH_SIZE)
    return (time.perf_counter() - start) / steps


def thesis_dfp(algorithm: type[DFP] = DFP) -> DFP:
    return algorithm("MlpPolicy", MountainCarMeasurements(gym.make("MountainCar-v0")), batch_size=BATCH_SIZE, seed=0)


def shipped_dfp() -> DFP:
    entry = load_entry("dfp", "MountainCar-v0")
    model = make_model("dfp", {**entry, "batch_size": BATCH_SIZE}, make_env(entry, "MountainCar-v0", 0), 0)
    assert isinstance(model, DFP)
    return model


def measure(name: str, model: DFP, steps: int) -> dict[str, Any]:
    model.learn(2_000)  # a buffer to sample from (learning_starts 1000)
    shapes = matmul_shapes(model.policy, BATCH_SIZE)
    flops = 2 * sum(m * k * n for m, k, n in shapes)
    step = gradient_step_seconds(model, steps)
    ideal = matmul_seconds(shapes, repeats=steps)
    return {"network": name, "gflop_per_step": flops / 1e9, "step_ms": step * 1e3, "matmuls_ms": ideal * 1e3}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=300, help="gradient steps timed per network")
    args = parser.parse_args()
    th.set_num_threads(1)
    rows = [
        measure("DFP, thesis network", thesis_dfp(), args.steps),
        measure("DFP, shipped MountainCar entry", shipped_dfp(), args.steps),
        measure("EnsembleDFP(5), thesis network", thesis_dfp(EnsembleDFP), args.steps),
    ]
    print(f"{'network (batch 128)':<32} {'GFLOP':>6} {'step ms':>8} {'matmuls ms':>11} {'achieved':>9} {'GFLOP/s':>8}")
    for row in rows:
        achieved = row["matmuls_ms"] / row["step_ms"]
        rate = row["gflop_per_step"] / row["matmuls_ms"] * 1e3
        print(
            f"{row['network']:<32} {row['gflop_per_step']:>6.3f} {row['step_ms']:>8.2f} {row['matmuls_ms']:>11.2f} "
            f"{achieved:>8.0%} {rate:>8.0f}"
        )


if __name__ == "__main__":
    main()
