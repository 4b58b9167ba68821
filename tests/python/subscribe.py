"""Subscribe to armprior/<run>/** with the eclipse-zenoh package and check that the live
metrics and a scorecard parse as JSON without any of armprior's types.

usage: subscribe.py ENDPOINT RUN [ZENOH_CONFIG]
ZENOH_CONFIG: a client config file (the watch.json5 of `armprior secure init`: mutual TLS and
a password); the endpoint is then tls/HOST:PORT. With ARMPRIOR_READY_FILE set, that file is
created once the subscriber is declared, so a test can start the run after it.
Prints one JSON line: the learner metrics and the scorecard summary it read.
"""
import json
import os
import queue
import sys
import time

import zenoh

endpoint, run = sys.argv[1], sys.argv[2]
conf = zenoh.Config.from_file(sys.argv[3]) if len(sys.argv) > 3 else zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
conf.insert_json5("scouting/multicast/enabled", "false")

samples = queue.Queue()
metrics = None
card = None
with zenoh.open(conf) as session:
    sub = session.declare_subscriber(
        f"armprior/{run}/**",
        lambda s: samples.put((str(s.key_expr), s.payload.to_bytes())),
    )
    ready = os.environ.get("ARMPRIOR_READY_FILE")
    if ready:
        open(ready, "w").close()
    deadline = time.time() + 180
    while time.time() < deadline and (metrics is None or card is None):
        try:
            key, payload = samples.get(timeout=0.5)
        except queue.Empty:
            continue
        if "/metrics/learner/" in key:
            m = json.loads(payload)
            # Between curve rows the live counters move on and the statistics are the last
            # row's: the first message past learning_starts can carry updates but no losses.
            if m.get("updates", 0) > 0 and "alpha" in m.get("losses", {}):
                metrics = m
        elif "/scorecards/" in key:
            card = json.loads(payload)
    sub.undeclare()

if metrics is None or card is None:
    sys.exit(f"timed out: metrics={metrics is not None} scorecard={card is not None}")
print(json.dumps({
    "metrics_role": metrics["role"],
    "env_steps": metrics["env_steps"],
    "updates": metrics["updates"],
    "alpha": metrics["losses"]["alpha"],
    "policy_version": card["policy_version"],
    "agents": [row["agent"] for row in card["scorecard"]["rows"]],
    "success_rate": card["success_rate"],
}))
