"""The compute fuzz's runner (test_fuzz.py starts it): copies of one seed graph with values changed (a parameter
given another type, an extreme, zero or a negative; an input wired to another node's output; the range), each
loaded and run over the first frames of its range in a folder of its own, in this one process. One line per
mutant: 'N start', then 'N ran' or 'N error: <the GraphError>' or 'N FAIL: <anything else>'. A mutant still
running after its time limit ends the process (faulthandler's watchdog), so the test names it as a hang; a
crash ends it too, after its 'start' line."""
import faulthandler
import os
import random
import shutil
import sys

import yaml

import swgraph
from test_fuzz import VALUES

LIMIT = 60  # s a mutant may take: the seeds run in under a second, so only a hang comes near it


def changed(value, rng, outputs, connection):
    """Another value for a parameter or an input: what a user's typo, a script or a slider's end gives."""
    if connection and rng.random() < 0.7:
        return rng.choice(outputs)  # wired to another output: another type, format, channels or frame
    if isinstance(value, (int, float)) and not isinstance(value, bool) and rng.random() < 0.7:
        return rng.choice([0, -value, value * 1e9, value * 1e-9, -1, 2 ** 31 - 1, 1e308, value + 1, value / 3])
    if isinstance(value, list) and value and rng.random() < 0.7:
        return rng.choice([[], value[:1], value * 2, [changed(value[0], rng, outputs, False)] + value[1:]])
    return yaml.safe_load(rng.choice(VALUES))


def is_connection(value, nodes):
    return (isinstance(value, dict) and "from" in value) or (isinstance(value, str) and value.split(".")[0] in nodes)


def mutate_values(text, rng):
    graph = yaml.safe_load(text)
    nodes = graph["nodes"]
    outputs = sorted({v for n in nodes.values() for v in n.values() if is_connection(v, nodes) and isinstance(v, str)})
    for _ in range(rng.randint(1, 2)):
        if rng.random() < 0.1:
            graph["frames"] = rng.choice(["0", "5-3", "-2-1", "0-0", "0-2147483647", "2-4x0", "1-3x2"])
            continue
        node = nodes[rng.choice(sorted(nodes))]
        keys = sorted(k for k in node if k != "type")
        params = [k for k in keys if not is_connection(node[k], nodes)]
        key = rng.choice(params if params and rng.random() < 0.75 else keys)
        node[key] = changed(node[key], rng, outputs, is_connection(node[key], nodes))
    return yaml.safe_dump(graph, sort_keys=False)


def make_footage(folder):
    """A user's footage for the seeds that read files (footage.yaml): four 64 x 48 PNG frames of noise and a
    moving square, and its mattes at frames 0, 2 and 3 (frame 1's file is missing)."""
    import cv2
    import numpy as np
    os.makedirs(os.path.join(folder, "footage"))
    rng = np.random.default_rng(0)
    for t in range(4):
        plate = rng.integers(0, 256, (48, 64, 3), np.uint8)
        matte = np.zeros((48, 64), np.uint8)
        matte[10:30, 10 + 4 * t:30 + 4 * t] = 255
        plate[matte > 0] = (40, 60, 200)
        cv2.imwrite(os.path.join(folder, "footage", f"plate.{t:04d}.png"), plate)
        if t != 1:
            cv2.imwrite(os.path.join(folder, "footage", f"matte.{t:04d}.png"), matte)


def main(seed_path, count, folder):
    text = open(seed_path).read()
    make_footage(folder)
    rng = random.Random(os.path.basename(seed_path))  # the same mutants on every machine
    for n in range(count):
        mutated = mutate_values(text, rng)
        here = os.path.join(folder, str(n))
        os.makedirs(here)
        path = os.path.join(here, "g.yaml")
        with open(path, "w") as f:
            f.write(mutated)
        print(f"{n} start", flush=True)
        faulthandler.dump_traceback_later(LIMIT, exit=True)
        try:
            g = swgraph.load(path)
            g.resolve_range()
            first, last = g.range
            g.run(frames=f"{first}-{min(last, first + 2)}", jobs=2, cache=swgraph.open_cache(os.path.join(here, "cache")))
            print(f"{n} ran", flush=True)
        except swgraph.GraphError as e:
            print(f"{n} error: {str(e)!r}", flush=True)
        except Exception as e:  # noqa: BLE001 - what the fuzz is for
            print(f"{n} FAIL: {type(e).__name__}: {str(e)!r}", flush=True)
        faulthandler.cancel_dump_traceback_later()
        shutil.rmtree(here, ignore_errors=True)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
