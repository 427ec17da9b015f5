"""Asks a robot to find something and prints its task status until the search ends.

    python python/examples/task_client.py mug --connect tcp/127.0.0.1:7447
"""
import argparse
import queue

from cmar.node import Node

ap = argparse.ArgumentParser(description=__doc__)
ap.add_argument("target", help="an object category, e.g. mug")
ap.add_argument("--robot", default="fetch")
ap.add_argument("--connect", default="tcp/127.0.0.1:7447")
ap.add_argument("--no-ask", action="store_true", help="only watch the task already running")
args = ap.parse_args()

statuses = queue.Queue()
with Node("task-client", robot=args.robot, connect=args.connect) as node:
    node.subscribe("task/status", statuses.put)
    if not args.no_ask:
        node.publish("task/request", {"task": "Ios", "target": {"Category": args.target},
                                      "step_limit": 50})
    state = "Running"
    while state == "Running":
        status = statuses.get(timeout=300).body
        state = status["state"]
        print(f"step {status['steps']}: {state}", flush=True)
raise SystemExit(0 if "Done" in state else 1)
