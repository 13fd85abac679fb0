#!/usr/bin/env python3
"""A CartPole-v1 expert for `mimic ... --expert cmd:"python3 docs/examples/cartpole_expert.py"`.

mimic writes one JSON object per line on stdin, {"observation": [...], "state": [...]}, and reads
one {"action": ...} per line back (docs/experts.md). This is mimic's scripted CartPole heuristic:
push towards the side the pole falls to, with the cart's position and velocity mixed in so the
cart stays near the centre (mean return 500 over seeds 0..20).
"""
import json
import sys

for line in sys.stdin:
    msg = json.loads(line)
    if "handshake" in msg:  # only sent with cmd[handshake]:...; not answered
        continue
    x, x_dot, theta, theta_dot = msg["observation"]
    s = x + 1.5 * x_dot + 18.0 * theta + 3.0 * theta_dot
    print(json.dumps({"action": 1 if s > 0 else 0}), flush=True)
