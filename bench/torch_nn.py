#!/usr/bin/env python3
"""PyTorch's side of issue 11's neural-network table: train steps and the single-observation forward.

What it measures (one thread, ``torch.set_num_threads(1)``, CPU, float32), median wall time per
call over ``--repeats`` timed calls after ``--warmup`` untimed ones:

  mlp256   MLP 4-256-256-2 (ReLU), batch 64: forward, MSE loss, backward, Adam step
  mlp64    MLP 4-64-64-2 (ReLU), batch 32: the same train step
  cnn      CNN on 64x64x1 images, batch 64: conv 16 3x3 stride 2, ReLU, conv 32 3x3 stride 2,
           ReLU, flatten, FC 128, ReLU, FC 2; the same train step (MSE, Adam)
  act64    forward of ONE observation through the 4-64-64-2 MLP under ``torch.no_grad()``
           (what an agent pays per env step when it acts with a PyTorch network)

Each train step is what a supervised or DQN-style update does: ``opt.zero_grad(set_to_none=True)``,
``loss = mse(net(x), y)``, ``loss.backward()``, ``opt.step()`` with ``torch.optim.Adam(lr=1e-3)``;
inputs and targets are fixed tensors made once (no data loading is timed). Weights use PyTorch's
default initialisation.

mimic's side is ``cargo bench -p mimic --bench nn`` (criterion, ``RAYON_NUM_THREADS=1``), run in
the same session one after the other; docs/nn.md ("PyTorch side") has both and the ratio.

Run:
    ~/.cache/sb3venv/bin/python bench/torch_nn.py [--repeats 2000] [--json]
"""

import argparse
import json
import os
import platform
import statistics
import time

import torch
import torch.nn as nn


def mlp(hidden):
    layers, width = [], 4
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    layers.append(nn.Linear(width, 2))
    return nn.Sequential(*layers)


def cnn():
    # 64x64 -> conv 3x3 stride 2 (no padding) -> 31x31 -> conv 3x3 stride 2 -> 15x15.
    return nn.Sequential(
        nn.Conv2d(1, 16, 3, stride=2), nn.ReLU(),
        nn.Conv2d(16, 32, 3, stride=2), nn.ReLU(),
        nn.Flatten(),
        nn.Linear(32 * 15 * 15, 128), nn.ReLU(),
        nn.Linear(128, 2),
    )


def time_calls(fn, warmup, repeats):
    """(median wall seconds, median CPU seconds of this thread) per call. With one torch thread
    the work runs on the calling thread, so its CPU time is what other processes' load on a
    shared machine does not stretch."""
    for _ in range(warmup):
        fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def train_step_fn(net, x, y):
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    loss_fn = nn.MSELoss()

    def step():
        opt.zero_grad(set_to_none=True)
        loss = loss_fn(net(x), y)
        loss.backward()
        opt.step()

    return step


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=2000, help="timed calls per row (the CNN row uses a tenth)")
    p.add_argument("--warmup", type=int, default=100)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    a = p.parse_args()

    torch.set_num_threads(1)
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    rows = []

    for name, hidden, batch in [("mlp256", [256, 256], 64), ("mlp64", [64, 64], 32)]:
        net = mlp(hidden)
        x = torch.rand(batch, 4, generator=g) * 2 - 1
        y = torch.rand(batch, 2, generator=g)
        t = time_calls(train_step_fn(net, x, y), a.warmup, a.repeats)
        rows.append((name, f"train step 4-{hidden[0]}-{hidden[1]}-2, batch {batch}, MSE + Adam", t))

    net = cnn()
    x = torch.rand(64, 1, 64, 64, generator=g)
    y = torch.rand(64, 2, generator=g)
    t = time_calls(train_step_fn(net, x, y), max(a.warmup // 10, 5), max(a.repeats // 10, 20))
    rows.append(("cnn", "train step CNN 64x64x1 (conv16 s2, conv32 s2, FC128), batch 64", t))

    net = mlp([64, 64])
    o = torch.rand(1, 4, generator=g)

    def act():
        with torch.no_grad():
            return int(net(o).argmax())

    t = time_calls(act, a.warmup, a.repeats)
    rows.append(("act64", "forward of one observation, 4-64-64-2, no_grad + argmax", t))

    info = dict(torch=torch.__version__, threads=torch.get_num_threads(), python=platform.python_version(),
                machine=platform.processor() or platform.machine())
    if a.json:
        print(json.dumps(dict(info, rows={k: dict(wall_s=w, cpu_s=c) for k, _, (w, c) in rows})))
        return
    print(f"PyTorch {info['torch']}, {info['threads']} thread, Python {info['python']}; median per call, "
          f"wall and thread CPU time; load average {os.getloadavg()[0]:.1f}")
    fmt = lambda s: f"{s * 1e3:8.3f} ms" if s >= 1e-3 else f"{s * 1e6:8.1f} µs"
    for key, what, (w, c) in rows:
        print(f"{key:<7} {what:<66} {fmt(w)} wall {fmt(c)} CPU")


if __name__ == "__main__":
    main()
