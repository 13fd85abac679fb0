#!/usr/bin/env python3
"""A CartPole-v1 expert for `mimic ... --expert cmd:"python3 docs/examples/cartpole_expert.py"`.

mimic writes one JSON object per line on stdin, {"id": N, "observation": [...], "state": [...]},
and reads one {"id": N, "action": ...} per line back (docs/experts.md; echoing the id lets mimic
catch an answer out of step, and protocol 2 requires it). This is mimic's scripted CartPole heuristic:
push towards the side the pole falls to, with the cart's position and velocity mixed in so the
cart stays near the centre (mean return 500 over seeds 0..20).
"""
import json
import sys

for line in sys.stdin:
    msg = json.loads(line)
    if "handshake" in msg or "reset" in msg:  # cmd[handshake]:... / protocol 2: not answered
        continue
    x, x_dot, theta, theta_dot = msg["observation"]
    s = x + 1.5 * x_dot + 18.0 * theta + 3.0 * theta_dot
    print(json.dumps({"id": msg.get("id"), "action": 1 if s > 0 else 0}), flush=True)
