"""Mutated graph files, seeded: every one loads, or fails as one GraphError line that names the file; none
raises anything else. The shipped graphs are the seeds; the mutations are those a hand-edited file suffers
(a value replaced by another type or an extreme, a key renamed, a line dropped, duplicated or truncated,
a byte changed)."""
import os
import random

import pytest

import swgraph
from conftest import ROOT

SEEDS = ["astaire.yaml", "person.yaml", "cones.yaml", "dance-twirl.yaml"]
VALUES = ["0", "-1", "1e308", "-1e308", "2147483648", "9" * 30, "nan", ".inf", "''", "[]", "{}", "[1, 2, 3]",
          "auto", "true", "null", "~", "'#####'", "x.y", "plate.image", "{from: plate.image, offset: 99999}",
          "{default: 1, 3: x}", "!!binary AAAA", "&a [*a]", "0x10", "1_000", "'\\u0000'", "\"\\t\"", "-0"]


def mutate(text, rng):
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        if not lines:
            break
        i = rng.randrange(len(lines))
        kind = rng.randrange(6)
        if kind == 0 and ":" in lines[i]:  # a value replaced
            key = lines[i].split(":", 1)[0]
            lines[i] = f"{key}: {rng.choice(VALUES)}"
        elif kind == 1 and ":" in lines[i]:  # a key renamed
            key, rest = lines[i].split(":", 1)
            lines[i] = key[: max(1, len(key) - 1)] + rng.choice("xz_") + ":" + rest
        elif kind == 2:  # a line dropped
            del lines[i]
        elif kind == 3:  # a line duplicated
            lines.insert(i, lines[i])
        elif kind == 4:  # a line cut short
            lines[i] = lines[i][: rng.randrange(len(lines[i]) + 1)]
        else:  # a character changed
            if lines[i]:
                j = rng.randrange(len(lines[i]))
                lines[i] = lines[i][:j] + rng.choice(" :-[]{}#&*!|>'\"\t\x7f") + lines[i][j + 1:]
    return "\n".join(lines) + "\n"


MUTANTS = int(os.environ.get("SWGRAPH_FUZZ_MUTANTS", 500))  # per seed graph: 2,000 in all, about 20 s (make fuzz: more)


@pytest.mark.parametrize("seed_file", SEEDS)
def test_mutated_graph_files_load_or_fail_as_one_line(seed_file, tmp_path):
    text = open(os.path.join(ROOT, "graphs", seed_file)).read()
    rng = random.Random(seed_file)  # the same mutations on every machine
    path = tmp_path / seed_file
    cache = swgraph.open_cache(str(tmp_path / "cache"))
    failures, loaded = [], 0
    for n in range(MUTANTS):
        mutated = mutate(text, rng)
        path.write_text(mutated)
        try:
            g = swgraph.load(str(path))
            # What loads is then planned as a run would plan it (ports, types, cycles, coupled groups),
            # computing nothing.
            g.resolve_range()
            g.engine(cache)
            loaded += 1
        except swgraph.GraphError as e:
            message = str(e)
            if "\n" in message or seed_file not in message:
                failures.append((n, "not one line naming the file: " + message))
        except Exception as e:  # noqa: BLE001 - what the test is for
            failures.append((n, f"{type(e).__name__}: {e}"))
    assert not failures, failures[:5]
    assert loaded < MUTANTS  # the mutations do break files


COMPUTED = int(os.environ.get("SWGRAPH_FUZZ_COMPUTED", 400))  # per compute seed: about 30 s for the three


@pytest.mark.parametrize("seed_file", ["matte.yaml", "render.yaml", "footage.yaml"])
def test_mutated_graphs_that_load_run_or_fail_as_one_line(seed_file, tmp_path):
    # What loads is run over its first frames: every run succeeds or fails as one GraphError line naming the
    # file; none raises anything else, crashes or hangs (tests/python/fuzz_run.py, in a process of its own).
    import subprocess
    import sys
    here = os.path.dirname(os.path.abspath(__file__))
    seed = os.path.join(here, "fuzz_seeds", seed_file)
    r = subprocess.run([sys.executable, os.path.join(here, "fuzz_run.py"), seed, str(COMPUTED), str(tmp_path)],
                       capture_output=True, text=True, cwd=here, timeout=max(900, COMPUTED))
    lines = r.stdout.splitlines()
    last = lines[-1] if lines else "nothing"
    assert r.returncode == 0, f"the runner ended at '{last}' (a crash or a hang): {r.stderr[-2000:]}"
    outcomes = {}
    for line in lines:
        n, what = line.split(" ", 1)
        outcomes[int(n)] = what
    assert len(outcomes) == COMPUTED
    failures = [(n, w) for n, w in outcomes.items() if w.startswith("FAIL")]
    failures += [(n, w) for n, w in outcomes.items()
                 if w.startswith("error") and ("\\n" in w or "g.yaml" not in w)]
    assert not failures, failures[:5]
    ran = sum(w == "ran" for w in outcomes.values())
    assert 0 < ran < COMPUTED, ran  # some mutants compute, some are broken
