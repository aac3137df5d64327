"""Runs an exported policy (`ogr export onnx`) in onnxruntime on the observations of its
sample.json and compares every output with the logits ogr's own policy gave.

    python scripts/onnx_check.py DIR [--tolerance 1e-5]

Prints one JSON line: {"rows": n, "max_abs_diff": {output: d, ...}, "providers": [...]}.
Exit status 0 when every difference is within the tolerance, 1 when one is not, 2 when
DIR, its files or their contents are not what `ogr export onnx` writes (the message
says which and where).
"""
import argparse
import json
import sys
from pathlib import Path


def fail(message):
    print(f"onnx_check: {message}", file=sys.stderr)
    sys.exit(2)


def load_sample(path):
    try:
        sample = json.loads(path.read_text())
    except FileNotFoundError:
        fail(f"{path}: no such file (write it with `ogr export onnx RUN --out DIR`)")
    except json.JSONDecodeError as e:
        fail(f"{path}: not JSON: {e}")
    for key in ("input", "outputs", "observations", "logits"):
        if key not in sample:
            fail(f"{path}: the field `{key}` is missing")
    return sample


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dir", type=Path)
    parser.add_argument("--tolerance", type=float, default=1e-5)
    args = parser.parse_args()

    import numpy as np
    import onnxruntime as ort

    sample = load_sample(args.dir / "sample.json")
    model = args.dir / "policy.onnx"
    if not model.is_file():
        fail(f"{model}: no such file")
    try:
        session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
    except Exception as e:  # onnxruntime raises its own exception types
        fail(f"{model}: onnxruntime cannot load it: {e}")
    obs = np.asarray(sample["observations"], dtype=np.float32)
    names = [o["name"] for o in sample["outputs"]]
    got = dict(zip(names, session.run(names, {sample["input"]: obs})))
    diffs = {}
    for name in names:
        want = np.asarray(sample["logits"].get(name, []), dtype=np.float32)
        if want.shape != got[name].shape:
            fail(f"sample.json logits `{name}`: shape {want.shape}, the model gives {got[name].shape}")
        diffs[name] = float(np.max(np.abs(want - got[name]))) if want.size else 0.0
    print(json.dumps({"rows": int(obs.shape[0]), "max_abs_diff": diffs,
                      "providers": session.get_providers()}))
    sys.exit(0 if all(d <= args.tolerance for d in diffs.values()) else 1)


if __name__ == "__main__":
    main()
