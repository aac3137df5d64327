
# ---- the request loop, shared by every adapter ----------------------------------------
# Appended to an adapter's source when `ogr` runs it (`python -c`, see
# engine/src/bridge/adapter.rs): the adapter above defines `Adapter` with `hello`,
# `reset` and `step`; this loop answers one JSON line per request, turns every exception
# into an `{"ok": false, "error": …}` reply naming it (its traceback to stderr), and ends
# at `close` or the end of stdin. Only replies reach stdout.


def serve(stdin, stdout, make_adapter):
    """Answers requests until `close` or the end of stdin."""
    import json
    import sys
    import traceback

    adapter = None
    for line in stdin:
        line = line.strip()
        if not line:
            continue
        try:
            msg = json.loads(line)
            op = msg.get("op")
            if adapter is None:
                adapter = make_adapter()
            if op == "hello":
                reply = adapter.hello(msg)
            elif op == "reset":
                reply = adapter.reset(msg)
            elif op == "step":
                reply = adapter.step(msg)
            elif op == "close":
                stdout.write(json.dumps({"ok": True}) + "\n")
                stdout.flush()
                return
            else:
                raise ValueError(f"unknown op `{op}`")
            reply["ok"] = True
        except Exception as e:  # every failure is a reply naming it
            traceback.print_exc(file=sys.stderr)
            reply = {"ok": False, "error": f"{type(e).__name__}: {e}"}
        stdout.write(json.dumps(reply) + "\n")
        stdout.flush()


def _reply_stream():
    """The process's stdout for the replies alone: file descriptor 1 is duplicated for
    them, then pointed at stderr, so that whatever else writes to stdout — a simulator
    that prints on import (MetaDrive does), a C library — goes to stderr and cannot
    garble a reply."""
    import os
    import sys

    sys.stdout.flush()
    replies = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    return replies


if __name__ == "__main__":
    import sys

    serve(sys.stdin, _reply_stream(), Adapter)  # noqa: F821 (the adapter above defines it)
