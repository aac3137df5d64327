"""Reads a TensorBoard log directory with TensorBoard's own event reader and prints,
as JSON, each run it finds and each run's scalars: {run: {tag: [[step, value], ...]}}.

Usage: python read_tfevents.py LOGDIR  (in the venv scripts/python-venv.sh makes).
"""
import json
import sys

from tensorboard.backend.event_processing import event_multiplexer


def main(logdir):
    mux = event_multiplexer.EventMultiplexer()
    mux.AddRunsFromDirectory(logdir)
    mux.Reload()
    out = {}
    for run, tags in sorted(mux.Runs().items()):
        out[run] = {
            tag: [[e.step, e.value] for e in mux.Scalars(run, tag)]
            for tag in sorted(tags.get("scalars", []))
        }
    json.dump(out, sys.stdout, sort_keys=True)


if __name__ == "__main__":
    main(sys.argv[1])
